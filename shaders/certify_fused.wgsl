// Stage 2 with stage 3 fused in (and, where the step asks, stage 1): the exact labelling's
// first pass (certify.wgsl's `certify_cell` or `brute_cell`) also adds the moments of the
// cells it labelled, tile row by tile row, to the agents' accumulators (moments.wgsl);
// `queued_moments` adds those of the cells it queued, once the exact pass and the fallback
// have labelled them. The separate reduction pass (integrals.wgsl) then does not run, so the
// grid's labels and Psi are read once. Entry points:
// - `certify_fused`, `brute_fused`: the first pass, reading each cell's Psi from the grid
//   the density pass wrote.
// - `certify_fused_density`, `brute_fused_density`: the first pass evaluating each cell's Psi
//   itself (density_terms.wgsl, the density pass's own code, so the same bits) and writing it
//   to the Psi grid (`psi_out`) for the later passes, frames drawn on the device and the next
//   step of a static density; the density pass then does not run.
// - `queued_args`, `queued_moments`, after certify.wgsl's fallback: the queued cells' moments,
//   their Psi read from the grid (written by the density pass or by the first pass).
// Needs common.wgsl, wide.wgsl, moments.wgsl, density_terms.wgsl and certify.wgsl.

// The fused reduction's inputs and output: Psi (prescaled, as the density stage wrote it),
// the agents' accumulators, and the queue whose cells the first pass left unlabelled
// (`queue_exact` after the tree query, `queue_fallback` after brute force); the density's
// terms and images, and the Psi grid the first pass writes when it evaluates the density.
@group(0) @binding(12) var<storage, read> psi: array<f32>;
@group(0) @binding(13) var<storage, read_write> acc: array<atomic<u32>>;
@group(0) @binding(14) var<storage, read> queued: array<u32>;
@group(0) @binding(15) var<storage, read> terms: array<Term>;
@group(0) @binding(16) var<storage, read> images: array<f32>;
@group(0) @binding(17) var<storage, read_write> psi_out: array<f32>;

// The fused reduction over one 16 x 16 tile: every invocation leaves its cell's label
// (NO_LABEL when queued or outside the grid) and weight `w` in workgroup memory; then the
// first 16 invocations (adjacent lanes, so one SIMD group works and the rest idle) each walk
// one tile row's 16 cells as the reduction pass walks a row segment (integrals.wgsl: tiles
// start at multiples of RUN = 16, so the runs are the same). Rows are 17 words apart, so the
// walkers' reads fall in different banks.
const TILE_STRIDE: u32 = 17u;
var<workgroup> tile_label: array<u32, 272>;
var<workgroup> tile_weight: array<u32, 272>;

fn tile_moments(id: vec3<u32>, lid: vec3<u32>, label: u32, w: u32) {
    let t = lid.y * TILE_STRIDE + lid.x;
    tile_label[t] = label;
    tile_weight[t] = w;
    workgroupBarrier();
    // Walker lid.x (of row 0 of the tile) takes tile row lid.x.
    let i0 = id.x - lid.x;
    let j = id.y + lid.x;
    if lid.y == 0u && j < params.height {
        let row = lid.x * TILE_STRIDE;
        let cells = min(16u, params.width - i0);
        var r = empty_run();
        var current = tile_label[row];
        for (var k = 0u; k < cells; k++) {
            let l = tile_label[row + k];
            if l != current {
                flush(current, r);
                r = empty_run();
                current = l;
            }
            add_cell(&r, tile_weight[row + k], i0 + k, j);
        }
        flush(current, r);
    }
}

// The weight of cell `id` labelled `label` (0 for NO_LABEL), its Psi read from the grid.
fn grid_weight(id: vec3<u32>, label: u32) -> u32 {
    if label < params.n_agents {
        return cell_weight(psi[cell_index(id.x, id.y)]);
    }
    return 0u;
}

// The weight of cell `id` labelled `label`, its Psi evaluated here and written to the grid
// for every cell inside it, labelled or queued.
fn evaluated_weight(id: vec3<u32>, label: u32) -> u32 {
    if id.x >= params.width || id.y >= params.height {
        return 0u;
    }
    let v = density_at_cell(id.x, id.y);
    psi_out[cell_index(id.x, id.y)] = v;
    if label < params.n_agents {
        return cell_weight(v);
    }
    return 0u;
}

@compute @workgroup_size(16, 16)
fn certify_fused(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
) {
    let label = certify_cell(id);
    tile_moments(id, lid, label, grid_weight(id, label));
}

@compute @workgroup_size(16, 16)
fn brute_fused(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
) {
    let label = brute_cell(id);
    tile_moments(id, lid, label, grid_weight(id, label));
}

@compute @workgroup_size(16, 16)
fn certify_fused_density(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
) {
    let label = certify_cell(id);
    tile_moments(id, lid, label, evaluated_weight(id, label));
}

@compute @workgroup_size(16, 16)
fn brute_fused_density(
    @builtin(global_invocation_id) id: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
) {
    let label = brute_cell(id);
    tile_moments(id, lid, label, evaluated_weight(id, label));
}

@compute @workgroup_size(1)
fn queued_args() {
    write_size(0u, (queued[0] + 63u) / 64u);
}

// The fused reduction for the cells the first pass queued, now labelled by the exact pass
// or the fallback: one cell per invocation.
@compute @workgroup_size(64)
fn queued_moments(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let slot = (wg.y * groups.x + wg.x) * 64u + t;
    if slot >= queued[0] {
        return;
    }
    let cell = queued[1u + slot];
    var r = empty_run();
    add_cell(&r, cell_weight(psi[cell]), cell % params.width, cell / params.width);
    flush(labels[cell], r);
}
