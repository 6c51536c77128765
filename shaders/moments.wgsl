// The per-agent integer moments one cell adds (see src/integrals/fixed_twin.rs), shared by
// the reduction pass (integrals.wgsl) and the reduction fused into the exact labelling
// (certify.wgsl). A run of cells of one label sums w, w i, w j, w i^2, w j^2 in private
// 64-bit (two-u32) registers; `flush` adds it to the agent's 96-bit accumulators in `acc`
// (declared by the including stage) with carry-propagating atomics. Integer sums are
// order-independent, so every grouping of cells into runs gives the same bits.
// Bounds: w <= 2^31, i, j < 2^14, so w i^2 < 2^59 and 16 cells of them < 2^63.
// Needs common.wgsl (Params) and wide.wgsl (mul_wide).

const WORDS: u32 = 16u;

// A cell's integer weight from its prescaled Psi (CPU twin: fixed_twin::weight).
fn cell_weight(v: f32) -> u32 {
    return u32(min(round(v * params.weight_scale), 2147483648.0));
}

fn add64(a: vec2<u32>, b: vec2<u32>) -> vec2<u32> {
    let lo = a.x + b.x;
    return vec2<u32>(lo, a.y + b.y + select(0u, 1u, lo < b.x));
}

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

fn empty_run() -> Run {
    let z = vec2<u32>(0u, 0u);
    return Run(z, z, z, z, z, 0u);
}

// Adds cell (i, j) of weight w to the run.
fn add_cell(r: ptr<function, Run>, w: u32, i: u32, j: u32) {
    (*r).s0 = add64((*r).s0, vec2<u32>(w, 0u));
    (*r).si = add64((*r).si, mul_wide(w, i));
    (*r).sj = add64((*r).sj, mul_wide(w, j));
    (*r).sii = add64((*r).sii, mul_wide(w, i * i));
    (*r).sjj = add64((*r).sjj, mul_wide(w, j * j));
    (*r).cells += 1u;
}

// Adds the run to agent `label`'s accumulators (nothing for NO_LABEL or an empty run).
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
