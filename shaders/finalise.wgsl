// Stage 3b: one invocation per agent turns its 96-bit moments (integrals.wgsl's `acc`) into
// the compact record the host reads back: 20 bytes, or 24 with the cost's central moment,
// instead of the 64 bytes of raw accumulators. Integer arithmetic throughout except the last
// two products of the central moment, so the CPU twin (src/integrals/compact.rs) reproduces
// the record bit for bit but for that one f32 sum.
//
// Record words: S0 low, S0 high (S0 < 2^59), cell count, cx, cy [, central].
// cx = floor(Si * 2^shift_x / S0): the mean column in fixed point with shift_x fractional
// bits (shift_x = 32 - ceil(log2(width)), at most 31, so cx < 2^32); cy likewise.
// central = cell_w^2 var_i + cell_h^2 var_j (f32), var_i = floor of sum w (i - mean)^2 in
// integers, converted to f32 by truncation to 24 bits.

@group(0) @binding(4) var<storage, read_write> record: array<u32>;

fn word_of(v: vec4<u32>, k: u32) -> u32 {
    switch k {
        case 0u: { return v.x; }
        case 1u: { return v.y; }
        case 2u: { return v.z; }
        case 3u: { return v.w; }
        default: { return 0u; }
    }
}

fn load96(base: u32) -> vec4<u32> {
    return vec4<u32>(atomicLoad(&acc[base]), atomicLoad(&acc[base + 1u]), atomicLoad(&acc[base + 2u]), 0u);
}

// v << s for s < 32 (modulo 2^128).
fn shl128(v: vec4<u32>, s: u32) -> vec4<u32> {
    if s == 0u {
        return v;
    }
    let r = 32u - s;
    return vec4<u32>(v.x << s, (v.y << s) | (v.x >> r), (v.z << s) | (v.y >> r), (v.w << s) | (v.z >> r));
}

// The low 32 bits of v >> s, s < 128.
fn shr_low(v: vec4<u32>, s: u32) -> u32 {
    let w = s / 32u;
    let b = s % 32u;
    let lo = word_of(v, w);
    if b == 0u {
        return lo;
    }
    return (lo >> b) | (word_of(v, w + 1u) << (32u - b));
}

// a * b modulo 2^128.
fn mul128_32(a: vec4<u32>, b: u32) -> vec4<u32> {
    let p0 = mul_wide(a.x, b);
    let p1 = mul_wide(a.y, b);
    let p2 = mul_wide(a.z, b);
    let w1 = p0.y + p1.x;
    let c1 = select(0u, 1u, w1 < p0.y);
    let w2a = p1.y + p2.x;
    let c2a = select(0u, 1u, w2a < p1.y);
    let w2 = w2a + c1;
    let c2b = select(0u, 1u, w2 < w2a);
    return vec4<u32>(p0.x, w1, w2, p2.y + a.w * b + c2a + c2b);
}

// a - b modulo 2^128.
fn sub128(a: vec4<u32>, b: vec4<u32>) -> vec4<u32> {
    return add128(add128(a, ~b), vec4<u32>(1u, 0u, 0u, 0u));
}

fn ge64(a: vec2<u32>, b: vec2<u32>) -> bool {
    return a.y > b.y || (a.y == b.y && a.x >= b.x);
}

// floor(n / d) for 0 < d < 2^63 and a quotient below 2^64 (restoring division, one bit a
// step; the remainder stays below 2 d < 2^64).
fn div128_64(n: vec4<u32>, d: vec2<u32>) -> vec2<u32> {
    var r = vec2<u32>(0u, 0u);
    var q = vec2<u32>(0u, 0u);
    for (var k = 0u; k < 128u; k++) {
        let bit = 127u - k;
        let b = (word_of(n, bit / 32u) >> (bit % 32u)) & 1u;
        r = vec2<u32>((r.x << 1u) | b, (r.y << 1u) | (r.x >> 31u));
        if ge64(r, d) {
            r = sub64(r, d);
            if bit < 32u {
                q.x |= 1u << bit;
            } else if bit < 64u {
                q.y |= 1u << (bit - 32u);
            }
        }
    }
    return q;
}

// v as f32, truncated to its 24 leading bits (exact below 2^24).
fn to_f32_trunc(v: vec4<u32>) -> f32 {
    var top = 0u;
    var lead = 0u;
    for (var k = 0u; k < 4u; k++) {
        let w = word_of(v, k);
        if w != 0u {
            top = k;
            lead = firstLeadingBit(w);
        }
    }
    let bit = 32u * top + lead;
    if bit < 24u {
        return f32(v.x);
    }
    let s = bit - 23u;
    return ldexp(f32(shr_low(v, s) & 0xffffffu), i32(s));
}

// floor(sum w (i - mean)^2) from S0 (< 2^59), S1 = sum w i, S2 = sum w i^2 and q = floor(mean):
// A = S1 - q S0 in [0, S0), B = S2 - 2 q S1 + q^2 S0 = sum w (i - q)^2, var = B - A^2 / S0.
fn central_var(s1: vec4<u32>, s2: vec4<u32>, s0: vec2<u32>, q: u32) -> vec4<u32> {
    let qs0 = mul128_32(vec4<u32>(s0.x, s0.y, 0u, 0u), q);
    let a = sub128(s1, qs0);
    let b = add128(sub128(s2, mul128_32(s1, 2u * q)), mul128_32(qs0, q));
    let a2 = sqr64(a.xy);
    let quotient = div128_64(a2, s0);
    return sub128(b, vec4<u32>(quotient.x, quotient.y, 0u, 0u));
}

@compute @workgroup_size(64)
fn finalise(@builtin(global_invocation_id) id: vec3<u32>) {
    let k = id.x;
    if k >= params.n_agents {
        return;
    }
    let base = k * WORDS;
    let s0 = load96(base).xy;
    let out = k * params.record_words;
    record[out] = s0.x;
    record[out + 1u] = s0.y;
    record[out + 2u] = atomicLoad(&acc[base + 15u]);
    let with_cost = params.record_words > 5u;
    if (s0.x | s0.y) == 0u {
        record[out + 3u] = 0u;
        record[out + 4u] = 0u;
        if with_cost {
            record[out + 5u] = 0u;
        }
        return;
    }
    let si = load96(base + 3u);
    let sj = load96(base + 6u);
    let cx = div128_64(shl128(si, params.fix_shift_x), s0).x;
    let cy = div128_64(shl128(sj, params.fix_shift_y), s0).x;
    record[out + 3u] = cx;
    record[out + 4u] = cy;
    if with_cost {
        let vi = to_f32_trunc(central_var(si, load96(base + 9u), s0, cx >> params.fix_shift_x));
        let vj = to_f32_trunc(central_var(sj, load96(base + 12u), s0, cy >> params.fix_shift_y));
        let cw2 = params.cell_w * params.cell_w;
        let ch2 = params.cell_h * params.cell_h;
        record[out + 5u] = bitcast<u32>(cw2 * vi + ch2 * vj);
    }
}
