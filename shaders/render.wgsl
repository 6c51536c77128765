// Frame rendering: one invocation per pixel, one 16x16 workgroup per binning tile.
//
// Inputs (see src/render/encode.rs): params; density and labels per grid cell (row-major,
// row 0 at the bottom); pixel_cells (grid column per picture column, then grid row per
// picture row, NO_CELL outside the world); colours (colour map, then agent palette, then the
// blocked and the unreached cell colour: labels BLOCKED_LABEL and NO_LABEL are flat); prims
// (vector shapes in drawing order, pixel coordinates) and the per-tile shape lists.
// Output: out[y * width + x] = RGBA8 packed little-endian (r in the low byte), row 0 at the top.
//
// The CPU twin is src/render/cpu.rs: keep the arithmetic, and its order, identical.

struct Params {
    width: u32,
    height: u32,
    grid_w: u32,
    grid_h: u32,
    tiles_x: u32,
    lut_len: u32,
    palette_len: u32,
    tint: u32,
    cmin: f32,
    inv_range: f32,
    border_alpha: f32,
    tint_alpha: f32,
    background: vec4<f32>,
}

struct Prim {
    p0: vec2<f32>,
    p1: vec2<f32>,
    p2: vec2<f32>,
    half_width: f32,
    kind: u32,
    colour: vec4<f32>,
    bbox: vec4<f32>,
}

const TILE: u32 = 16u;
const NO_CELL: u32 = 0xffffffffu;
const NO_LABEL: u32 = 0xffffffffu;
const BLOCKED_LABEL: u32 = 0xfffffffeu;
const KIND_SEGMENT: u32 = 0u;
const KIND_TRIANGLE: u32 = 1u;
const KIND_BOX: u32 = 2u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> density: array<f32>;
@group(0) @binding(2) var<storage, read> labels: array<u32>;
@group(0) @binding(3) var<storage, read> pixel_cells: array<u32>;
@group(0) @binding(4) var<storage, read> colours: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> prims: array<Prim>;
@group(0) @binding(6) var<storage, read> tile_offsets: array<u32>;
@group(0) @binding(7) var<storage, read> tile_prims: array<u32>;
@group(0) @binding(8) var<storage, read_write> out: array<u32>;

// a + (b - a) * t, written out so that both renderers round alike.
fn mix3(a: vec3<f32>, b: vec3<f32>, t: f32) -> vec3<f32> {
    return vec3<f32>(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t, a.z + (b.z - a.z) * t);
}

fn len2(x: f32, y: f32) -> f32 {
    return sqrt(x * x + y * y);
}

fn lut(t_in: f32) -> vec3<f32> {
    let n = params.lut_len;
    let t = clamp(t_in, 0.0, 1.0);
    let x = t * f32(n - 1u);
    let i = min(u32(floor(x)), n - 2u);
    let f = x - f32(i);
    let a = colours[i].xyz;
    let b = colours[i + 1u].xyz;
    return mix3(a, b, f);
}

fn coverage(p: Prim, x: f32, y: f32) -> f32 {
    var d = 3.0e38;
    if (p.kind == KIND_SEGMENT) {
        let pax = x - p.p0.x;
        let pay = y - p.p0.y;
        let bax = p.p1.x - p.p0.x;
        let bay = p.p1.y - p.p0.y;
        let h = clamp((pax * bax + pay * bay) / max(bax * bax + bay * bay, 1e-12), 0.0, 1.0);
        d = len2(pax - bax * h, pay - bay * h) - p.half_width;
    } else if (p.kind == KIND_TRIANGLE) {
        var v = array<vec2<f32>, 3>(p.p0, p.p1, p.p2);
        d = -3.0e38;
        for (var i = 0u; i < 3u; i++) {
            let a = v[i];
            let b = v[(i + 1u) % 3u];
            let ex = b.x - a.x;
            let ey = b.y - a.y;
            let e = max(len2(ex, ey), 1e-6);
            d = max(d, (ey * (x - a.x) - ex * (y - a.y)) / e);
        }
    } else if (p.kind == KIND_BOX) {
        d = max(max(p.p0.x - x, x - p.p1.x), max(p.p0.y - y, y - p.p1.y));
    }
    return clamp(0.5 - d, 0.0, 1.0);
}

fn quantise(v: f32) -> u32 {
    return u32(floor(clamp(v, 0.0, 1.0) * 255.0 + 0.5));
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let px = gid.x;
    let py = gid.y;
    if (px >= params.width || py >= params.height) {
        return;
    }
    let ci = pixel_cells[px];
    let cj = pixel_cells[params.width + py];
    var c: vec3<f32>;
    if (ci == NO_CELL || cj == NO_CELL) {
        c = params.background.xyz;
    } else {
        let cell = cj * params.grid_w + ci;
        let label = labels[cell];
        if (label == BLOCKED_LABEL || label == NO_LABEL) {
            c = colours[params.lut_len + params.palette_len + select(0u, 1u, label == NO_LABEL)].xyz;
        } else {
            let t = clamp((density[cell] - params.cmin) * params.inv_range, 0.0, 1.0);
            c = lut(t);
            if (params.tint != 0u) {
                let tint = colours[params.lut_len + label % params.palette_len].xyz;
                c = mix3(c, tint, params.tint_alpha);
            }
        }
        var border = false;
        if (px + 1u < params.width) {
            let ci2 = pixel_cells[px + 1u];
            border = border || (ci2 != NO_CELL && labels[cj * params.grid_w + ci2] != label);
        }
        if (py + 1u < params.height) {
            let cj2 = pixel_cells[params.width + py + 1u];
            border = border || (cj2 != NO_CELL && labels[cj2 * params.grid_w + ci] != label);
        }
        if (border) {
            c = mix3(c, vec3<f32>(1.0, 1.0, 1.0), params.border_alpha);
        }
    }
    let x = f32(px) + 0.5;
    let y = f32(py) + 0.5;
    let tile = (py / TILE) * params.tiles_x + px / TILE;
    let end = tile_offsets[tile + 1u];
    for (var k = tile_offsets[tile]; k < end; k++) {
        let prim = prims[tile_prims[k]];
        let b = prim.bbox;
        if (x < b.x || x > b.z || y < b.y || y > b.w) {
            continue;
        }
        let a = prim.colour.w * coverage(prim, x, y);
        c = mix3(c, prim.colour.xyz, a);
    }
    out[py * params.width + px] = quantise(c.x) | (quantise(c.y) << 8u) | (quantise(c.z) << 16u)
        | (255u << 24u);
}
