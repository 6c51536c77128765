// Wide integers for the exact metric (shaders/certify.wgsl) and the reduction (integrals.wgsl): an i64 or u64 is
// vec2<u32>(low, high), a u128 is vec4<u32> with the lowest word first. CPU twin: Rust's
// i128 / u128 in src/labels/exact.rs.

// The full 32 x 32 -> 64-bit product.
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let p11 = a1 * b1;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    return vec2<u32>((p00 & 0xffffu) | (mid << 16u), p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u));
}

// a - b (two's complement, wrapping).
fn sub64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    return vec2<u32>(a.x - b.x, a.y - b.y - select(0u, 1u, a.x < b.x));
}

// |v| of an i64 above -2^63.
fn abs64(v: vec2<u32>) -> vec2<u32> {
    if (v.y & 0x80000000u) == 0u {
        return v;
    }
    let lo = ~v.x + 1u;
    return vec2<u32>(lo, ~v.y + select(0u, 1u, lo == 0u));
}

// a < b as i64.
fn less_i64(a: vec2<u32>, b: vec2<u32>) -> bool {
    let ah = bitcast<i32>(a.y);
    let bh = bitcast<i32>(b.y);
    return ah < bh || (ah == bh && a.x < b.x);
}

// v^2 as u128 for v < 2^63.
fn sqr64(v: vec2<u32>) -> vec4<u32> {
    let ll = mul_wide(v.x, v.x);
    let hl = mul_wide(v.y, v.x);
    // 2 hl < 2^64 since v.y < 2^31.
    let hl2 = vec2<u32>(hl.x << 1u, (hl.y << 1u) | (hl.x >> 31u));
    let hh = mul_wide(v.y, v.y);
    let w1 = ll.y + hl2.x;
    let c1 = select(0u, 1u, w1 < ll.y);
    let w2a = hl2.y + hh.x;
    let c2a = select(0u, 1u, w2a < hl2.y);
    let w2 = w2a + c1;
    let c2b = select(0u, 1u, w2 < w2a);
    return vec4<u32>(ll.x, w1, w2, hh.y + c2a + c2b);
}

// a + b as u128 (no overflow for the sums of two squares below 2^126).
fn add128(a: vec4<u32>, b: vec4<u32>) -> vec4<u32> {
    let s0 = a.x + b.x;
    let c0 = select(0u, 1u, s0 < a.x);
    let s1a = a.y + b.y;
    let s1 = s1a + c0;
    let c1 = select(0u, 1u, s1a < a.y) + select(0u, 1u, s1 < s1a);
    let s2a = a.z + b.z;
    let s2 = s2a + c1;
    let c2 = select(0u, 1u, s2a < a.z) + select(0u, 1u, s2 < s2a);
    return vec4<u32>(s0, s1, s2, a.w + b.w + c2);
}

// a < b as u128.
fn less128(a: vec4<u32>, b: vec4<u32>) -> bool {
    if a.w != b.w {
        return a.w < b.w;
    }
    if a.z != b.z {
        return a.z < b.z;
    }
    if a.y != b.y {
        return a.y < b.y;
    }
    return a.x < b.x;
}
