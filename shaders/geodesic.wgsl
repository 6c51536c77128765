// Geodesic labels by a synchronous (Jacobi) relaxation: every free cell holds
// (dist, owner, anchor, g, first) and takes, each iteration, the best candidate its changed
// neighbours offer (their anchor when visible, else a convex corner of their cell visible from
// both, else their centre), ties (dist, owner) lexicographic, the first strictly better in
// the fixed neighbour order. Integer arithmetic only (points in 1/64 cell, lengths in 1/256
// of the larger cell side by an exact 64-bit square root), so the CPU twin
// (src/labels/geodesic_sweep.rs) gives the same states bit for bit. The line of sight is
// obstacles/mask.rs's grid walk with crossings ordered exactly by cross-multiplication.
// Start (geodesic_sweep/start.rs): cells settled by line of sight (host-computed owners) are
// final; only the frontier next to unsettled cells starts changed. Each iteration works on
// lists only (mark, work_size, relax, apply, changed_size), never the whole grid.
// Prepended: wide.wgsl (mul_wide).

struct GeoParams {
    width: u32,
    height: u32,
    n_seeds: u32,
    wx: u32,
    wy: u32,
    // Largest dist kept by `finish` (the range in units).
    limit: u32,
    // The label `finish` gives free cells nobody owns in `mass_labels` (the agent count).
    uncovered: u32,
    _pad: u32,
}

struct CellState {
    dist: u32,
    owner: u32,
    ax: u32,
    ay: u32,
    g: u32,
    fx: u32,
    fy: u32,
    changed: u32,
}

const NONE: u32 = 0xffffffffu;
const SATURATED: u32 = 0xfffffffeu;
const SUB: i32 = 64;

@group(0) @binding(0) var<uniform> gp: GeoParams;
@group(0) @binding(1) var<storage, read> mask: array<u32>;
// Every cell's state (`changed` always 0 here: `stamp` says which changed when).
@group(0) @binding(2) var<storage, read_write> states: array<CellState>;
// `relax`'s results, one per listed cell (slot order), applied after it by `apply`.
@group(0) @binding(3) var<storage, read_write> next: array<CellState>;
// Changed cells per iteration of the batch (slot (k - 1) % BATCH).
@group(0) @binding(4) var<storage, read_write> counter: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read> seed_list: array<u32>;
@group(0) @binding(6) var<storage, read_write> labels: array<u32>;
@group(0) @binding(7) var<storage, read_write> mass_labels: array<u32>;
@group(0) @binding(8) var<storage, read_write> first: array<vec2<u32>>;
// The cells `relax` recomputes this iteration (free neighbours of the changed cells).
@group(0) @binding(9) var<storage, read_write> work: array<u32>;
// Words: 0 the changed list's length, 1 the work list being built, 2 its length, 3 the
// changed list being built, 4 the iteration number k (from 1; 0 before the first), 5 the
// frontier list's length, 6 the last iteration a frontier cell joins at.
@group(0) @binding(10) var<storage, read_write> args: array<atomic<u32>>;
// The indirect dispatch sizes over the work list and over the changed list (buffers of
// their own: the size passes bind `args`).
@group(0) @binding(11) var<storage, read_write> work_dispatch: array<u32>;
@group(0) @binding(12) var<storage, read_write> changed_list: array<u32>;
@group(0) @binding(13) var<storage, read_write> changed_dispatch: array<u32>;
// Per cell: k + 1 where iteration k (0: the start) last changed it, 0 never.
@group(0) @binding(14) var<storage, read_write> stamp: array<u32>;
// Per cell: the last iteration that listed it for `relax` (dedup), 0 never.
@group(0) @binding(15) var<storage, read_write> listed: array<atomic<u32>>;
// Per cell: the owner line of sight settles it to, NONE elsewhere; per agent its anchor.
@group(0) @binding(16) var<storage, read> owners: array<u32>;
@group(0) @binding(17) var<storage, read> anchors: array<vec2<u32>>;
// The frontier cells (each joins when `stamp` says), and the dispatch size over them.
@group(0) @binding(18) var<storage, read_write> frontier_list: array<u32>;
@group(0) @binding(19) var<storage, read_write> frontier_dispatch: array<u32>;

fn blocked(i: i32, j: i32) -> bool {
    if i < 0 || j < 0 || i >= i32(gp.width) || j >= i32(gp.height) {
        return true;
    }
    let c = u32(j) * gp.width + u32(i);
    return ((mask[c >> 5u] >> (c & 31u)) & 1u) == 1u;
}

// Blocked flags of the four cells around corner (u, v) as a count and the pinch test.
fn corner_blocked(u: i32, v: i32) -> bool {
    let a = blocked(u - 1, v - 1);
    let b = blocked(u, v - 1);
    let c = blocked(u - 1, v);
    let d = blocked(u, v);
    return (a && b && c && d) || (a && d && !b && !c) || (b && c && !a && !d);
}

fn convex_corner(u: i32, v: i32) -> bool {
    let n = select(0u, 1u, blocked(u - 1, v - 1)) + select(0u, 1u, blocked(u, v - 1))
        + select(0u, 1u, blocked(u - 1, v)) + select(0u, 1u, blocked(u, v));
    return n == 1u;
}

fn add_sat(a: u32, b: u32) -> u32 {
    let s = a + b;
    return select(min(s, SATURATED), SATURATED, s < a);
}

fn gt64(a: vec2<u32>, b: vec2<u32>) -> bool {
    return a.y > b.y || (a.y == b.y && a.x > b.x);
}

// floor(sqrt(q)) for q < 2^62: an f32 estimate (within a few hundred of the root), then an
// exact binary search over the 11 bits around it.
fn isqrt64(q: vec2<u32>) -> u32 {
    let e = u32(sqrt(f32(q.y) * 4294967296.0 + f32(q.x)));
    var r = select(0u, e - 1024u, e > 1024u);
    for (var b = 1024u; b > 0u; b = b >> 1u) {
        let t = r + b;
        if !gt64(mul_wide(t, t), q) {
            r = t;
        }
    }
    return r;
}

// Length units between two fixed-point points (Units::len).
fn len(ax: u32, ay: u32, bx: u32, by: u32) -> u32 {
    let a = (max(ax, bx) - min(ax, bx)) * gp.wx;
    let b = (max(ay, by) - min(ay, by)) * gp.wy;
    let sa = mul_wide(a, a);
    let sb = mul_wide(b, b);
    let lo = sa.x + sb.x;
    let q = vec2<u32>(lo, sa.y + sb.y + select(0u, 1u, lo < sb.x));
    return (isqrt64(q) + 128u) >> 8u;
}

fn floor_div(a: i32, s: i32) -> i32 {
    return select(a / s, (a - s + 1) / s, a < 0);
}

fn piece_blocked(i: i32, j: i32, on_x: bool, on_y: bool) -> bool {
    if on_x {
        return blocked(i - 1, j) && blocked(i, j);
    }
    if on_y {
        return blocked(i, j - 1) && blocked(i, j);
    }
    return blocked(i, j);
}

// Per axis of the walk: the cell before the first crossing, the step, the offset to the next
// grid line, the line's index, and whether the axis crosses lines at all.
struct Axis {
    cell: i32,
    step: i32,
    e: i32,
    line: i32,
    moves: bool,
}

fn axis(a: i32, d: i32, along: bool) -> Axis {
    if along || d == 0 {
        return Axis(floor_div(a, SUB), 0, 0, 0, false);
    }
    if d > 0 {
        let line = floor_div(a + SUB - 1, SUB);
        return Axis(line - 1, 1, line * SUB - a, line, true);
    }
    let line = floor_div(a, SUB);
    return Axis(line, -1, a - line * SUB, line, true);
}

fn add64_u32(a: vec2<u32>, b: u32) -> vec2<u32> {
    let lo = a.x + b;
    return vec2<u32>(lo, a.y + select(0u, 1u, lo < b));
}

// geodesic_sweep::visible.
fn visible(pax: u32, pay: u32, pbx: u32, pby: u32) -> bool {
    let ax = i32(pax);
    let ay = i32(pay);
    let dx = i32(pbx) - ax;
    let dy = i32(pby) - ay;
    let on_x = dx == 0 && ax % SUB == 0;
    let on_y = dy == 0 && ay % SUB == 0;
    if dx == 0 && dy == 0 {
        return !piece_blocked(floor_div(ax, SUB), floor_div(ay, SUB), on_x, on_y);
    }
    var x = axis(ax, dx, on_x);
    var y = axis(ay, dy, on_y);
    let rx = abs(dx);
    let ry = abs(dy);
    // x.e * ry and y.e * rx (64-bit), kept up to date by adding SUB * ry or SUB * rx
    // (below 2^23) at each crossing instead of multiplying at each step.
    var l = mul_wide(u32(x.e), u32(ry));
    var r = mul_wide(u32(y.e), u32(rx));
    let dl = u32(SUB * ry);
    let dr = u32(SUB * rx);
    var ended_at_b = false;
    loop {
        let x_ok = x.moves && x.e <= rx;
        let y_ok = y.moves && y.e <= ry;
        if !x_ok && !y_ok {
            return ended_at_b || !piece_blocked(x.cell, y.cell, on_x, on_y);
        }
        var x_here = x_ok;
        var y_here = y_ok;
        if x_ok && y_ok {
            x_here = !gt64(l, r);
            y_here = !gt64(r, l);
        }
        let at_start = (x_here && x.e == 0) || (y_here && y.e == 0);
        if !at_start && piece_blocked(x.cell, y.cell, on_x, on_y) {
            return false;
        }
        if on_x {
            if corner_blocked(ax / SUB, y.line) {
                return false;
            }
        } else if on_y {
            if corner_blocked(x.line, ay / SUB) {
                return false;
            }
        } else if x_here && y_here {
            if corner_blocked(x.line, y.line) {
                return false;
            }
        }
        ended_at_b = (x_here && x.e == rx) || (y_here && y.e == ry);
        if x_here {
            x.cell += x.step;
            x.e += SUB;
            x.line += x.step;
            l = add64_u32(l, dl);
        }
        if y_here {
            y.cell += y.step;
            y.e += SUB;
            y.line += y.step;
            r = add64_u32(r, dr);
        }
    }
    return false;
}

fn centre(i: i32) -> u32 {
    return u32(i) * u32(SUB) + u32(SUB / 2);
}

fn less(ad: u32, ao: u32, bd: u32, bo: u32) -> bool {
    return ad < bd || (ad == bd && ao < bo);
}

fn first_or(s: CellState, x: u32, y: u32) -> vec2<u32> {
    if s.fx == NONE {
        return vec2<u32>(x, y);
    }
    return vec2<u32>(s.fx, s.fy);
}

// geodesic_sweep::candidate: the state neighbour `s` in cell (ci, cj) offers the cell with
// centre (tx, ty), or `changed == 0` when it cannot beat (bd, bo).
fn candidate(s: CellState, ci: i32, cj: i32, tx: u32, ty: u32, bd: u32, bo: u32) -> CellState {
    var nothing = s;
    nothing.changed = 0u;
    let direct = add_sat(s.g, len(s.ax, s.ay, tx, ty));
    if !less(direct, s.owner, bd, bo) {
        return nothing;
    }
    if visible(s.ax, s.ay, tx, ty) {
        var c = s;
        c.dist = direct;
        c.changed = 1u;
        return c;
    }
    var corner = nothing;
    for (var k = 0; k < 4; k++) {
        let u = ci + (k & 1);
        let v = cj + (k >> 1u);
        if !convex_corner(u, v) {
            continue;
        }
        let qx = u32(u * SUB);
        let qy = u32(v * SUB);
        let g = add_sat(s.g, len(s.ax, s.ay, qx, qy));
        let dist = add_sat(g, len(qx, qy, tx, ty));
        if corner.changed == 1u && corner.dist <= dist {
            continue;
        }
        if visible(qx, qy, tx, ty) && visible(s.ax, s.ay, qx, qy) {
            let f = first_or(s, qx, qy);
            corner = CellState(dist, s.owner, qx, qy, g, f.x, f.y, 1u);
        }
    }
    var cand = corner;
    if corner.changed == 0u {
        let cx = centre(ci);
        let cy = centre(cj);
        let f = first_or(s, cx, cy);
        cand = CellState(add_sat(s.dist, len(cx, cy, tx, ty)), s.owner, cx, cy, s.dist, f.x, f.y, 1u);
    }
    if less(cand.dist, cand.owner, bd, bo) {
        return cand;
    }
    return nothing;
}

// Every cell's starting state: the line-of-sight owner's straight line, else UNREACHED
// (geodesic_sweep::visible_state).
@compute @workgroup_size(16, 16)
fn seed_visible(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= gp.width || id.y >= gp.height {
        return;
    }
    let c = id.y * gp.width + id.x;
    let o = owners[c];
    if o == NONE {
        states[c] = CellState(NONE, NONE, 0u, 0u, NONE, NONE, NONE, 0u);
        return;
    }
    let a = anchors[o];
    let d = add_sat(0u, len(a.x, a.y, centre(i32(id.x)), centre(i32(id.y))));
    states[c] = CellState(d, o, a.x, a.y, 0u, NONE, NONE, 0u);
}

// The agents' own seeds in unsettled cells (9 words each: cell, then the state).
@compute @workgroup_size(64)
fn seed(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= gp.n_seeds {
        return;
    }
    let b = id.x * 9u;
    states[seed_list[b]] = CellState(seed_list[b + 1u], seed_list[b + 2u], seed_list[b + 3u],
        seed_list[b + 4u], seed_list[b + 5u], seed_list[b + 6u], seed_list[b + 7u], 0u);
}

fn in_grid(i: i32, j: i32) -> bool {
    return i >= 0 && j >= 0 && i < i32(gp.width) && j < i32(gp.height);
}

// The starting changed cells (geodesic_sweep::on_frontier): held, with a free neighbour not
// settled by line of sight that is held by someone else or nobody; stamped as changed in
// iteration 0 and listed.
@compute @workgroup_size(16, 16)
fn frontier(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= gp.width || id.y >= gp.height {
        return;
    }
    let n = id.y * gp.width + id.x;
    let owner = states[n].owner;
    if owner == NONE {
        return;
    }
    var any = false;
    for (var k = 0; k < 9; k++) {
        let ci = i32(id.x) + k % 3 - 1;
        let cj = i32(id.y) + k / 3 - 1;
        if k == 4 || blocked(ci, cj) {
            continue;
        }
        let m = u32(cj) * gp.width + u32(ci);
        if owners[m] == NONE && states[m].owner != owner {
            any = true;
        }
    }
    if any {
        // geodesic_sweep::activation: joins at iteration a + 1, as if changed in iteration a.
        let s = states[n];
        let ai = i32(min(s.ax / u32(SUB), gp.width - 1u));
        let aj = i32(min(s.ay / u32(SUB), gp.height - 1u));
        let a = u32(max(abs(i32(id.x) - ai), abs(i32(id.y) - aj)));
        stamp[n] = a + 1u;
        atomicMax(&args[6], a);
        frontier_list[atomicAdd(&args[5], 1u)] = n;
    }
}

// The workgroups of a list pass over `count` entries (64 a workgroup, in 2D past 32768).
fn list_groups(count: u32) -> vec3<u32> {
    let groups = (count + 63u) / 64u;
    let x = min(groups, 32768u);
    return vec3<u32>(max(x, 1u), select(1u, (groups + x - 1u) / max(x, 1u), x > 0u), 1u);
}

fn list_slot(wg: vec3<u32>, groups: vec3<u32>, t: u32) -> u32 {
    return (wg.y * groups.x + wg.x) * 64u + t;
}

// After the start and after each `apply`: the changed list frozen for `mark`, the next
// iteration's number.
@compute @workgroup_size(1)
fn changed_size() {
    let c = atomicLoad(&args[3]);
    let g = list_groups(c);
    changed_dispatch[0] = g.x;
    changed_dispatch[1] = g.y;
    changed_dispatch[2] = g.z;
    atomicStore(&args[0], c);
    atomicStore(&args[3], 0u);
    atomicAdd(&args[4], 1u);
    let f = list_groups(atomicLoad(&args[5]));
    frontier_dispatch[0] = f.x;
    frontier_dispatch[1] = f.y;
    frontier_dispatch[2] = f.z;
}

// Lists cell c's free unsettled neighbours for `relax` in iteration k, each once.
fn list_neighbours(c: u32, k: u32) {
    let ci = i32(c % gp.width);
    let cj = i32(c / gp.width);
    for (var q = 0; q < 9; q++) {
        let ni = ci + q % 3 - 1;
        let nj = cj + q / 3 - 1;
        if q == 4 || blocked(ni, nj) {
            continue;
        }
        let n = u32(nj) * gp.width + u32(ni);
        // Cells settled by line of sight are final.
        if owners[n] != NONE {
            continue;
        }
        if atomicExchange(&listed[n], k) != k {
            work[atomicAdd(&args[1], 1u)] = n;
        }
    }
}

// One iteration, first pass (b): the frontier cells joining now (stamped k) list their
// neighbours.
@compute @workgroup_size(64)
fn mark_frontier(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let slot = list_slot(wg, groups, t);
    if slot >= atomicLoad(&args[5]) {
        return;
    }
    let k = atomicLoad(&args[4]);
    let f = frontier_list[slot];
    if stamp[f] == k {
        list_neighbours(f, k);
    }
}

// One iteration, first pass: the free unsettled neighbours of the cells changed in the last
// iteration (only they can change: an unchanged neighbour offers what it offered before),
// each once.
@compute @workgroup_size(64)
fn mark(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let slot = list_slot(wg, groups, t);
    if slot >= atomicLoad(&args[0]) {
        return;
    }
    list_neighbours(changed_list[slot], atomicLoad(&args[4]));
}

// The work list frozen for `relax` and `apply`, and its dispatch size.
@compute @workgroup_size(1)
fn work_size() {
    let c = atomicLoad(&args[1]);
    let g = list_groups(c);
    work_dispatch[0] = g.x;
    work_dispatch[1] = g.y;
    work_dispatch[2] = g.z;
    atomicStore(&args[2], c);
    atomicStore(&args[1], 0u);
}

// One iteration, second pass: each listed cell's next state from the states of its
// neighbours that changed in the last iteration (geodesic_sweep::relax_cell), into `next`.
@compute @workgroup_size(64)
fn relax(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let slot = list_slot(wg, groups, t);
    if slot >= atomicLoad(&args[2]) {
        return;
    }
    let k = atomicLoad(&args[4]);
    let n = work[slot];
    let ni = i32(n % gp.width);
    let nj = i32(n / gp.width);
    let w = i32(gp.width);
    var best = states[n];
    best.changed = 0u;
    let tx = centre(ni);
    let ty = centre(nj);
    for (var q = 0; q < 8; q++) {
        // geodesic_sweep::NEIGHBOURS: the 3x3 block row by row, the centre left out.
        let at = select(q, q + 1, q >= 4);
        let di = at % 3 - 1;
        let dj = at / 3 - 1;
        let ci = ni + di;
        let cj = nj + dj;
        if blocked(ci, cj) || (di != 0 && dj != 0 && corner_blocked(max(ci, ni), max(cj, nj))) {
            continue;
        }
        let m = u32(cj * w + ci);
        if stamp[m] != k {
            continue;
        }
        let c = candidate(states[m], ci, cj, tx, ty, best.dist, best.owner);
        if c.changed == 1u {
            best = c;
        }
    }
    next[slot] = best;
}

// One iteration, last pass: the changed cells' new states, stamped, listed and counted.
@compute @workgroup_size(64)
fn apply(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let slot = list_slot(wg, groups, t);
    if slot >= atomicLoad(&args[2]) {
        return;
    }
    var s = next[slot];
    if s.changed == 0u {
        return;
    }
    let k = atomicLoad(&args[4]);
    let n = work[slot];
    s.changed = 0u;
    states[n] = s;
    stamp[n] = k + 1u;
    changed_list[atomicAdd(&args[3], 1u)] = n;
    atomicAdd(&counter[(k - 1u) % arrayLength(&counter)], 1u);
}

// Labels from the final states: the owner within `limit` (else NO_LABEL, as for blocked
// cells); in `mass_labels` free cells nobody owns get `uncovered`; `first` the first bend.
@compute @workgroup_size(16, 16)
fn finish(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= gp.width || id.y >= gp.height {
        return;
    }
    let c = id.y * gp.width + id.x;
    let s = states[c];
    let kept = s.owner != NONE && s.dist <= gp.limit;
    labels[c] = select(NONE, s.owner, kept);
    let free = !blocked(i32(id.x), i32(id.y));
    mass_labels[c] = select(select(NONE, gp.uncovered, free), s.owner, kept);
    first[c] = select(vec2<u32>(NONE, NONE), vec2<u32>(s.fx, s.fy), kept);
}
