//! The scene encoding both renderers read: geometry in pixels, binned into tiles.
//!
//! Input: a validated [`Scene`]. Output: an [`Encoded`] scene:
//! - [`Params`]: picture and grid sizes, colour scale, switches (a uniform on the GPU);
//! - `pixel_cells`: for each picture column the grid column under its centre, then for each
//!   picture row the grid row under its centre, or [`NO_CELL`] outside the world. Computing
//!   these once in f64 makes the cell lookup (and so the borders) identical in both
//!   renderers;
//! - `colours`: the viridis table, then the agent palette, then the blocked and the
//!   unreached cell colours (RGBA, `[0, 1]`);
//! - `prims`: the vector shapes in drawing order (trails, target lines, crosses, agents,
//!   clock), in pixel coordinates with pixel `(x, y)` centred at `(x + 0.5, y + 0.5)`;
//! - `tile_offsets` / `tile_prims`: for each [`TILE`]x[`TILE`] tile (row-major) the indices of
//!   the shapes whose bounding box meets it, in drawing order (`tile_prims[tile_offsets[t]..
//!   tile_offsets[t + 1]]`). Outside its bounding box a shape's coverage is exactly zero, so
//!   binning changes no pixel, it only skips work.

use super::{colour, font, Scene};
use bytemuck::{Pod, Zeroable};
use glam::DVec2;

/// Side of a binning tile in pixels; equal to the shader's workgroup side.
pub const TILE: u32 = 16;
/// `pixel_cells` entry for a pixel outside the world.
pub const NO_CELL: u32 = u32::MAX;

/// A capsule: the segment `p0`-`p1` widened by `half_width`.
pub const KIND_SEGMENT: u32 = 0;
/// A filled triangle `p0, p1, p2` (counter-clockwise in picture coordinates).
pub const KIND_TRIANGLE: u32 = 1;
/// An axis-aligned box from `p0` (min) to `p1` (max).
pub const KIND_BOX: u32 = 2;

/// One vector shape; 64 bytes, the layout of the shader's `Prim`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Prim {
    /// First point (px).
    pub p0: [f32; 2],
    /// Second point (px).
    pub p1: [f32; 2],
    /// Third point (px), triangles only.
    pub p2: [f32; 2],
    /// Half the line width (px), segments only.
    pub half_width: f32,
    /// One of the `KIND_*` constants.
    pub kind: u32,
    /// Straight (non-premultiplied) RGBA in `[0, 1]`.
    pub colour: [f32; 4],
    /// Conservative bounds `(x0, y0, x1, y1)` (px): coverage is zero outside, so both
    /// renderers skip the shape there without changing any pixel.
    pub bbox: [f32; 4],
}

impl Prim {
    /// A shape with its bounds filled in.
    pub fn new(kind: u32, points: [[f32; 2]; 3], half_width: f32, colour: [f32; 4]) -> Prim {
        let mut p = Prim {
            p0: points[0],
            p1: points[1],
            p2: points[2],
            half_width,
            kind,
            colour,
            bbox: [0.0; 4],
        };
        p.bbox = bounds(&p);
        p
    }
}

/// Per-frame constants; 64 bytes, the layout of the shader's `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Params {
    /// Picture width (px).
    pub width: u32,
    /// Picture height (px).
    pub height: u32,
    /// Grid width (cells).
    pub grid_w: u32,
    /// Grid height (cells).
    pub grid_h: u32,
    /// Tiles per picture row.
    pub tiles_x: u32,
    /// Entries of the colour map at the start of `colours`.
    pub lut_len: u32,
    /// Entries of the agent palette after the colour map.
    pub palette_len: u32,
    /// 1 to tint cells in their agent's colour.
    pub tint: u32,
    /// Density at the bottom of the colour scale.
    pub cmin: f32,
    /// `1 / (max - min)` of the colour scale, 0 for an empty range.
    pub inv_range: f32,
    /// Opacity of the white border lines.
    pub border_alpha: f32,
    /// Opacity of the cell tint.
    pub tint_alpha: f32,
    /// Colour outside the world.
    pub background: [f32; 4],
}

/// A scene ready to rasterise; see the module docs.
#[derive(Clone, Debug)]
pub struct Encoded {
    /// Per-frame constants.
    pub params: Params,
    /// Grid column per picture column, then grid row per picture row.
    pub pixel_cells: Vec<u32>,
    /// Colour map, palette, then the blocked and unreached colours.
    pub colours: Vec<[f32; 4]>,
    /// Shapes in drawing order.
    pub prims: Vec<Prim>,
    /// Start of each tile's list in `tile_prims`, plus the end.
    pub tile_offsets: Vec<u32>,
    /// Shape indices per tile.
    pub tile_prims: Vec<u32>,
}

const BORDER_ALPHA: f32 = 0.75;
const TINT_ALPHA: f32 = 0.18;
const BACKGROUND: [f32; 4] = [0.08, 0.08, 0.1, 1.0];
const BLACK: [f32; 3] = [0.0, 0.0, 0.0];

/// Sizes of the drawn shapes in pixels, scaled with the picture.
#[derive(Clone, Copy, Debug)]
struct Sizes {
    line: f64,
    agent: f64,
    cross: f64,
    font: f64,
}

impl Sizes {
    fn for_picture(width: u32, height: u32) -> Sizes {
        let u = width.min(height) as f64;
        Sizes {
            line: (u / 400.0).max(1.0),
            agent: (0.035 * u).max(10.0),
            cross: (0.009 * u).max(3.0),
            font: (u / 260.0).round().max(1.0),
        }
    }
}

/// The world-to-picture map: `s` pixels per metre, world corner `(x0, y1)` at `offset`.
#[derive(Clone, Copy, Debug)]
pub struct View {
    /// Pixels per metre.
    pub scale: f64,
    /// Picture position of the world's top-left corner `(x0, y1)`.
    pub offset: DVec2,
    x0: f64,
    y1: f64,
}

impl View {
    /// The aspect-preserving fit of the scene's world, centred in the picture.
    pub fn of(scene: &Scene) -> View {
        let w = scene.frame.world;
        let (pw, ph) = (scene.options.width as f64, scene.options.height as f64);
        let scale = (pw / w.width()).min(ph / w.height());
        View {
            scale,
            offset: DVec2::new(
                0.5 * (pw - w.width() * scale),
                0.5 * (ph - w.height() * scale),
            ),
            x0: w.x0,
            y1: w.y1,
        }
    }

    /// World point (m) to picture point (px, y down).
    pub fn to_px(&self, p: DVec2) -> DVec2 {
        DVec2::new(
            self.offset.x + (p.x - self.x0) * self.scale,
            self.offset.y + (self.y1 - p.y) * self.scale,
        )
    }

    /// World direction to picture direction (y flipped, not normalised).
    pub fn dir_px(&self, d: DVec2) -> DVec2 {
        DVec2::new(d.x, -d.y)
    }
}

/// Encodes a validated scene.
pub fn encode(scene: &Scene) -> Encoded {
    let opts = scene.options;
    let (width, height) = (opts.width, opts.height);
    let grid = scene.frame.grid;
    let world = scene.frame.world;
    let view = View::of(scene);
    let cell = scene.frame.cell_size();

    let mut pixel_cells = Vec::with_capacity((width + height) as usize);
    for px in 0..width {
        let x = world.x0 + (px as f64 + 0.5 - view.offset.x) / view.scale;
        pixel_cells.push(if x < world.x0 || x >= world.x1 {
            NO_CELL
        } else {
            (((x - world.x0) / cell.x).floor() as u32).min(grid.width - 1)
        });
    }
    for py in 0..height {
        let y = world.y1 - (py as f64 + 0.5 - view.offset.y) / view.scale;
        pixel_cells.push(if y <= world.y0 || y > world.y1 {
            NO_CELL
        } else {
            (((y - world.y0) / cell.y).floor() as u32).min(grid.height - 1)
        });
    }

    let mut colours: Vec<[f32; 4]> = colour::VIRIDIS_16
        .iter()
        .map(|&c| rgba(colour::unit(c), 1.0))
        .collect();
    colours.extend(
        colour::AGENT_PALETTE
            .iter()
            .map(|&c| rgba(colour::unit(c), 1.0)),
    );
    colours.push(rgba(colour::unit(colour::BLOCKED), 1.0));
    colours.push(rgba(colour::unit(colour::UNREACHED), 1.0));

    let range = scene.scale.max - scene.scale.min;
    let tiles_x = width.div_ceil(TILE);
    let tiles_y = height.div_ceil(TILE);
    let params = Params {
        width,
        height,
        grid_w: grid.width,
        grid_h: grid.height,
        tiles_x,
        lut_len: colour::VIRIDIS_16.len() as u32,
        palette_len: colour::AGENT_PALETTE.len() as u32,
        tint: opts.tint as u32,
        cmin: scene.scale.min,
        inv_range: if range > 0.0 && (1.0 / range).is_finite() {
            1.0 / range
        } else {
            0.0
        },
        border_alpha: BORDER_ALPHA,
        tint_alpha: TINT_ALPHA,
        background: BACKGROUND,
    };

    let mut shapes = Shapes::default();
    let sizes = Sizes::for_picture(width, height);
    draw_agents(&mut shapes, scene, &view, &sizes);
    if opts.show_time {
        draw_clock(&mut shapes, scene.time, &sizes);
    }
    let (tile_offsets, tile_prims) = bin(&shapes.prims, width, height, tiles_x, tiles_y);
    Encoded {
        params,
        pixel_cells,
        colours,
        prims: shapes.prims,
        tile_offsets,
        tile_prims,
    }
}

fn rgba(c: [f32; 3], a: f32) -> [f32; 4] {
    [c[0], c[1], c[2], a]
}

fn finite(p: DVec2) -> bool {
    p.x.is_finite() && p.y.is_finite()
}

fn f32x2(p: DVec2) -> [f32; 2] {
    [p.x as f32, p.y as f32]
}

/// A list of shapes with builders that drop anything non-finite.
#[derive(Default)]
struct Shapes {
    prims: Vec<Prim>,
}

impl Shapes {
    fn segment(&mut self, a: DVec2, b: DVec2, half_width: f64, colour: [f32; 4]) {
        if finite(a) && finite(b) && half_width.is_finite() {
            self.prims.push(Prim::new(
                KIND_SEGMENT,
                [f32x2(a), f32x2(b), [0.0; 2]],
                half_width as f32,
                colour,
            ));
        }
    }

    fn triangle(&mut self, a: DVec2, b: DVec2, c: DVec2, colour: [f32; 4]) {
        if !(finite(a) && finite(b) && finite(c)) {
            return;
        }
        // Counter-clockwise in picture coordinates: the shader's edge test expects it.
        let (b, c) = if (b - a).perp_dot(c - a) < 0.0 {
            (c, b)
        } else {
            (b, c)
        };
        self.prims.push(Prim::new(
            KIND_TRIANGLE,
            [f32x2(a), f32x2(b), f32x2(c)],
            0.0,
            colour,
        ));
    }

    fn rect(&mut self, min: DVec2, max: DVec2, colour: [f32; 4]) {
        self.prims.push(Prim::new(
            KIND_BOX,
            [f32x2(min), f32x2(max), [0.0; 2]],
            0.0,
            colour,
        ));
    }
}

fn draw_agents(shapes: &mut Shapes, scene: &Scene, view: &View, sizes: &Sizes) {
    let lw = sizes.line;
    // Layer by layer, so no agent's trail or line covers another agent.
    for (k, a) in scene.agents.iter().enumerate() {
        let c = colour::agent_colour(k);
        let pos = view.to_px(DVec2::new(a.x, a.y));
        let n = a.trail.len();
        let mut points: Vec<DVec2> = a.trail.iter().map(|&p| view.to_px(p)).collect();
        points.push(pos);
        for (i, seg) in points.windows(2).enumerate() {
            let alpha = 0.1 + 0.8 * (i + 1) as f32 / n.max(1) as f32;
            shapes.segment(seg[0], seg[1], 0.6 * lw, rgba(c, alpha.min(0.9)));
        }
    }
    for (k, a) in scene.agents.iter().enumerate() {
        let Some(target) = a.target else { continue };
        let c = colour::agent_colour(k);
        let pos = view.to_px(DVec2::new(a.x, a.y));
        let t = view.to_px(target);
        shapes.segment(pos, t, 0.4 * lw, rgba(c, 0.75));
        let r = sizes.cross;
        for d in [DVec2::new(r, r), DVec2::new(r, -r)] {
            shapes.segment(t - d, t + d, 0.6 * lw + 0.75, rgba(BLACK, 0.6));
        }
        for d in [DVec2::new(r, r), DVec2::new(r, -r)] {
            shapes.segment(t - d, t + d, 0.6 * lw, rgba(c, 1.0));
        }
    }
    for (k, a) in scene.agents.iter().enumerate() {
        let c = colour::agent_colour(k);
        let pos = view.to_px(DVec2::new(a.x, a.y));
        let len = sizes.agent;
        if a.phi.is_finite() {
            let h = view.dir_px(DVec2::new(a.phi.cos(), a.phi.sin()));
            let n = h.perp();
            // Centroid at the agent: tip 2/3 ahead, base 1/3 behind.
            let tip = pos + h * (2.0 / 3.0 * len);
            let back = pos - h * (len / 3.0);
            let (l, r) = (back + n * (0.32 * len), back - n * (0.32 * len));
            shapes.triangle(tip, l, r, rgba(c, 1.0));
            for (p, q) in [(tip, l), (l, r), (r, tip)] {
                shapes.segment(p, q, 0.5 * lw, rgba(BLACK, 0.9));
            }
        } else {
            shapes.segment(pos, pos, 0.3 * len + lw, rgba(BLACK, 0.9));
            shapes.segment(pos, pos, 0.3 * len, rgba(c, 1.0));
        }
    }
}

/// The text of the clock for time `t` seconds.
pub fn clock_text(t: f64) -> String {
    format!("t = {t:.2} s")
}

fn draw_clock(shapes: &mut Shapes, time: f64, sizes: &Sizes) {
    let text = clock_text(time);
    let s = sizes.font;
    let margin = 2.0 * s;
    let pad = 2.0 * s;
    let w = font::text_width(&text) as f64 * s;
    let h = font::GLYPH_H as f64 * s;
    let origin = DVec2::splat(margin + pad);
    shapes.rect(
        DVec2::splat(margin),
        origin + DVec2::new(w + pad, h + pad),
        rgba(BLACK, 0.55),
    );
    for (col, row, len) in font::runs(&text) {
        let min = origin + DVec2::new(col as f64 * s, row as f64 * s);
        shapes.rect(min, min + DVec2::new(len as f64 * s, s), [1.0; 4]);
    }
}

/// Conservative pixel bounding box `(x0, y0, x1, y1)` outside which coverage is zero.
fn bounds(p: &Prim) -> [f32; 4] {
    let pts: &[[f32; 2]] = match p.kind {
        KIND_TRIANGLE => &[p.p0, p.p1, p.p2],
        _ => &[p.p0, p.p1],
    };
    let grow = p.half_width + 1.0;
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for q in pts {
        x0 = x0.min(q[0]);
        y0 = y0.min(q[1]);
        x1 = x1.max(q[0]);
        y1 = y1.max(q[1]);
    }
    [x0 - grow, y0 - grow, x1 + grow, y1 + grow]
}

/// The tiles `(tx0, ty0, tx1, ty1)` (inclusive) that shape `p`'s bounds meet in a picture
/// of `width x height` pixels and `tiles_x x tiles_y` tiles, or `None` when they miss the
/// picture: the tiles whose lists hold `p`, the only pixels either renderer draws it on.
pub(crate) fn tile_range(
    p: &Prim,
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
) -> Option<(u32, u32, u32, u32)> {
    let [x0, y0, x1, y1] = p.bbox;
    if x1 < 0.0 || y1 < 0.0 || x0 >= width as f32 || y0 >= height as f32 {
        return None;
    }
    let t = TILE as f32;
    let tx = |v: f32| ((v.max(0.0) / t) as u32).min(tiles_x - 1);
    let ty = |v: f32| ((v.max(0.0) / t) as u32).min(tiles_y - 1);
    Some((tx(x0), ty(y0), tx(x1), ty(y1)))
}

/// Tile lists in drawing order (counting sort: count, prefix sum, fill).
fn bin(
    prims: &[Prim],
    width: u32,
    height: u32,
    tiles_x: u32,
    tiles_y: u32,
) -> (Vec<u32>, Vec<u32>) {
    let tiles = (tiles_x * tiles_y) as usize;
    let mut counts = vec![0u32; tiles + 1];
    let ranges: Vec<_> = prims
        .iter()
        .map(|p| tile_range(p, width, height, tiles_x, tiles_y))
        .collect();
    for r in ranges.iter().flatten() {
        for ty in r.1..=r.3 {
            for tx in r.0..=r.2 {
                counts[(ty * tiles_x + tx) as usize + 1] += 1;
            }
        }
    }
    for t in 0..tiles {
        counts[t + 1] += counts[t];
    }
    let offsets = counts;
    let mut fill = offsets.clone();
    let mut list = vec![0u32; offsets[tiles] as usize];
    for (i, r) in ranges.iter().enumerate() {
        let Some(r) = r else { continue };
        for ty in r.1..=r.3 {
            for tx in r.0..=r.2 {
                let t = (ty * tiles_x + tx) as usize;
                list[fill[t] as usize] = i as u32;
                fill[t] += 1;
            }
        }
    }
    (offsets, list)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_match_the_shader() {
        assert_eq!(std::mem::size_of::<Prim>(), 64);
        assert_eq!(std::mem::size_of::<Params>(), 64);
    }

    #[test]
    fn binning_keeps_order_and_culls_offscreen_shapes() {
        let seg =
            |x: f32, y: f32| Prim::new(KIND_SEGMENT, [[x, y], [x, y], [0.0; 2]], 1.0, [1.0; 4]);
        let prims = [
            seg(1.0, 1.0),
            seg(-50.0, 5.0),
            seg(24.0, 1.0),
            seg(2.0, 2.0),
        ];
        let (off, list) = bin(&prims, 32, 16, 2, 1);
        assert_eq!(off, vec![0, 2, 3]);
        assert_eq!(list, vec![0, 3, 2]);
    }
}
