// Stage 3: per-agent integer moments, exact and order-independent (see src/integrals/fixed_twin.rs).
// Each invocation walks a run of RUN cells along one row, accumulating the moments of
// moments.wgsl while the label stays the same and flushing them when it changes. The exact
// labelling fuses the same reduction into its tile pass (certify.wgsl: `certify_fused`),
// which makes this pass unnecessary there.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> psi: array<f32>;
@group(0) @binding(2) var<storage, read> labels: array<u32>;
@group(0) @binding(3) var<storage, read_write> acc: array<atomic<u32>>;

const RUN: u32 = 16u;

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
    var r = empty_run();
    var current = labels[row + i0];
    for (var i = i0; i < i1; i++) {
        let l = labels[row + i];
        if l != current {
            flush(current, r);
            r = empty_run();
            current = l;
        }
        add_cell(&r, cell_weight(psi[row + i]), i, j);
    }
    flush(current, r);
}
