// Stage 2 (large N): jump flooding. `init` gives each cell the best agent binned within
// `reach` cells of it (reach 0: plain seeds; reach 1: the "1+JFA" pre-pass); `flood` looks at
// the labels held at the eight cells `step` away and itself, and each candidate label brings
// in every agent of that label's bin, so agents sharing a cell are never lost. The best by
// (distance^2, index) wins. Labels ping-pong between src and dst.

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

@compute @workgroup_size(16, 16)
fn init(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.width || id.y >= params.height {
        return;
    }
    var best = Best(3.4e38, NO_LABEL);
    let r = i32(pass_info.reach);
    for (var dj = -r; dj <= r; dj++) {
        for (var di = -r; di <= r; di++) {
            let x = i32(id.x) + di;
            let y = i32(id.y) + dj;
            if x >= 0 && y >= 0 && x < i32(params.width) && y < i32(params.height) {
                consider_bin(u32(y) * params.width + u32(x), id.x, id.y, &best);
            }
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
    var seen: array<u32, 9>;
    var n_seen = 0u;
    for (var dj = -1; dj <= 1; dj++) {
        for (var di = -1; di <= 1; di++) {
            let x = i32(id.x) + di * s;
            let y = i32(id.y) + dj * s;
            if x < 0 || y < 0 || x >= i32(params.width) || y >= i32(params.height) {
                continue;
            }
            let l = src[u32(y) * params.width + u32(x)];
            if l == NO_LABEL {
                continue;
            }
            let bin = bin_of[l];
            var dup = false;
            for (var m = 0u; m < n_seen; m++) {
                dup = dup || seen[m] == bin;
            }
            if !dup {
                seen[n_seen] = bin;
                n_seen++;
                consider_bin(bin, id.x, id.y, &best);
            }
        }
    }
    dst[id.y * params.width + id.x] = best.k;
}
