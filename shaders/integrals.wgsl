// Stage 3: per-agent integer moments, exact and order-independent (see src/integrals/fixed.rs).
// Each invocation walks a run of RUN cells along one row, summing w, w i, w j, w i^2, w j^2
// in private 64-bit (two-u32) registers while the label stays the same, and flushes to the
// agent's 96-bit global accumulators with carry-propagating atomics when it changes.
// Bounds: w <= 2^31, i, j < 2^14, so w i^2 < 2^59 and RUN = 16 of them < 2^63.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> psi: array<f32>;
@group(0) @binding(2) var<storage, read> labels: array<u32>;
@group(0) @binding(3) var<storage, read_write> acc: array<atomic<u32>>;

const RUN: u32 = 16u;
const WORDS: u32 = 16u;

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    return vec2<u32>(lo, a.y + b.y + select(0u, 1u, lo < b.x));
}

// The full 32 x 32 -> 64-bit product is `mul_wide` of wide.wgsl, prepended to this stage.

// Adds a 64-bit value (hi < 2^31) to the 96-bit accumulator at `base`.
fn add96(base: u32, v: vec2<u32>) {
    var carry = 0u;
    if v.x != 0u {
        let old0 = atomicAdd(&acc[base], v.x);
        carry = select(0u, 1u, old0 + v.x < v.x);
    }
    let x = v.y + carry;
    if x != 0u {
        let old1 = atomicAdd(&acc[base + 1u], x);
        if old1 + x < x {
            atomicAdd(&acc[base + 2u], 1u);
        }
    }
}

struct Run {
    s0: vec2<u32>,
    si: vec2<u32>,
    sj: vec2<u32>,
    sii: vec2<u32>,
    sjj: vec2<u32>,
    cells: u32,
}

fn flush(label: u32, r: Run) {
    if label >= params.n_agents || r.cells == 0u {
        return;
    }
    let base = label * WORDS;
    add96(base, r.s0);
    add96(base + 3u, r.si);
    add96(base + 6u, r.sj);
    add96(base + 9u, r.sii);
    add96(base + 12u, r.sjj);
    atomicAdd(&acc[base + 15u], r.cells);
}

@compute @workgroup_size(64, 1)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let seg = id.x;
    let j = id.y;
    if seg >= params.seg_per_row || j >= params.height {
        return;
    }
    let i0 = seg * RUN;
    let i1 = min(i0 + RUN, params.width);
    let row = j * params.width;
    let z = vec2<u32>(0u, 0u);
    var r = Run(z, z, z, z, z, 0u);
    var current = labels[row + i0];
    for (var i = i0; i < i1; i++) {
        let l = labels[row + i];
        if l != current {
            flush(current, r);
            r = Run(z, z, z, z, z, 0u);
            current = l;
        }
        let w = u32(min(round(psi[row + i] * params.weight_scale), 2147483648.0));
        r.s0 = add64(r.s0, vec2<u32>(w, 0u));
        r.si = add64(r.si, mul_wide(w, i));
        r.sj = add64(r.sj, mul_wide(w, j));
        r.sii = add64(r.sii, mul_wide(w, i * i));
        r.sjj = add64(r.sjj, mul_wide(w, j * j));
        r.cells += 1u;
    }
    flush(current, r);
}
