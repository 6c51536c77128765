//! The vector shapes of the CPU renderer, drawn row by row over the pixels they can reach.
//!
//! Input: an [`Encoded`] scene's shapes and tile lists, a picture row already holding its
//! cells' colours and borders, and for each pixel the colour it had before any shape.
//! Output: the row with every pixel some shape covers redrawn as the shader draws it: its
//! cell colour (with border) mixed with each covering shape in drawing order, quantised.
//!
//! Invariant: a pixel gets exactly the shader's sequence of mixes. The shader mixes shape
//! `k` into pixel `(x, y)` when `k` is in the pixel's tile list, `(x, y)` lies within `k`'s
//! bounds and the coverage is positive (a zero mix returns the colour bit for bit). Here
//! the shapes of a band of [`TILE`] rows are kept in drawing order with the columns of the
//! tiles they are binned in ([`Shapes::new`]), and on each row a shape is evaluated only on
//! the columns of its tiles and bounds where its coverage can be positive ([`Outline::span`]: the
//! row's crossing of the line's or triangle's outline widened by half a pixel more than
//! coverage reaches), so the pixels skipped are pixels the shader leaves unmixed.

use super::encode::{self, Encoded, Prim, KIND_BOX, KIND_SEGMENT, KIND_TRIANGLE, TILE};
use super::paint::{mix, quantise, rgb, Rgb};

fn length(x: f32, y: f32) -> f32 {
    (x * x + y * y).sqrt()
}

/// Coverage of pixel centre `(x, y)` by `p`, in `[0, 1]`: `clamp(0.5 - d)` of the signed
/// distance `d` (px, negative inside), as the shader's `coverage()`.
pub(super) fn coverage(p: &Prim, x: f32, y: f32) -> f32 {
    let d = match p.kind {
        KIND_SEGMENT => {
            let (pax, pay) = (x - p.p0[0], y - p.p0[1]);
            let (bax, bay) = (p.p1[0] - p.p0[0], p.p1[1] - p.p0[1]);
            let h = ((pax * bax + pay * bay) / (bax * bax + bay * bay).max(1e-12)).clamp(0.0, 1.0);
            length(pax - bax * h, pay - bay * h) - p.half_width
        }
        KIND_TRIANGLE => {
            let v = [p.p0, p.p1, p.p2];
            let mut d = f32::MIN;
            for i in 0..3 {
                let (a, b) = (v[i], v[(i + 1) % 3]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let e = length(ex, ey).max(1e-6);
                d = d.max((ey * (x - a[0]) - ex * (y - a[1])) / e);
            }
            d
        }
        KIND_BOX => (p.p0[0] - x)
            .max(x - p.p1[0])
            .max((p.p0[1] - y).max(y - p.p1[1])),
        _ => f32::MAX,
    };
    (0.5 - d).clamp(0.0, 1.0)
}

/// The opacity `alpha * coverage` with which the shader mixes `p` into pixels `lo..` of
/// the row at height `y` (pixel centres `px + 0.5`), one per entry of `out`, and 0 where the
/// centre lies outside `p`'s bounds (the shader skips it there). The same operations as
/// [`coverage`], with what is constant along the row taken out of the loop (the same
/// values), so the loops over lines and triangles can run on vector lanes.
fn mixing_alphas(p: &Prim, y: f32, lo: u32, out: &mut [f32]) {
    let [bx0, _, bx1, _] = p.bbox;
    let alpha = p.colour[3];
    let centre = |i: usize| (lo as i32 + i as i32) as f32 + 0.5;
    match p.kind {
        KIND_SEGMENT => {
            let pay = y - p.p0[1];
            let (bax, bay) = (p.p1[0] - p.p0[0], p.p1[1] - p.p0[1]);
            let dd = (bax * bax + bay * bay).max(1e-12);
            for (i, o) in out.iter_mut().enumerate() {
                let x = centre(i);
                let pax = x - p.p0[0];
                let h = ((pax * bax + pay * bay) / dd).clamp(0.0, 1.0);
                let d = length(pax - bax * h, pay - bay * h) - p.half_width;
                let a = alpha * (0.5 - d).clamp(0.0, 1.0);
                *o = if x < bx0 || x > bx1 { 0.0 } else { a };
            }
        }
        KIND_TRIANGLE => {
            let v = [p.p0, p.p1, p.p2];
            let edges: [_; 3] = std::array::from_fn(|i| {
                let (a, b) = (v[i], v[(i + 1) % 3]);
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                (a[0], ey, length(ex, ey).max(1e-6), ex * (y - a[1]))
            });
            for (i, o) in out.iter_mut().enumerate() {
                let x = centre(i);
                let mut d = f32::MIN;
                for &(ax, ey, e, exy) in &edges {
                    d = d.max((ey * (x - ax) - exy) / e);
                }
                let a = alpha * (0.5 - d).clamp(0.0, 1.0);
                *o = if x < bx0 || x > bx1 { 0.0 } else { a };
            }
        }
        _ => {
            for (i, o) in out.iter_mut().enumerate() {
                let x = centre(i);
                let a = alpha * coverage(p, x, y);
                *o = if x < bx0 || x > bx1 { 0.0 } else { a };
            }
        }
    }
}

/// How far beyond the reach of its coverage (0.5 px outside the outline) a shape's
/// [`Outline::span`] extends: far more than the f32 rounding of the shader's distances (about
/// 0.01 px for coordinates within [`SPAN_LIMIT`]).
const SPAN_PAD: f64 = 0.5;
/// Coordinates (px) beyond which [`Outline::span`] gives no bound, as the rounding grows with them.
const SPAN_LIMIT: f64 = 16384.0;

/// What [`Outline::span`] needs of a shape, computed once per frame rather than per row.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Outline {
    /// No bound: boxes (their bounds are tight), lines within a thousandth of horizontal,
    /// degenerate shapes and coordinates beyond [`SPAN_LIMIT`].
    Unbounded,
    /// A line from `(ax, ay)` along `(dx, dy)`, reaching `reach / len` px to either side.
    Line {
        ax: f64,
        ay: f64,
        dx: f64,
        dy: f64,
        reach: f64,
    },
    /// A triangle's edges that bound `x` on a row: `(ax, ay, ex, ey, reach)` each, the first
    /// `used` of them.
    Triangle {
        edges: [(f64, f64, f64, f64, f64); 3],
        used: usize,
    },
}

impl Outline {
    /// `p`'s outline in a picture of `width x height` pixels; see [`Outline::span`].
    ///
    /// A line's coverage is positive only within `half_width + 0.5` of it, and the distance
    /// to a segment is at least the distance to its line, which is linear in `x` on a row;
    /// a triangle's only where every edge's signed distance is below 0.5, one linear bound
    /// in `x` per edge that is not horizontal. Both are widened by [`SPAN_PAD`].
    fn of(p: &Prim, width: u32, height: u32) -> Outline {
        let points: &[[f32; 2]] = match p.kind {
            KIND_SEGMENT => &[p.p0, p.p1],
            KIND_TRIANGLE => &[p.p0, p.p1, p.p2],
            _ => return Outline::Unbounded,
        };
        let within = |v: f64| v.abs() < SPAN_LIMIT;
        let big = width.max(height) as f64;
        let coordinates = points.iter().flatten().map(|&v| v as f64);
        let in_range = [big, p.half_width as f64]
            .into_iter()
            .chain(coordinates)
            .all(within);
        if !in_range {
            return Outline::Unbounded;
        }
        if p.kind == KIND_SEGMENT {
            let [ax, ay] = p.p0.map(f64::from);
            let [bx, by] = p.p1.map(f64::from);
            let (dx, dy) = (bx - ax, by - ay);
            let len = (dx * dx + dy * dy).sqrt();
            if len < 1e-3 || dy.abs() <= 1e-3 * len {
                return Outline::Unbounded;
            }
            // |dx (y - ay) - dy (x - ax)| < reach on the line's band.
            let reach = (p.half_width as f64 + 0.5 + SPAN_PAD) * len;
            return Outline::Line {
                ax,
                ay,
                dx,
                dy,
                reach,
            };
        }
        let mut edges = [(0.0, 0.0, 0.0, 0.0, 0.0); 3];
        let mut used = 0;
        for i in 0..3 {
            let [ax, ay] = points[i].map(f64::from);
            let [bx, by] = points[(i + 1) % 3].map(f64::from);
            let (ex, ey) = (bx - ax, by - ay);
            let e = (ex * ex + ey * ey).sqrt();
            if e < 1e-3 || ey.abs() <= 1e-3 * e {
                continue;
            }
            // ey (x - ax) - ex (y - ay) < reach.
            edges[used] = (ax, ay, ex, ey, (0.5 + SPAN_PAD) * e);
            used += 1;
        }
        Outline::Triangle { edges, used }
    }

    /// The interval of `x` on the row at height `y` outside which the shape's coverage is
    /// zero (it may be empty, `lo > hi`), or `None` where no bound is computed
    /// ([`Outline::Unbounded`]).
    fn span(&self, y: f32) -> Option<(f64, f64)> {
        let y = y as f64;
        match *self {
            Outline::Unbounded => None,
            Outline::Line {
                ax,
                ay,
                dx,
                dy,
                reach,
            } => {
                let c = dx * (y - ay);
                let (u, v) = ((c - reach) / dy, (c + reach) / dy);
                Some((ax + u.min(v), ax + u.max(v)))
            }
            Outline::Triangle { edges, used } => {
                let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
                for &(ax, ay, ex, ey, reach) in &edges[..used] {
                    let bound = ax + (reach + ex * (y - ay)) / ey;
                    if ey > 0.0 {
                        hi = hi.min(bound);
                    } else {
                        lo = lo.max(bound);
                    }
                }
                Some((lo, hi))
            }
        }
    }
}

/// A picture's shapes by band of [`TILE`] rows, in drawing order, each with the columns of
/// the tiles its bounds meet.
pub(super) struct Shapes<'e> {
    enc: &'e Encoded,
    bands: Vec<Vec<u32>>,
    columns: Vec<(u32, u32)>,
    /// Each shape's [`Outline`] (unbounded for shapes off the picture).
    outlines: Vec<Outline>,
}

/// Per-row scratch space of [`Shapes::overlay_row`], reused from row to row.
pub(super) struct RowScratch {
    colour: Vec<Rgb>,
    started: Vec<bool>,
    pixels: Vec<u32>,
    alpha: Vec<f32>,
}

impl RowScratch {
    /// Scratch space for rows of `width` pixels.
    pub fn new(width: u32) -> RowScratch {
        RowScratch {
            colour: vec![[0.0; 3]; width as usize],
            started: vec![false; width as usize],
            pixels: Vec::new(),
            alpha: vec![0.0; width as usize],
        }
    }
}

impl<'e> Shapes<'e> {
    /// The shapes of `enc`, binned by band of rows as its tile lists bin them.
    pub fn new(enc: &'e Encoded) -> Shapes<'e> {
        let p = &enc.params;
        let tiles_y = p.height.div_ceil(TILE);
        let mut bands = vec![Vec::new(); tiles_y as usize];
        let mut columns = vec![(1, 0); enc.prims.len()];
        let mut outlines = vec![Outline::Unbounded; enc.prims.len()];
        for (k, prim) in enc.prims.iter().enumerate() {
            let Some((tx0, ty0, tx1, ty1)) =
                encode::tile_range(prim, p.width, p.height, p.tiles_x, tiles_y)
            else {
                continue;
            };
            columns[k] = (tx0 * TILE, ((tx1 + 1) * TILE).min(p.width) - 1);
            outlines[k] = Outline::of(prim, p.width, p.height);
            for band in &mut bands[ty0 as usize..=ty1 as usize] {
                band.push(k as u32);
            }
        }
        Shapes {
            enc,
            bands,
            columns,
            outlines,
        }
    }

    /// Whether any shape reaches the band of row `py`.
    pub fn any_in_band(&self, py: u32) -> bool {
        !self.bands[(py / TILE) as usize].is_empty()
    }

    /// Redraws the pixels of row `py` (`C` bytes each) that shapes cover, as the module
    /// docs say; `start(px)` is pixel `px`'s colour before any shape (its cell's, mixed
    /// with white on a border).
    pub fn overlay_row<const C: usize>(
        &self,
        py: u32,
        row: &mut [u8],
        scratch: &mut RowScratch,
        start: impl Fn(u32) -> Rgb,
    ) {
        let p = &self.enc.params;
        let y = py as f32 + 0.5;
        for &k in &self.bands[(py / TILE) as usize] {
            let prim = &self.enc.prims[k as usize];
            let b = prim.bbox;
            if y < b[1] || y > b[3] {
                continue;
            }
            // The tiles' columns, narrowed to the bounds (conservatively: the exact test
            // is the float one below) and to the span.
            let (mut lo, mut hi) = self.columns[k as usize];
            lo = lo.max((b[0].max(0.0) as u32).saturating_sub(1));
            hi = hi.min((b[2].min(p.width as f32) as u32).saturating_add(1));
            if let Some((x0, x1)) = self.outlines[k as usize].span(y) {
                // Pixel px's centre is px + 0.5; a span left of the picture draws nothing.
                let (x0, x1) = ((x0 - 0.5).ceil(), (x1 - 0.5).floor());
                if x1 < 0.0 {
                    continue;
                }
                lo = lo.max(x0.clamp(0.0, p.width as f64) as u32);
                hi = hi.min(x1.min(p.width as f64) as u32);
            }
            if lo > hi {
                continue;
            }
            let alphas = &mut scratch.alpha[..(hi - lo + 1) as usize];
            mixing_alphas(prim, y, lo, alphas);
            for (px, &a) in (lo..=hi).zip(alphas.iter()) {
                if a > 0.0 {
                    let i = px as usize;
                    if !scratch.started[i] {
                        scratch.colour[i] = start(px);
                        scratch.started[i] = true;
                        scratch.pixels.push(px);
                    }
                    scratch.colour[i] = mix(scratch.colour[i], rgb(prim.colour), a);
                }
            }
        }
        for px in scratch.pixels.drain(..) {
            let i = px as usize;
            scratch.started[i] = false;
            row[i * C..i * C + C].copy_from_slice(&quantise(scratch.colour[i])[..C]);
        }
    }
}
