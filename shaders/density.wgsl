// Stage 1: Psi at every cell centre, from resolved density terms (see src/density/gpu.rs),
// into the Psi grid the later stages read. The evaluation is density_terms.wgsl's, shared with
// the exact labelling's first pass (certify_fused.wgsl), which evaluates the density itself
// where the step fuses it in.
// Needs common.wgsl (Params) and density_terms.wgsl.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> terms: array<Term>;
@group(0) @binding(2) var<storage, read> images: array<f32>;
@group(0) @binding(3) var<storage, read_write> psi: array<f32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.width || id.y >= params.height {
        return;
    }
    psi[id.y * params.width + id.x] = density_at_cell(id.x, id.y);
}
