// Stage 4: neighbour pairs. A cell emits the pair across its right side (and its top side)
// when the labels differ, unless the same ordered pair stands on the same side of the cell
// below (left), i.e. only where a straight boundary run starts; the output grows with the
// boundary, and the CPU sorts and deduplicates it. counter[0] counts every emission, also
// those beyond pair_capacity, so the host can grow the buffer and run again.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> labels: array<u32>;
@group(0) @binding(2) var<storage, read_write> counter: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> pairs: array<vec2<u32>>;

fn label_at(i: u32, j: u32) -> u32 {
    return labels[j * params.width + i];
}

fn emit(a: u32, b: u32) {
    let slot = atomicAdd(&counter[0], 1u);
    if slot < params.pair_capacity {
        pairs[slot] = vec2<u32>(min(a, b), max(a, b));
    }
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x;
    let j = id.y;
    if i >= params.width || j >= params.height {
        return;
    }
    let a = label_at(i, j);
    if i + 1u < params.width {
        let b = label_at(i + 1u, j);
        if a != b && !(j > 0u && label_at(i, j - 1u) == a && label_at(i + 1u, j - 1u) == b) {
            emit(a, b);
        }
    }
    if j + 1u < params.height {
        let b = label_at(i, j + 1u);
        if a != b && !(i > 0u && label_at(i - 1u, j) == a && label_at(i - 1u, j + 1u) == b) {
            emit(a, b);
        }
    }
}
