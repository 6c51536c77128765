// Geodesic labels by a synchronous (Jacobi) relaxation: every free cell holds
// (dist, owner, anchor, g, first) and takes, each iteration, the best candidate its changed
// neighbours offer (their anchor when visible, else a convex corner of their cell visible from
// both, else their centre), ties (dist, owner) lexicographic, the first strictly better in
// the fixed neighbour order. Integer arithmetic only (points in 1/64 cell, lengths in 1/256
// of the larger cell side by an exact 64-bit square root), so the CPU twin
// (src/labels/geodesic_sweep.rs) gives the same states bit for bit. The line of sight is
// obstacles/mask.rs's grid walk with crossings ordered exactly by cross-multiplication.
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
@group(0) @binding(2) var<storage, read> src: array<CellState>;
@group(0) @binding(3) var<storage, read_write> dst: array<CellState>;
@group(0) @binding(4) var<storage, read_write> counter: array<atomic<u32>>;
@group(0) @binding(5) var<storage, read> seed_list: array<u32>;
@group(0) @binding(6) var<storage, read_write> labels: array<u32>;
@group(0) @binding(7) var<storage, read_write> mass_labels: array<u32>;
@group(0) @binding(8) var<storage, read_write> first: array<vec2<u32>>;
// The cells `relax` recomputes this iteration (those with a changed neighbour); work_args:
// words 3 and 4 the list's length and the count being built; work_dispatch: the indirect
// dispatch size of `relax` (a buffer of its own: `relax` binds work_args).
@group(0) @binding(9) var<storage, read_write> work: array<u32>;
@group(0) @binding(10) var<storage, read_write> work_args: array<atomic<u32>>;
@group(0) @binding(11) var<storage, read_write> work_dispatch: array<u32>;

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
            let l = mul_wide(u32(x.e), u32(ry));
            let r = mul_wide(u32(y.e), u32(rx));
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
        }
        if y_here {
            y.cell += y.step;
            y.e += SUB;
            y.line += y.step;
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

// Every cell to UNREACHED.
@compute @workgroup_size(16, 16)
fn init(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= gp.width || id.y >= gp.height {
        return;
    }
    dst[id.y * gp.width + id.x] = CellState(NONE, NONE, 0u, 0u, NONE, NONE, NONE, 0u);
}

// The seeded cells (9 words each: cell, then the state).
@compute @workgroup_size(64)
fn seed(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= gp.n_seeds {
        return;
    }
    let b = id.x * 9u;
    dst[seed_list[b]] = CellState(seed_list[b + 1u], seed_list[b + 2u], seed_list[b + 3u],
        seed_list[b + 4u], seed_list[b + 5u], seed_list[b + 6u], seed_list[b + 7u], seed_list[b + 8u]);
}

fn in_grid(i: i32, j: i32) -> bool {
    return i >= 0 && j >= 0 && i < i32(gp.width) && j < i32(gp.height);
}

// One iteration, first half: every cell copied to dst unchanged; the free cells with a
// neighbour that changed in the last iteration listed for `relax` (only they can change:
// an unchanged neighbour offers what it offered before). A software adapter runs masked
// lanes through the whole of `relax`'s code, so the list keeps that code off the many cells
// that have nothing to do.
@compute @workgroup_size(16, 16)
fn mark(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= gp.width || id.y >= gp.height {
        return;
    }
    let ni = i32(id.x);
    let nj = i32(id.y);
    let n = id.y * gp.width + id.x;
    var own = src[n];
    own.changed = 0u;
    dst[n] = own;
    var any = false;
    for (var k = 0; k < 9; k++) {
        let ci = ni + k % 3 - 1;
        let cj = nj + k / 3 - 1;
        if k != 4 && in_grid(ci, cj) && src[u32(cj) * gp.width + u32(ci)].changed == 1u {
            any = true;
        }
    }
    if any && !blocked(ni, nj) {
        work[atomicAdd(&work_args[4], 1u)] = n;
    }
}

// The dispatch size of `relax` over the list (64 cells a workgroup, in 2D past 32768
// workgroups), and the count reset for the next `mark`.
@compute @workgroup_size(1)
fn work_size() {
    let c = atomicLoad(&work_args[4]);
    let groups = (c + 63u) / 64u;
    let x = min(groups, 32768u);
    work_dispatch[0] = max(x, 1u);
    work_dispatch[1] = select(1u, (groups + x - 1u) / max(x, 1u), x > 0u);
    work_dispatch[2] = 1u;
    atomicStore(&work_args[3], c);
    atomicStore(&work_args[4], 0u);
}

// One iteration, second half: each listed cell's state from src (geodesic_sweep::relax_cell);
// counts the changed cells.
@compute @workgroup_size(64)
fn relax(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) t: u32,
) {
    let slot = (wg.y * groups.x + wg.x) * 64u + t;
    if slot >= atomicLoad(&work_args[3]) {
        return;
    }
    let n = work[slot];
    let ni = i32(n % gp.width);
    let nj = i32(n / gp.width);
    let w = i32(gp.width);
    var best = src[n];
    best.changed = 0u;
    let tx = centre(ni);
    let ty = centre(nj);
    for (var k = 0; k < 8; k++) {
        // geodesic_sweep::NEIGHBOURS: the 3x3 block row by row, the centre left out.
        let at = select(k, k + 1, k >= 4);
        let di = at % 3 - 1;
        let dj = at / 3 - 1;
        let ci = ni + di;
        let cj = nj + dj;
        if blocked(ci, cj) || (di != 0 && dj != 0 && corner_blocked(max(ci, ni), max(cj, nj))) {
            continue;
        }
        let s = src[cj * w + ci];
        if s.changed == 0u {
            continue;
        }
        let c = candidate(s, ci, cj, tx, ty, best.dist, best.owner);
        if c.changed == 1u {
            best = c;
        }
    }
    dst[n] = best;
    if best.changed == 1u {
        atomicAdd(&counter[0], 1u);
    }
}

// Labels from the final states: the owner within `limit` (else NO_LABEL, as for blocked
// cells); in `mass_labels` free cells nobody owns get `uncovered`; `first` the first bend.
@compute @workgroup_size(16, 16)
fn finish(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= gp.width || id.y >= gp.height {
        return;
    }
    let c = id.y * gp.width + id.x;
    let s = src[c];
    let kept = s.owner != NONE && s.dist <= gp.limit;
    labels[c] = select(NONE, s.owner, kept);
    let free = !blocked(i32(id.x), i32(id.y));
    mass_labels[c] = select(select(NONE, gp.uncovered, free), s.owner, kept);
    first[c] = select(vec2<u32>(NONE, NONE), vec2<u32>(s.fx, s.fy), kept);
}
