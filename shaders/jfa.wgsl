// Stage 2 (large N): jump flooding. `init` gives each cell the best agent binned within
// `reach` cells of it (reach 0: plain seeds; reach 1: the "1+JFA" pre-pass); `flood` takes the
// best of the labels held by the cell and its eight neighbours `step` away. The best by
// (distance^2, index) wins. Labels ping-pong between src and dst.
// Agents sharing a grid cell: after a reach-1 init each of them already holds the cells it is
// nearest to, so the flood looks at single agents. After a reach-0 init only one of them holds
// the shared cell, so those variants are built with EXPAND_BINS, where every candidate label
// brings in all agents of its bin (about twice the cost on lavapipe). The host prepends
// `const EXPAND_BINS: bool = ...;` (an `override` constant was ignored by the lavapipe path).

struct Step {
    step: u32,
    reach: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> agents: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> bin_of: array<u32>;
@group(0) @binding(3) var<storage, read> head: array<u32>;
@group(0) @binding(4) var<storage, read> next: array<u32>;
@group(0) @binding(5) var<storage, read> src: array<u32>;
@group(0) @binding(6) var<storage, read_write> dst: array<u32>;
@group(0) @binding(7) var<uniform> pass_info: Step;

struct Best {
    d: f32,
    k: u32,
}

fn consider_bin(bin: u32, i: u32, j: u32, best: ptr<function, Best>) {
    var a = head[bin];
    loop {
        if a == 0u {
            break;
        }
        let k = a - 1u;
        let d = dist2(i, j, agents[k]);
        if d < (*best).d || (d == (*best).d && k < (*best).k) {
            (*best).d = d;
            (*best).k = k;
        }
        a = next[k];
    }
}

// The best agent binned within `pass_info.reach` cells of cell (i, j).
fn best_nearby(i: u32, j: u32) -> Best {
    var best = Best(3.4e38, NO_LABEL);
    let r = i32(pass_info.reach);
    for (var dj = -r; dj <= r; dj++) {
        for (var di = -r; di <= r; di++) {
            let x = i32(i) + di;
            let y = i32(j) + dj;
            if x >= 0 && y >= 0 && x < i32(params.width) && y < i32(params.height) {
                consider_bin(u32(y) * params.width + u32(x), i, j, &best);
            }
        }
    }
    return best;
}

@compute @workgroup_size(16, 16)
fn init(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.width || id.y >= params.height {
        return;
    }
    dst[id.y * params.width + id.x] = best_nearby(id.x, id.y).k;
}

@compute @workgroup_size(16, 16)
fn init_warm(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.width || id.y >= params.height {
        return;
    }
    var best = best_nearby(id.x, id.y);
    let prev = src[id.y * params.width + id.x];
    if prev < params.n_agents {
        let d = dist2(id.x, id.y, agents[prev]);
        if d < best.d || (d == best.d && prev < best.k) {
            best = Best(d, prev);
        }
    }
    dst[id.y * params.width + id.x] = best.k;
}

@compute @workgroup_size(16, 16)
fn flood(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.width || id.y >= params.height {
        return;
    }
    var best = Best(3.4e38, NO_LABEL);
    let s = i32(pass_info.step);
    let me = src[id.y * params.width + id.x];
    if me != NO_LABEL {
        if EXPAND_BINS {
            consider_bin(bin_of[me], id.x, id.y, &best);
        } else {
            best = Best(dist2(id.x, id.y, agents[me]), me);
        }
    }
    // Neighbours holding this cell's own label, or the label seen just before, add nothing.
    var last = me;
    for (var dj = -1; dj <= 1; dj++) {
        let y = i32(id.y) + dj * s;
        if y < 0 || y >= i32(params.height) {
            continue;
        }
        for (var di = -1; di <= 1; di++) {
            let x = i32(id.x) + di * s;
            if x < 0 || x >= i32(params.width) || (di == 0 && dj == 0) {
                continue;
            }
            let l = src[u32(y) * params.width + u32(x)];
            if l != NO_LABEL && l != me && l != last {
                if EXPAND_BINS {
                    consider_bin(bin_of[l], id.x, id.y, &best);
                } else {
                    let d = dist2(id.x, id.y, agents[l]);
                    if d < best.d || (d == best.d && l < best.k) {
                        best = Best(d, l);
                    }
                }
                last = l;
            }
        }
    }
    dst[id.y * params.width + id.x] = best.k;
}
