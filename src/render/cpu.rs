//! The CPU twin of `shaders/render.wgsl`: the same per-pixel f32 arithmetic in the same
//! order, over rows in parallel (rayon).
//!
//! Input: an [`Encoded`] scene and the scene's host density and labels. Output: RGBA8, row 0 at
//! the top. Keep every function here in step with its namesake in the shader.
//!
//! `shade` is the shader's `main()` for one pixel. `shade_row` draws a whole row with the
//! same arithmetic but skips the tests whose outcome is known for the row: a border needs a
//! neighbour in another grid cell (a neighbour in the same cell has the same label), so the
//! right-hand test runs only where the cell column changes and the test below only on rows
//! whose next row lies in another cell row; and a shape whose bounds miss the row's centre
//! line is dropped from each tile's list once per row instead of once per pixel (the per-pixel
//! bounds test would skip it anyway); a cell's paint is looked up once per run of pixels in
//! it (the lookup, not the arithmetic, was most of a frame's time). Every pixel is
//! bit-identical to `shade`'s (tested).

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
        scene.validate()?;
        let Cells::Host { density, labels } = scene.cells else {
            return Err(Error::Render(
                "the CPU renderer draws host grids, not GPU buffers (read the labels back, \
                 or draw with the GPU renderer on their device)"
                    .into(),
            ));
        };
        let enc = encode::encode(scene);
        Ok(rasterise(&enc, density, labels))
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
/// The reference [`shade_row`] is tested against.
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

/// Rasterises an encoded scene.
pub(crate) fn rasterise(enc: &Encoded, density: &[f32], labels: &[u32]) -> image::RgbaImage {
    let (w, h) = (enc.params.width, enc.params.height);
    let mut out = vec![0u8; w as usize * h as usize * 4];
    // Each grid cell's colour once, when the grid has no more cells than the frame has
    // pixels (several pixels then share a cell); else per pixel.
    let (gw, gh) = (enc.params.grid_w, enc.params.grid_h);
    let table: Option<Vec<CellPaint>> = (gw as u64 * gh as u64 <= w as u64 * h as u64).then(|| {
        (0..gw * gh)
            .into_par_iter()
            .map(|k| cell_paint(enc, density, labels, k % gw, k / gw))
            .collect()
    });
    let background = cell_paint(enc, density, labels, NO_CELL, NO_CELL);
    let paint = |ci: u32, cj: u32| match &table {
        _ if ci == NO_CELL || cj == NO_CELL => background,
        Some(t) => t[(cj * gw + ci) as usize],
        None => cell_paint(enc, density, labels, ci, cj),
    };
    out.par_chunks_mut(w as usize * 4)
        .enumerate()
        .for_each_init(Vec::new, |prims, (py, row)| {
            shade_row(enc, labels, py as u32, row, prims, paint)
        });
    image::RgbaImage::from_raw(w, h, out).expect("buffer has width * height * 4 bytes")
}

/// Row `py` into `row` (RGBA8, `width * 4` bytes), every pixel as [`shade`] draws it; see
/// the module docs for what is skipped. `prims` is scratch space for one tile's shapes.
fn shade_row(
    enc: &Encoded,
    labels: &[u32],
    py: u32,
    row: &mut [u8],
    prims: &mut Vec<u32>,
    paint: impl Fn(u32, u32) -> CellPaint,
) {
    let p = &enc.params;
    let cj = enc.pixel_cells[(p.width + py) as usize];
    // The row below, when it lies in another grid row (else no pixel here has a border below).
    let below = (py + 1 < p.height)
        .then(|| enc.pixel_cells[(p.width + py + 1) as usize])
        .filter(|&cj2| cj2 != cj && cj2 != NO_CELL);
    let y = py as f32 + 0.5;
    let mut last = (enc.pixel_cells[0], paint(enc.pixel_cells[0], cj));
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
        for px in tx * TILE..((tx + 1) * TILE).min(p.width) {
            let ci = enc.pixel_cells[px as usize];
            // Neighbouring pixels mostly share a cell: its paint is looked up once per run.
            if ci != last.0 {
                last = (ci, paint(ci, cj));
            }
            let cell = last.1;
            let mut c = cell.colour;
            let mut touched = false;
            if ci != NO_CELL && cj != NO_CELL {
                let label = cell.label;
                let mut border = false;
                if px + 1 < p.width {
                    let ci2 = enc.pixel_cells[(px + 1) as usize];
                    border |= ci2 != ci
                        && ci2 != NO_CELL
                        && labels[(cj * p.grid_w + ci2) as usize] != label;
                }
                if let Some(cj2) = below {
                    border |= labels[(cj2 * p.grid_w + ci) as usize] != label;
                }
                if border {
                    c = mix(c, [1.0; 3], p.border_alpha);
                    touched = true;
                }
            }
            let x = px as f32 + 0.5;
            for &k in prims.iter() {
                let prim = &enc.prims[k as usize];
                let b = prim.bbox;
                if x < b[0] || x > b[2] {
                    continue;
                }
                let a = prim.colour[3] * coverage(prim, x, y);
                if a > 0.0 {
                    c = mix(c, rgb(prim.colour), a);
                    touched = true;
                }
            }
            let rgba = if touched { quantise(c) } else { cell.rgba };
            row[px as usize * 4..px as usize * 4 + 4].copy_from_slice(&rgba);
        }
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
