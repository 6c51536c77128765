// Stage 2 (JFA) preparation: a linked list of agents per grid cell ("bin"). head[bin] holds
// agent + 1 (0 = empty; the buffer is cleared to 0 before this pass) and next[agent] the
// following agent + 1. List order depends on scheduling, but every consumer takes the minimum
// by (distance, index), so results do not.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> bin_of: array<u32>;
@group(0) @binding(2) var<storage, read_write> head: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> next: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let k = id.y * groups.x * 256u + id.x;
    if k >= params.n_agents {
        return;
    }
    next[k] = atomicExchange(&head[bin_of[k]], k + 1u);
}
