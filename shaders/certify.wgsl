// Stage 2, exact: every cell's nearest agent, ties to the lower index, in the exact metric of
// src/labels/exact.rs (squared distances between the CPU's f64 cell centres and agent
// positions, computed in 64-bit fixed point with 128-bit squares). f32 distances, each with
// its error bound, decide every comparison whose intervals are apart. Entry points, run in
// this order in one compute pass:
// - `certify`: a stackless k-d tree query per cell in f32 alone, starting from the cell's
//   label in `hint` (any content: an entry that is not an agent index is ignored); a cell
//   where two intervals overlap, or whose query runs out of budget, is queued for
//   `exact_query` instead of labelled. Or `brute` (small N): every cell compares every agent
//   in f32, queueing the cells it cannot decide so for the fallback.
// - `exact_args`, `exact_query`: the same query for the queued cells, comparing exactly
//   where the intervals overlap and skipping, by exact box distances, subtrees that could
//   only tie (duplicates); a cell out of budget is queued for the fallback.
// - `overflow_args`, `overflow`: the fallback, one workgroup of 256 per queued cell, each
//   invocation scanning a strided share of all agents (at most 16384 iterations for the
//   largest agent buffer a binding holds), then reducing.
// With the reduction fused in, certify_fused.wgsl's entry points replace the first pass and
// run one more pass after the fallback.
// CPU twin: `AgentTree::nearest` in src/labels/tree.rs, pass for pass.
//
// The budget exists because lavapipe ends every shader invocation's loops after 65535
// iterations in total (Mesa's LP_MAX_TGSI_LOOP_ITERATIONS). A tree query iteration visits one
// node, a leaf with all its agents (at most LEAF = 8, written out).
// Needs common.wgsl (Params, NO_LABEL) and wide.wgsl (64- and 128-bit integers).

struct TreeNode {
    lo: vec2<f32>,
    hi: vec2<f32>,
    // Leaf: first slot and count. Inner node: split coordinate (f32 bits) and axis.
    a: u32,
    b: u32,
    min_index: u32,
    pad: u32,
}

// A node's fixed-point box.
struct FixedBox {
    lo_x: vec2<u32>,
    lo_y: vec2<u32>,
    hi_x: vec2<u32>,
    hi_y: vec2<u32>,
}

struct TreeAgent {
    pos: vec2<f32>,
    index: u32,
    pad: u32,
}

struct QueryInfo {
    budget: u32,
    depth: u32,
    // Index in `exact` of the first cell-centre coordinate (columns' x, then rows' y).
    centre_base: u32,
    g_floor: f32,
    metric: vec2<f32>,
    // Whether `hint` holds labels (a previous step's) to start from.
    hinted: u32,
    _pad0: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> agents: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> nodes: array<TreeNode>;
@group(0) @binding(3) var<storage, read> boxes: array<FixedBox>;
@group(0) @binding(4) var<storage, read> tree_agents: array<TreeAgent>;
@group(0) @binding(5) var<storage, read> hint: array<u32>;
@group(0) @binding(6) var<storage, read_write> labels: array<u32>;
// Cells queued for the exact pass: [0] the count, then the cells.
@group(0) @binding(7) var<storage, read_write> queue_exact: array<atomic<u32>>;
// Per agent k: fixed-point x at 4k, y at 4k + 1, at 4k + 2 its leaf in the tree (.x; NO_LABEL
// outside it) and the f32 bits of its grid x (.y), at 4k + 3 those of its grid y (.x) — the
// values in `agents`, here for the passes that have no binding to spare; then the cell
// centres' fixed-point coordinates.
@group(0) @binding(8) var<storage, read> exact: array<vec2<u32>>;
@group(0) @binding(9) var<uniform> info: QueryInfo;
// Indirect dispatch sizes: the exact pass's at [0..3], the fallback's at [4..7]; after the
// fallback, the fused reduction's pass over queued cells reuses [0..3].
@group(0) @binding(10) var<storage, read_write> sizes: array<u32>;
// Cells queued for the fallback: [0] the count, then the cells.
@group(0) @binding(11) var<storage, read_write> queue_fallback: array<atomic<u32>>;

// f32 squared distance in the normalised metric from offsets in cells: the one formula for
// agents and for boxes (src/labels/exact.rs: dist2_offsets).
fn metric_dist2(ox: f32, oy: f32) -> f32 {
    let dx = ox * info.metric.x;
    let dy = oy * info.metric.y;
    return dx * dx + dy * dy;
}

// A bound on |d - exact| for an f32 distance d to coordinates of magnitude at most g
// (src/labels/exact.rs: err_bound).
fn err_bound(d: f32, g: f32) -> f32 {
    return d * (1.0 / 1048576.0) + sqrt(d) * (g + info.g_floor) * (1.0 / 2097152.0) + 1e-30;
}

struct Best {
    d: f32,
    e: f32,
    k: u32,
    has_exact: bool,
    x: vec4<u32>,
}

fn no_best() -> Best {
    return Best(3.4e38, 0.0, NO_LABEL, false, vec4<u32>(0u));
}

fn cell_index(i: u32, j: u32) -> u32 {
    return j * params.width + i;
}

fn candidate(q: vec2<f32>, k: u32, g: vec2<f32>) -> Best {
    let d = metric_dist2(q.x - g.x, q.y - g.y);
    return Best(d, err_bound(d, max(abs(g.x), abs(g.y))), k, false, vec4<u32>(0u));
}

fn hint_of(cell: u32) -> u32 {
    let h = hint[cell];
    if info.hinted == 0u || h >= params.n_agents {
        return NO_LABEL;
    }
    return h;
}

fn hint_best(q: vec2<f32>, h: u32) -> Best {
    if h == NO_LABEL {
        return no_best();
    }
    let g = vec2<f32>(bitcast<f32>(exact[4u * h + 2u].y), bitcast<f32>(exact[4u * h + 3u].x));
    return candidate(q, h, g);
}

// The leaf holding agent h, where its search starts (NO_LABEL: at the root).
fn hint_leaf(h: u32) -> u32 {
    if h == NO_LABEL {
        return NO_LABEL;
    }
    return exact[4u * h + 2u].x;
}

// Candidate b against the best so far a by f32 intervals (CPU twin: Cell::order): 0 worse,
// 1 better, 2 only the exact distances decide.
fn order(a: Best, b: Best) -> u32 {
    if b.k == a.k {
        return 0u;
    }
    if a.k == NO_LABEL || b.d + b.e < a.d - a.e {
        return 1u;
    }
    if b.d - b.e > a.d + a.e {
        return 0u;
    }
    return 2u;
}

// Offset from a coordinate to an interval along one axis (0 inside).
fn box_offset(q: f32, lo: f32, hi: f32) -> f32 {
    return select(select(0.0, q - hi, q > hi), lo - q, q < lo);
}

// The f32 box distance of `node` from q and its error bound.
fn box_best(q: vec2<f32>, node: TreeNode) -> Best {
    let d = metric_dist2(box_offset(q.x, node.lo.x, node.hi.x), box_offset(q.y, node.lo.y, node.hi.y));
    let mag = max(max(abs(node.lo.x), abs(node.lo.y)), max(abs(node.hi.x), abs(node.hi.y)));
    return Best(d, err_bound(d, mag), node.min_index, false, vec4<u32>(0u));
}

// The exact parts, for the cells queued by `certify`.
struct Exact {
    i: u32,
    j: u32,
    fx: vec2<u32>,
    fy: vec2<u32>,
}

fn exact_cell(i: u32, j: u32) -> Exact {
    return Exact(i, j, exact[info.centre_base + i], exact[info.centre_base + params.width + j]);
}

fn exact_dist2(c: Exact, k: u32) -> vec4<u32> {
    return add128(sqr64(abs64(sub64(c.fx, exact[4u * k]))), sqr64(abs64(sub64(c.fy, exact[4u * k + 1u]))));
}

fn with_exact(c: Exact, b: Best) -> Best {
    var out = b;
    if !out.has_exact {
        out.x = exact_dist2(c, out.k);
        out.has_exact = true;
    }
    return out;
}

// The better of the best so far a and a candidate b (CPU twin: Cell::better).
fn better(c: Exact, a: Best, b: Best) -> Best {
    if b.k == NO_LABEL {
        return a;
    }
    let o = order(a, b);
    if o == 1u {
        return b;
    }
    if o == 0u {
        return a;
    }
    let xa = with_exact(c, a);
    let xb = with_exact(c, b);
    if less128(xb.x, xa.x) || (all(xb.x == xa.x) && xb.k < xa.k) {
        return xb;
    }
    return xa;
}

fn box_offset64(q: vec2<u32>, lo: vec2<u32>, hi: vec2<u32>) -> vec2<u32> {
    if less_i64(q, lo) {
        return sub64(lo, q);
    }
    if less_i64(hi, q) {
        return sub64(q, hi);
    }
    return vec2<u32>(0u);
}

// Whether an agent of node n could beat `best` (CPU twin: Cell::may_hold_better). The f32
// pass (`c` absent: exact_pass false) opens every node it cannot rule out; the exact pass
// also rules out, by the exact box distance, nodes that could only tie and hold no lower
// index, filling in the best's exact distance when only that decides.
fn may_hold_better(q: vec2<f32>, n: u32, node: TreeNode, best: ptr<function, Best>, exact_pass: bool, c: Exact) -> bool {
    if (*best).k == NO_LABEL {
        return true;
    }
    let bb = box_best(q, node);
    if bb.d - bb.e > (*best).d + (*best).e {
        return false;
    }
    if !exact_pass || node.min_index < (*best).k {
        return true;
    }
    if bb.d - bb.e >= (*best).d + (*best).e {
        return false;
    }
    let fb = boxes[n];
    let ox = box_offset64(c.fx, fb.lo_x, fb.hi_x);
    let oy = box_offset64(c.fy, fb.lo_y, fb.hi_y);
    *best = with_exact(c, *best);
    return less128(add128(sqr64(ox), sqr64(oy)), (*best).x);
}

// Pass outcomes.
const LABELLED: u32 = 0u;
const UNSURE: u32 = 1u;
const OUT_OF_BUDGET: u32 = 2u;

struct Outcome {
    status: u32,
    k: u32,
}

// One agent slot of a leaf, in the f32 pass; returns false when only the exact distances
// decide.
fn scan_fast(q: vec2<f32>, slot: u32, end: u32, best: ptr<function, Best>) -> bool {
    if slot >= end {
        return true;
    }
    let a = tree_agents[slot];
    let b = candidate(q, a.index, a.pos);
    let o = order(*best, b);
    if o == 1u {
        *best = b;
    }
    return o != 2u;
}

fn scan_exact(q: vec2<f32>, c: Exact, slot: u32, end: u32, best: ptr<function, Best>) {
    if slot < end {
        let a = tree_agents[slot];
        *best = better(c, *best, candidate(q, a.index, a.pos));
    }
}

// The tree query of cell (i, j) from the hint h (or NO_LABEL): the f32 pass, or the exact
// pass. A hint in the tree starts the search at its leaf, climbing from there.
fn search(i: u32, j: u32, h: u32, exact_pass: bool) -> Outcome {
    let q = vec2<f32>(f32(i), f32(j));
    var c = Exact(i, j, vec2<u32>(0u), vec2<u32>(0u));
    if exact_pass {
        c = exact_cell(i, j);
    }
    var best = hint_best(q, h);
    // Stackless traversal: the current node is (level t, position p in its level); bit b of
    // `first` says which child was taken first b levels above the current node. From a
    // leaf, as if every level's first choice had led there.
    var t = 0u;
    var p = 0u;
    var first = 0u;
    let leaf = hint_leaf(h);
    if leaf != NO_LABEL {
        t = info.depth;
        p = leaf;
        first = leaf;
    }
    var iterations = 0u;
    loop {
        let n = (1u << t) - 1u + p;
        let node = nodes[n];
        var advance = true;
        if may_hold_better(q, n, node, &best, exact_pass, c) {
            if t == info.depth {
                // The leaf's agents, written out (LEAF = 8): an inner loop would count
                // against the iteration limit too.
                let s = node.a;
                let end = s + node.b;
                if exact_pass {
                    scan_exact(q, c, s, end, &best);
                    scan_exact(q, c, s + 1u, end, &best);
                    scan_exact(q, c, s + 2u, end, &best);
                    scan_exact(q, c, s + 3u, end, &best);
                    scan_exact(q, c, s + 4u, end, &best);
                    scan_exact(q, c, s + 5u, end, &best);
                    scan_exact(q, c, s + 6u, end, &best);
                    scan_exact(q, c, s + 7u, end, &best);
                } else {
                    var sure = scan_fast(q, s, end, &best);
                    sure = scan_fast(q, s + 1u, end, &best) && sure;
                    sure = scan_fast(q, s + 2u, end, &best) && sure;
                    sure = scan_fast(q, s + 3u, end, &best) && sure;
                    sure = scan_fast(q, s + 4u, end, &best) && sure;
                    sure = scan_fast(q, s + 5u, end, &best) && sure;
                    sure = scan_fast(q, s + 6u, end, &best) && sure;
                    sure = scan_fast(q, s + 7u, end, &best) && sure;
                    if !sure {
                        return Outcome(UNSURE, NO_LABEL);
                    }
                }
            } else {
                let qa = select(q.x, q.y, node.b == 1u);
                let right = select(0u, 1u, qa >= bitcast<f32>(node.a));
                first = (first << 1u) | right;
                p = (p << 1u) | right;
                t += 1u;
                advance = false;
            }
        }
        if advance {
            // Climb past the levels where the current node is the second child taken, then
            // cross to the sibling.
            let taken_first = ~(p ^ first) & ((1u << t) - 1u);
            if taken_first == 0u {
                return Outcome(LABELLED, best.k);
            }
            let up = countTrailingZeros(taken_first);
            p = (p >> up) ^ 1u;
            first = first >> up;
            t -= up;
        }
        iterations += 1u;
        if iterations > info.budget {
            return Outcome(OUT_OF_BUDGET, NO_LABEL);
        }
    }
    return Outcome(OUT_OF_BUDGET, NO_LABEL);
}

fn enqueue_exact(cell: u32) {
    let slot = atomicAdd(&queue_exact[0], 1u);
    atomicStore(&queue_exact[1u + slot], cell);
}

fn enqueue_fallback(cell: u32) {
    let slot = atomicAdd(&queue_fallback[0], 1u);
    atomicStore(&queue_fallback[1u + slot], cell);
}

// The tree query of cell `id`: writes and returns its label, or queues it for the exact
// pass and returns NO_LABEL (also for invocations outside the grid).
fn certify_cell(id: vec3<u32>) -> u32 {
    if id.x >= params.width || id.y >= params.height {
        return NO_LABEL;
    }
    let cell = cell_index(id.x, id.y);
    let out = search(id.x, id.y, hint_of(cell), false);
    if out.status == LABELLED {
        labels[cell] = out.k;
        return out.k;
    }
    enqueue_exact(cell);
    return NO_LABEL;
}

// Brute force for cell `id`, in f32 alone: writes and returns its label, or queues it for
// the fallback (which compares exactly) and returns NO_LABEL.
fn brute_cell(id: vec3<u32>) -> u32 {
    if id.x >= params.width || id.y >= params.height {
        return NO_LABEL;
    }
    let cell = cell_index(id.x, id.y);
    if params.n_agents > info.budget {
        enqueue_fallback(cell);
        return NO_LABEL;
    }
    let q = vec2<f32>(f32(id.x), f32(id.y));
    var best = no_best();
    for (var k = 0u; k < params.n_agents; k++) {
        let b = candidate(q, k, agents[k]);
        let o = order(best, b);
        if o == 2u {
            enqueue_fallback(cell);
            return NO_LABEL;
        }
        if o == 1u {
            best = b;
        }
    }
    labels[cell] = best.k;
    return best.k;
}

@compute @workgroup_size(16, 16)
fn certify(@builtin(global_invocation_id) id: vec3<u32>) {
    certify_cell(id);
}

@compute @workgroup_size(16, 16)
fn brute(@builtin(global_invocation_id) id: vec3<u32>) {
    brute_cell(id);
}

// Workgroup counts covering `items` groups, folded into 2-D below the per-dimension limit.
fn write_size(at: u32, groups: u32) {
    sizes[at] = min(groups, 65535u);
    sizes[at + 1u] = select(1u, (groups + 65534u) / 65535u, groups > 0u);
    sizes[at + 2u] = 1u;
}

@compute @workgroup_size(1)
fn exact_args() {
    write_size(0u, (atomicLoad(&queue_exact[0]) + 63u) / 64u);
}

@compute @workgroup_size(64)
fn exact_query(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let slot = (wg.y * groups.x + wg.x) * 64u + t;
    if slot >= atomicLoad(&queue_exact[0]) {
        return;
    }
    let cell = atomicLoad(&queue_exact[1u + slot]);
    let i = cell % params.width;
    let j = cell / params.width;
    let out = search(i, j, hint_of(cell), true);
    if out.status == LABELLED {
        labels[cell] = out.k;
    } else {
        enqueue_fallback(cell);
    }
}

@compute @workgroup_size(1)
fn overflow_args() {
    write_size(4u, atomicLoad(&queue_fallback[0]));
}

var<workgroup> wg_d: array<f32, 256>;
var<workgroup> wg_e: array<f32, 256>;
var<workgroup> wg_k: array<u32, 256>;
var<workgroup> wg_x: array<vec4<u32>, 256>;

fn scan_all(q: vec2<f32>, c: Exact, k: u32, best: Best) -> Best {
    if k < params.n_agents {
        return better(c, best, candidate(q, k, agents[k]));
    }
    return best;
}

// One workgroup per queued cell: invocation t compares agents t * 4 + 1024 m .. + 3, written
// out (an inner loop would count against the iteration limit too), then a tree reduction by
// the same comparison.
@compute @workgroup_size(256)
fn overflow(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let slot = wg.y * groups.x + wg.x;
    let live = slot < atomicLoad(&queue_fallback[0]);
    var cell = 0u;
    if live {
        cell = atomicLoad(&queue_fallback[1u + slot]);
    }
    let i = cell % params.width;
    let j = cell / params.width;
    let q = vec2<f32>(f32(i), f32(j));
    let c = exact_cell(i, j);
    var best = no_best();
    if live {
        for (var base = t * 4u; base < params.n_agents; base += 1024u) {
            best = scan_all(q, c, base, best);
            best = scan_all(q, c, base + 1u, best);
            best = scan_all(q, c, base + 2u, best);
            best = scan_all(q, c, base + 3u, best);
        }
        if best.k != NO_LABEL {
            best = with_exact(c, best);
        }
    }
    wg_d[t] = best.d;
    wg_e[t] = best.e;
    wg_k[t] = best.k;
    wg_x[t] = best.x;
    workgroupBarrier();
    for (var s = 128u; s > 0u; s >>= 1u) {
        if t < s {
            let a = Best(wg_d[t], wg_e[t], wg_k[t], true, wg_x[t]);
            let b = Best(wg_d[t + s], wg_e[t + s], wg_k[t + s], true, wg_x[t + s]);
            let w = better(c, a, b);
            wg_d[t] = w.d;
            wg_e[t] = w.e;
            wg_k[t] = w.k;
            wg_x[t] = w.x;
        }
        workgroupBarrier();
    }
    if live && t == 0u {
        labels[cell] = wg_k[0];
    }
}
