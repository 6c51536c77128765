//! The CPU twin of `shaders/render.wgsl`: the same per-pixel f32 arithmetic in the same
//! order, over rows in parallel (rayon).
//!
//! Input: an [`Encoded`] scene and the scene's host density and labels. Output: RGBA8, row 0 at
//! the top. Keep every function here in step with its namesake in the shader.
//!
//! `shade` is the shader's `main()` for one pixel, the reference the fast path is tested
//! against. The fast path (`rasterise_into`) draws each row from what is known for it:
//! without shapes, a pixel is its cell's colour, mixed with white on a border, and a border
//! needs a neighbour in another cell, so a row is filled run by run of columns over one
//! cell (`base_row`: the right-hand test only at a run's end, the test below only on rows
//! whose next row lies in another cell row), and rows over the same cells are copies of one
//! another. The pixels within the bounds of a shape are then drawn again with the full
//! per-pixel arithmetic (`overlay_row`); a cell's paint is computed once per frame. Every
//! pixel is bit-identical to `shade`'s (tested), in RGBA8 or in RGB8 (the same bytes less
//! alpha, which is always 255), into a buffer that may be reused between frames.

use super::encode::{self, Encoded, Prim, KIND_BOX, KIND_SEGMENT, KIND_TRIANGLE, NO_CELL, TILE};
use super::{Cells, Scene, BLOCKED_LABEL, NO_LABEL};
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Draws scenes on the CPU; holds no state beyond an output buffer.
#[derive(Debug, Default)]
pub struct CpuRenderer {}

impl CpuRenderer {
    /// A CPU renderer.
    pub fn new() -> CpuRenderer {
        CpuRenderer {}
    }

    /// Draws `scene` after validating it; its grids must be on the host.
    pub fn render(&mut self, scene: &Scene) -> Result<image::RgbaImage> {
        let (density, labels) = host_cells(scene)?;
        let enc = encode::encode(scene);
        Ok(rasterise(&enc, density, labels))
    }

    /// Draws `scene` as [`CpuRenderer::render`] does, without the alpha channel (always
    /// 255), into `buffer`: a recycled picture's bytes ([`crate::render::FrameWriter::spare_buffer`])
    /// or an empty `Vec`, resized as needed and overwritten whole.
    pub fn render_rgb(&mut self, scene: &Scene, buffer: Vec<u8>) -> Result<image::RgbImage> {
        let (density, labels) = host_cells(scene)?;
        let enc = encode::encode(scene);
        let mut out = buffer;
        rasterise_into::<3>(&enc, density, labels, &mut out);
        let (w, h) = (enc.params.width, enc.params.height);
        Ok(image::RgbImage::from_raw(w, h, out).expect("buffer has width * height * 3 bytes"))
    }
}

/// A validated scene's host density and labels.
fn host_cells<'a>(scene: &Scene<'a>) -> Result<(&'a [f32], &'a [u32])> {
    scene.validate()?;
    match scene.cells {
        Cells::Host { density, labels } => Ok((density, labels)),
        Cells::Device(_) => Err(Error::Render(
            "the CPU renderer draws host grids, not GPU buffers (read the labels back, \
             or draw with the GPU renderer on their device)"
                .into(),
        )),
    }
}

type Rgb = [f32; 3];

fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn rgb(c: [f32; 4]) -> Rgb {
    [c[0], c[1], c[2]]
}

/// The colour map lookup, as the shader's `lut()`.
fn lut(enc: &Encoded, t: f32) -> Rgb {
    super::colour::lut_lookup(enc.params.lut_len as usize, |i| rgb(enc.colours[i]), t)
}

fn length(x: f32, y: f32) -> f32 {
    (x * x + y * y).sqrt()
}

/// Coverage of pixel centre `(x, y)` by `p`, in `[0, 1]`: `clamp(0.5 - d)` of the signed
/// distance `d` (px, negative inside).
pub(crate) fn coverage(p: &Prim, x: f32, y: f32) -> f32 {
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

/// A pixel's colour before borders and primitives: the heat map of its grid cell, tinted by
/// the cell's owner, or the flat blocked / unreached colour; with that label. Background (and no label) outside the grid.
fn cell_colour(enc: &Encoded, density: &[f32], labels: &[u32], ci: u32, cj: u32) -> (Rgb, u32) {
    let p = &enc.params;
    if ci == NO_CELL || cj == NO_CELL {
        return (rgb(p.background), NO_CELL);
    }
    let cell = (cj * p.grid_w + ci) as usize;
    let label = labels[cell];
    // Blocked and unreached cells are flat (as in the shader).
    if label == BLOCKED_LABEL || label == NO_LABEL {
        let k = p.lut_len + p.palette_len + u32::from(label == NO_LABEL);
        return (rgb(enc.colours[k as usize]), label);
    }
    let t = ((density[cell] - p.cmin) * p.inv_range).clamp(0.0, 1.0);
    let mut c = lut(enc, t);
    if p.tint != 0 {
        let tint = rgb(enc.colours[(p.lut_len + label % p.palette_len) as usize]);
        c = mix(c, tint, p.tint_alpha);
    }
    (c, label)
}

/// RGBA8 of a colour: `as` truncates, which is the shader's floor for these non-negative
/// values (and not a library call, as `f32::floor` is on baseline x86-64).
fn quantise(c: Rgb) -> [u8; 4] {
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    [q(c[0]), q(c[1]), q(c[2]), 255]
}

/// A grid cell's colour ([`cell_colour`]), its label and the colour quantised.
#[derive(Clone, Copy)]
struct CellPaint {
    colour: Rgb,
    label: u32,
    rgba: [u8; 4],
}

fn cell_paint(enc: &Encoded, density: &[f32], labels: &[u32], ci: u32, cj: u32) -> CellPaint {
    let (colour, label) = cell_colour(enc, density, labels, ci, cj);
    CellPaint {
        colour,
        label,
        rgba: quantise(colour),
    }
}

/// One pixel, as the shader's `main()`; `paint(ci, cj)` gives its cell's [`CellPaint`].
/// The reference [`rasterise_into`] is tested against.
#[cfg_attr(not(test), allow(dead_code))]
fn shade(
    enc: &Encoded,
    labels: &[u32],
    px: u32,
    py: u32,
    paint: impl Fn(u32, u32) -> CellPaint,
) -> [u8; 4] {
    let p = &enc.params;
    let ci = enc.pixel_cells[px as usize];
    let cj = enc.pixel_cells[(p.width + py) as usize];
    let cell = paint(ci, cj);
    let mut c = cell.colour;
    // Whether anything was mixed in: if not, the pixel is the cached colour exactly.
    let mut touched = false;
    if ci != NO_CELL && cj != NO_CELL {
        let label = cell.label;
        let mut border = false;
        if px + 1 < p.width {
            let ci2 = enc.pixel_cells[(px + 1) as usize];
            border |= ci2 != NO_CELL && labels[(cj * p.grid_w + ci2) as usize] != label;
        }
        if py + 1 < p.height {
            let cj2 = enc.pixel_cells[(p.width + py + 1) as usize];
            border |= cj2 != NO_CELL && labels[(cj2 * p.grid_w + ci) as usize] != label;
        }
        if border {
            c = mix(c, [1.0; 3], p.border_alpha);
            touched = true;
        }
    }
    let (x, y) = (px as f32 + 0.5, py as f32 + 0.5);
    let tile = ((py / TILE) * p.tiles_x + px / TILE) as usize;
    for &k in &enc.tile_prims[enc.tile_offsets[tile] as usize..enc.tile_offsets[tile + 1] as usize]
    {
        let prim = &enc.prims[k as usize];
        let b = prim.bbox;
        if x < b[0] || x > b[2] || y < b[1] || y > b[3] {
            continue;
        }
        let a = prim.colour[3] * coverage(prim, x, y);
        // Mixing with a = 0 returns c bit for bit (c + 0 * (..)), so it can be skipped.
        if a > 0.0 {
            c = mix(c, rgb(prim.colour), a);
            touched = true;
        }
    }
    if touched {
        quantise(c)
    } else {
        cell.rgba
    }
}

/// Rasterises an encoded scene into RGBA8.
pub(crate) fn rasterise(enc: &Encoded, density: &[f32], labels: &[u32]) -> image::RgbaImage {
    let mut out = Vec::new();
    rasterise_into::<4>(enc, density, labels, &mut out);
    let (w, h) = (enc.params.width, enc.params.height);
    image::RgbaImage::from_raw(w, h, out).expect("buffer has width * height * 4 bytes")
}

/// Rasterises an encoded scene into `out` (resized to `width * height * C` bytes; its old
/// contents are all overwritten, so a recycled buffer needs no clearing): `C = 4` writes
/// RGBA8, `C = 3` the same pixels without their alpha (always 255).
///
/// Rows are drawn in bands of [`TILE`] rows in parallel. Within a band a row starts as a copy
/// of its *base row*, the cell colours with their borders ([`base_row`]), which depends only
/// on the grid row under it and the one under the next picture row, so it is drawn once per
/// such pair and copied to the other rows; then the pixels a shape's bounds reach are drawn
/// again with the full arithmetic ([`overlay_row`]).
pub(crate) fn rasterise_into<const C: usize>(
    enc: &Encoded,
    density: &[f32],
    labels: &[u32],
    out: &mut Vec<u8>,
) {
    let (w, h) = (enc.params.width as usize, enc.params.height as usize);
    out.resize(w * h * C, 0);
    // Each grid cell's paint once, when the grid has no more cells than the frame has
    // pixels (several pixels then share a cell); else per pixel.
    let (gw, gh) = (enc.params.grid_w, enc.params.grid_h);
    let table: Option<Vec<CellPaint>> =
        (gw as u64 * gh as u64 <= w as u64 * h as u64).then(|| {
            // Row by row: a cell index split into column and row is two integer divisions,
            // which cost more than the paint itself.
            let mut t = Vec::with_capacity((gw * gh) as usize);
            t.par_extend((0..gh).into_par_iter().flat_map_iter(|cj| {
                (0..gw).map(move |ci| cell_paint(enc, density, labels, ci, cj))
            }));
            t
        });
    let background = cell_paint(enc, density, labels, NO_CELL, NO_CELL);
    let paint = |ci: u32, cj: u32| match &table {
        _ if ci == NO_CELL || cj == NO_CELL => background,
        Some(t) => t[(cj * gw + ci) as usize],
        None => cell_paint(enc, density, labels, ci, cj),
    };
    let runs = column_runs(&enc.pixel_cells[..w]);
    let band = TILE as usize * w * C;
    out.par_chunks_mut(band).enumerate().for_each(|(b, rows)| {
        // The base row without borders below, and the grid row it was drawn for.
        let mut base = vec![0u8; w * C];
        let mut base_cj = None;
        let mut prims = Vec::new();
        for (r, row) in rows.chunks_mut(w * C).enumerate() {
            let py = (b * TILE as usize + r) as u32;
            let (cj, below) = row_cells(enc, py);
            if base_cj != Some(cj) {
                base_row::<C>(enc, labels, &runs, cj, paint, &mut base);
                base_cj = Some(cj);
            }
            row.copy_from_slice(&base);
            if let Some(cj2) = below {
                border_below::<C>(enc, labels, &runs, cj, cj2, paint, row);
            }
            overlay_row::<C>(enc, labels, py, row, &mut prims, paint);
        }
    });
}

/// The runs `(ci, x0, x1)` of picture columns `x0..x1` over one grid column `ci` (or
/// [`NO_CELL`]), left to right.
fn column_runs(columns: &[u32]) -> Vec<(u32, usize, usize)> {
    let mut runs: Vec<(u32, usize, usize)> = Vec::new();
    for (x, &ci) in columns.iter().enumerate() {
        match runs.last_mut() {
            Some(run) if run.0 == ci => run.2 = x + 1,
            _ => runs.push((ci, x, x + 1)),
        }
    }
    runs
}

/// The grid row under picture row `py`, and the grid row under the next picture row when
/// a border below can fall on this one (another grid row, inside the world).
fn row_cells(enc: &Encoded, py: u32) -> (u32, Option<u32>) {
    let p = &enc.params;
    let cj = enc.pixel_cells[(p.width + py) as usize];
    let below = (py + 1 < p.height)
        .then(|| enc.pixel_cells[(p.width + py + 1) as usize])
        .filter(|&cj2| cj2 != cj && cj2 != NO_CELL);
    (cj, below)
}

/// Fills `row[x0 * C..x1 * C]` with one colour.
fn fill<const C: usize>(row: &mut [u8], x0: usize, x1: usize, rgba: [u8; 4]) {
    for px in row[x0 * C..x1 * C].chunks_exact_mut(C) {
        px.copy_from_slice(&rgba[..C]);
    }
}

/// A cell's colour mixed with a border's white, quantised.
fn bordered(enc: &Encoded, cell: &CellPaint) -> [u8; 4] {
    quantise(mix(cell.colour, [1.0; 3], enc.params.border_alpha))
}

/// A row's pixels over grid row `cj` as [`shade`] draws them where no shape reaches and
/// the next row lies in the same grid row: per run of columns over one cell, the cell's
/// colour, mixed with white on the run's last pixel where the label to its right differs
/// (within a run the right neighbour is the same cell). [`border_below`] adds the rest.
fn base_row<const C: usize>(
    enc: &Encoded,
    labels: &[u32],
    runs: &[(u32, usize, usize)],
    cj: u32,
    paint: impl Fn(u32, u32) -> CellPaint,
    row: &mut [u8],
) {
    let p = &enc.params;
    for &(ci, x0, x1) in runs {
        let cell = paint(ci, cj);
        let right = ci != NO_CELL && cj != NO_CELL && x1 < p.width as usize && {
            let ci2 = enc.pixel_cells[x1];
            ci2 != NO_CELL && labels[(cj * p.grid_w + ci2) as usize] != cell.label
        };
        if right {
            fill::<C>(row, x0, x1 - 1, cell.rgba);
            fill::<C>(row, x1 - 1, x1, bordered(enc, &cell));
        } else {
            fill::<C>(row, x0, x1, cell.rgba);
        }
    }
}

/// Turns a [`base_row`] over grid row `cj` into the row above grid row `cj2`: every run
/// whose cell's label differs from the one below is border throughout.
fn border_below<const C: usize>(
    enc: &Encoded,
    labels: &[u32],
    runs: &[(u32, usize, usize)],
    cj: u32,
    cj2: u32,
    paint: impl Fn(u32, u32) -> CellPaint,
    row: &mut [u8],
) {
    let gw = enc.params.grid_w;
    if cj == NO_CELL {
        return;
    }
    for &(ci, x0, x1) in runs {
        if ci != NO_CELL && labels[(cj2 * gw + ci) as usize] != labels[(cj * gw + ci) as usize] {
            fill::<C>(row, x0, x1, bordered(enc, &paint(ci, cj)));
        }
    }
}

/// Redraws the pixels of row `py` that a shape's bounds reach, every one as [`shade`]
/// does. A shape whose bounds miss the row's centre line is dropped from each tile's list
/// once per row; then each remaining shape, in drawing order, is mixed into the pixels
/// within its horizontal bounds only, which is the same sequence of operations per pixel
/// as [`shade`]'s loop over all the tile's shapes. A pixel no shape covers keeps its base
/// colour, which is what [`shade`] gives it. `prims` is scratch space for one tile's shapes.
fn overlay_row<const C: usize>(
    enc: &Encoded,
    labels: &[u32],
    py: u32,
    row: &mut [u8],
    prims: &mut Vec<u32>,
    paint: impl Fn(u32, u32) -> CellPaint,
) {
    let p = &enc.params;
    let (cj, below) = row_cells(enc, py);
    let y = py as f32 + 0.5;
    for tx in 0..p.tiles_x {
        let tile = ((py / TILE) * p.tiles_x + tx) as usize;
        prims.clear();
        prims.extend(
            enc.tile_prims[enc.tile_offsets[tile] as usize..enc.tile_offsets[tile + 1] as usize]
                .iter()
                .filter(|&&k| {
                    let b = enc.prims[k as usize].bbox;
                    !(y < b[1] || y > b[3])
                }),
        );
        if prims.is_empty() {
            continue;
        }
        let x_start = tx * TILE;
        let x_end = ((tx + 1) * TILE).min(p.width);
        // Per pixel of the tile: the colour so far, whether anything was mixed in, and
        // whether the colour was started (cell colour and border) yet.
        let mut colour = [[0.0f32; 3]; TILE as usize];
        let mut touched = [false; TILE as usize];
        let mut started = [false; TILE as usize];
        for &k in prims.iter() {
            let prim = &enc.prims[k as usize];
            let b = prim.bbox;
            // A conservative integer range; the exact test is the float one below.
            let lo = (b[0].max(0.0) as u32).saturating_sub(1).max(x_start);
            let hi = ((b[2].min(p.width as f32) as u32).saturating_add(1)).min(x_end - 1);
            for px in lo..=hi {
                let x = px as f32 + 0.5;
                if x < b[0] || x > b[2] {
                    continue;
                }
                let i = (px - x_start) as usize;
                if !started[i] {
                    (colour[i], touched[i]) = with_border(enc, labels, px, cj, below, &paint);
                    started[i] = true;
                }
                let a = prim.colour[3] * coverage(prim, x, y);
                if a > 0.0 {
                    colour[i] = mix(colour[i], rgb(prim.colour), a);
                    touched[i] = true;
                }
            }
        }
        for px in x_start..x_end {
            let i = (px - x_start) as usize;
            if touched[i] {
                let rgba = quantise(colour[i]);
                row[px as usize * C..px as usize * C + C].copy_from_slice(&rgba[..C]);
            }
        }
    }
}

/// Pixel `px` of a row over grid row `cj` (`below` as [`row_cells`] gives it) before any
/// shape: its cell's colour, mixed with white on a border, and whether it was.
fn with_border(
    enc: &Encoded,
    labels: &[u32],
    px: u32,
    cj: u32,
    below: Option<u32>,
    paint: impl Fn(u32, u32) -> CellPaint,
) -> (Rgb, bool) {
    let p = &enc.params;
    let ci = enc.pixel_cells[px as usize];
    let cell = paint(ci, cj);
    if ci == NO_CELL || cj == NO_CELL {
        return (cell.colour, false);
    }
    let mut border = false;
    if px + 1 < p.width {
        let ci2 = enc.pixel_cells[(px + 1) as usize];
        border |=
            ci2 != ci && ci2 != NO_CELL && labels[(cj * p.grid_w + ci2) as usize] != cell.label;
    }
    if let Some(cj2) = below {
        border |= labels[(cj2 * p.grid_w + ci) as usize] != cell.label;
    }
    if border {
        (mix(cell.colour, [1.0; 3], p.border_alpha), true)
    } else {
        (cell.colour, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{AgentView, ColourScale, RenderOptions};
    use crate::world::{Frame, Grid, World};
    use glam::DVec2;

    /// Every pixel of [`rasterise`] against [`shade`], per pixel, on a busy scene: agents
    /// with long trails and targets, labels from nearest agents, the clock, and sizes where
    /// pixels share cells (800 x 700 on a 60 x 50 grid), cells are smaller than pixels
    /// (50 x 40) and the picture letterboxes the world.
    #[test]
    fn rows_equal_the_per_pixel_shader_bit_for_bit() {
        let frame = Frame::new(
            World::new(0.0, 0.0, 10.0, 8.0).unwrap(),
            Grid::new(60, 50).unwrap(),
        )
        .unwrap();
        let centre = |k: usize| {
            let a = k as f64 * 1.3;
            DVec2::new(5.0 + 3.0 * a.cos(), 4.0 + 2.5 * a.sin())
        };
        let (mut density, mut labels) = (Vec::new(), Vec::new());
        for j in 0..frame.grid.height {
            for i in 0..frame.grid.width {
                let c = frame.cell_centre(i, j);
                let r = (c - DVec2::new(5.0, 4.0)).length();
                density.push((0.01 + (-(r - 3.0).powi(2) / 0.4).exp()) as f32);
                let k = (0..5)
                    .min_by(|&a, &b| c.distance(centre(a)).total_cmp(&c.distance(centre(b))))
                    .unwrap();
                labels.push(k as u32);
            }
        }
        let trails: Vec<Vec<DVec2>> = (0..5)
            .map(|k| {
                (0..100)
                    .map(|n| centre(k) + DVec2::new((n as f64 * 0.07).sin(), n as f64 * 0.01))
                    .collect()
            })
            .collect();
        let agents: Vec<AgentView> = (0..5)
            .map(|k| AgentView {
                x: centre(k).x,
                y: centre(k).y,
                phi: k as f64,
                target: Some(centre(k) + DVec2::new(0.8, -0.5)),
                trail: &trails[k],
            })
            .collect();
        for (w, h, tint) in [(800, 700, false), (50, 40, true), (300, 120, true)] {
            let scene = Scene {
                frame,
                cells: Cells::Host {
                    density: &density,
                    labels: &labels,
                },
                agents: &agents,
                time: 12.5,
                scale: ColourScale::of(&density),
                options: RenderOptions {
                    tint,
                    ..RenderOptions::sized(w, h)
                },
            };
            let enc = encode::encode(&scene);
            let got = rasterise(&enc, &density, &labels);
            // The RGB raster into a recycled buffer of another size is the same pixels.
            let mut rgb = vec![7u8; 123];
            rasterise_into::<3>(&enc, &density, &labels, &mut rgb);
            let alpha_dropped: Vec<u8> = got.pixels().flat_map(|p| [p[0], p[1], p[2]]).collect();
            assert!(rgb == alpha_dropped, "{w}x{h}: the RGB raster differs");
            let mut differ = 0;
            for py in 0..h {
                for px in 0..w {
                    let want = shade(&enc, &labels, px, py, |ci, cj| {
                        cell_paint(&enc, &density, &labels, ci, cj)
                    });
                    differ += usize::from(got.get_pixel(px, py).0 != want);
                }
            }
            assert_eq!(differ, 0, "{w}x{h}: {differ} pixels differ");
        }
    }
}
