// Stage 2 (small N): exact labels by brute force; every cell compares every agent and keeps
// the nearest, ties to the lower index (strict < while scanning k upwards).

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> agents: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read_write> labels: array<u32>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.width || id.y >= params.height {
        return;
    }
    var best = 0u;
    var best_d = dist2(id.x, id.y, agents[0]);
    for (var k = 1u; k < params.n_agents; k++) {
        let d = dist2(id.x, id.y, agents[k]);
        if d < best_d {
            best_d = d;
            best = k;
        }
    }
    labels[id.y * params.width + id.x] = best;
}
