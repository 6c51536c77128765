//! The CPU twin of `shaders/render.wgsl`: the same per-pixel f32 arithmetic in the same
//! order, over bands of rows in parallel (rayon).
//!
//! Input: an [`Encoded`] scene and the scene's host density and labels. Output: RGBA8, row 0 at
//! the top, or the same bytes less alpha (always 255) as RGB8, into a buffer that may be
//! reused between frames. Keep the arithmetic in step with the shader.
//!
//! The drawing uses what is known about each row rather than shading every pixel alone.
//! Each cell's paint is computed once per frame (`paint.rs`). Without shapes a pixel is its
//! cell's colour, mixed with white on a border, and a border needs a neighbour in another
//! cell, so a row is filled run by run of columns over one cell (`base_row`: the right-hand
//! test only at a run's end, the test below only on rows whose next row lies in another
//! cell row), and rows over the same cells are copies of one another. A renderer keeps the
//! paints and the base rows between frames and redraws only what the cells that changed
//! reach (`paint.rs`, `base_rows.rs`), so a run's frames cost little more than their
//! shapes and the copies. The shapes are then
//! mixed into the pixels they can cover (`overlay.rs`). Every pixel is bit-identical to the
//! per-pixel reference (`reference.rs`, tested here on a busy scene and on random ones).

use super::base_rows::{base_row, bordered, column_runs, runs_by_column, BaseRows, Runs, NO_RUN};
use super::encode::{self, Encoded, NO_CELL, TILE};
use super::overlay::{RowScratch, Shapes};
use super::paint::{mix, CellPaints, PaintCache, Rgb};
use super::{Cells, Scene};
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Draws scenes on the CPU; keeps the last frame's cell paints (`PaintCache`) and base
/// rows (`BaseRows`), so drawing the frames of one run through one renderer repaints
/// only what the cells that changed reach.
#[derive(Debug, Default)]
pub struct CpuRenderer {
    kept: Box<Kept>,
    threads: Threads,
}

/// Where a [`CpuRenderer`] runs its loops (the picture is the same either way: every
/// piece of a loop writes its own pixels and cache entries, from the same inputs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Threads {
    /// Pieces of each loop on rayon's pool (the default): the least wall time per frame.
    #[default]
    Pool,
    /// Every loop on the thread that calls the renderer: no hand-off to the pool and back
    /// (three per frame, each waking the pool's threads, which then spin and yield before
    /// they sleep), so the least CPU time per frame. For callers that already keep the
    /// other cores busy, such as a [`crate::render::Recorder`], whose PNG writer threads
    /// encode earlier frames while this one is drawn.
    Calling,
}

impl Threads {
    /// Whether loops go to rayon's pool.
    pub(super) fn pool(self) -> bool {
        self == Threads::Pool
    }
}

/// What a [`CpuRenderer`] keeps between frames (boxed: a renderer is passed around by value).
#[derive(Debug, Default)]
struct Kept {
    paints: PaintCache,
    base_rows: BaseRows,
}

impl CpuRenderer {
    /// A CPU renderer on rayon's pool ([`Threads::Pool`]).
    pub fn new() -> CpuRenderer {
        CpuRenderer::default()
    }

    /// A CPU renderer running its loops as `threads` says.
    pub fn with_threads(threads: Threads) -> CpuRenderer {
        CpuRenderer {
            threads,
            ..CpuRenderer::default()
        }
    }

    /// Where this renderer runs its loops.
    pub fn threads(&self) -> Threads {
        self.threads
    }

    /// Runs the next frames' loops as `threads` says (the kept caches stay valid).
    pub fn set_threads(&mut self, threads: Threads) {
        self.threads = threads;
    }

    /// Draws `scene` after validating it; its grids must be on the host.
    pub fn render(&mut self, scene: &Scene) -> Result<image::RgbaImage> {
        let (w, h, out) = self.draw::<4>(scene, Vec::new())?;
        Ok(image::RgbaImage::from_raw(w, h, out).expect("buffer has width * height * 4 bytes"))
    }

    /// Draws `scene` as [`CpuRenderer::render`] does, without the alpha channel (always
    /// 255), into `buffer`: a recycled picture's bytes ([`crate::render::FrameWriter::spare_buffer`])
    /// or an empty `Vec`, resized as needed and overwritten whole.
    pub fn render_rgb(&mut self, scene: &Scene, buffer: Vec<u8>) -> Result<image::RgbImage> {
        let (w, h, out) = self.draw::<3>(scene, buffer)?;
        Ok(image::RgbImage::from_raw(w, h, out).expect("buffer has width * height * 3 bytes"))
    }

    /// The one drawing path of both: `C` channels per pixel into `out` (resized, overwritten
    /// whole); returns the picture's width and height with its bytes.
    fn draw<const C: usize>(
        &mut self,
        scene: &Scene,
        mut out: Vec<u8>,
    ) -> Result<(u32, u32, Vec<u8>)> {
        let (density, labels) = host_cells(scene)?;
        let enc = encode::encode(scene);
        rasterise_into::<C>(
            &enc,
            density,
            labels,
            &mut self.kept,
            self.threads,
            &mut out,
        );
        Ok((enc.params.width, enc.params.height, out))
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

/// Rasterises an encoded scene into `out` (resized to `width * height * C` bytes; its old
/// contents are all overwritten, so a recycled buffer needs no clearing): `C = 4` writes
/// RGBA8, `C = 3` the same pixels without their alpha (always 255). The cells' paints and
/// base rows come from `kept`'s caches, brought up to date with this frame.
///
/// Rows are drawn in bands of [`TILE`] rows, in parallel with [`Threads::Pool`]. A row starts as a copy of its
/// *base row*, the cell colours with their borders ([`base_row`]), which depends only on
/// the grid row under it and the one under the next picture row: the kept one
/// ([`BaseRows`]), or where none is kept one drawn per band for each such pair. Then the
/// border below and the shapes are mixed in ([`Shapes::overlay_row`]).
fn rasterise_into<const C: usize>(
    enc: &Encoded,
    density: &[f32],
    labels: &[u32],
    kept: &mut Kept,
    threads: Threads,
    out: &mut Vec<u8>,
) {
    let (w, h) = (enc.params.width as usize, enc.params.height as usize);
    out.resize(w * h * C, 0);
    let cells = CellPaints::new(enc, density, labels, &mut kept.paints, threads);
    let shapes = Shapes::new(enc);
    let runs = column_runs(&enc.pixel_cells[..w]);
    let run_of = runs_by_column(&runs, enc.params.grid_w);
    let base_rows = kept
        .base_rows
        .update::<C>(enc, labels, &runs, &cells, threads)
        .then_some(&kept.base_rows);
    let band = TILE as usize * w * C;
    // Each piece's base row and scratch space serve all its bands.
    let init = || (vec![0u8; w * C], RowScratch::new(w as u32));
    let draw_band = |(base, scratch): &mut (Vec<u8>, RowScratch), (b, rows): (usize, &mut [u8])| {
        // The grid row the base row (without borders below) was drawn for.
        let mut base_cj = None;
        for (r, row) in rows.chunks_mut(w * C).enumerate() {
            let py = (b * TILE as usize + r) as u32;
            let (cj, below) = row_cells(enc, py);
            match base_rows {
                Some(kept) => row.copy_from_slice(kept.row(cj, w * C)),
                None => {
                    if base_cj != Some(cj) {
                        base_row::<C>(enc, labels, &runs, cj, &cells, base);
                        base_cj = Some(cj);
                    }
                    row.copy_from_slice(base);
                }
            }
            if let Some(cj2) = below {
                border_below::<C>(enc, labels, &runs, run_of.as_deref(), cj, cj2, &cells, row);
            }
            if shapes.any_in_band(py) {
                let start = |px| with_border(enc, labels, px, cj, below, &cells);
                shapes.overlay_row::<C>(py, row, scratch, start);
            }
        }
    };
    if threads.pool() {
        // As many pieces as threads, not one per band: each piece a thread takes costs CPU
        // time in rayon beyond the drawing (waking, stealing, waiting for the next piece).
        let bands = h.div_ceil(TILE as usize);
        let per_thread = bands.div_ceil(rayon::current_num_threads()).max(1);
        out.par_chunks_mut(band)
            .enumerate()
            .with_min_len(per_thread)
            .for_each_init(init, draw_band);
    } else {
        let mut state = init();
        for piece in out.chunks_mut(band).enumerate() {
            draw_band(&mut state, piece);
        }
    }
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

/// Turns a [`base_row`] over grid row `cj` into the row above grid row `cj2`: every run
/// whose cell's label differs from the one below is border throughout. With `run_of`
/// ([`runs_by_column`]) the two label rows are compared 8 cells at a time, and only the
/// runs of cells that differ are visited (most cells have the label of the one below).
#[allow(clippy::too_many_arguments)]
fn border_below<const C: usize>(
    enc: &Encoded,
    labels: &[u32],
    runs: &Runs,
    run_of: Option<&[u32]>,
    cj: u32,
    cj2: u32,
    cells: &CellPaints,
    row: &mut [u8],
) {
    let gw = enc.params.grid_w;
    if cj == NO_CELL {
        return;
    }
    let mut border = |(ci, x0, x1): (u32, usize, usize)| {
        fill::<C>(row, x0, x1, bordered(enc, &cells.get(ci, cj)));
    };
    let Some(run_of) = run_of else {
        for &(ci, x0, x1) in runs {
            if ci != NO_CELL && labels[(cj2 * gw + ci) as usize] != labels[(cj * gw + ci) as usize]
            {
                border((ci, x0, x1));
            }
        }
        return;
    };
    let row_of = |j: u32| &labels[(j * gw) as usize..][..gw as usize];
    let (here, below) = (row_of(cj), row_of(cj2));
    let eights = here.chunks(8).zip(below.chunks(8)).zip(run_of.chunks(8));
    for ((here, below), run_of) in eights {
        if here == below {
            continue;
        }
        for ((h, b), &k) in here.iter().zip(below).zip(run_of) {
            if h != b && k != NO_RUN {
                border(runs[k as usize]);
            }
        }
    }
}

/// Pixel `px` of a row over grid row `cj` (`below` as [`row_cells`] gives it) before any
/// shape: its cell's colour, mixed with white on a border.
fn with_border(
    enc: &Encoded,
    labels: &[u32],
    px: u32,
    cj: u32,
    below: Option<u32>,
    cells: &CellPaints,
) -> Rgb {
    let p = &enc.params;
    let ci = enc.pixel_cells[px as usize];
    let cell = cells.get(ci, cj);
    if ci == NO_CELL || cj == NO_CELL {
        return cell.colour;
    }
    let label = labels[(cj * p.grid_w + ci) as usize];
    let mut border = false;
    if px + 1 < p.width {
        let ci2 = enc.pixel_cells[(px + 1) as usize];
        border |= ci2 != ci && ci2 != NO_CELL && labels[(cj * p.grid_w + ci2) as usize] != label;
    }
    if let Some(cj2) = below {
        border |= labels[(cj2 * p.grid_w + ci) as usize] != label;
    }
    if border {
        mix(cell.colour, [1.0; 3], p.border_alpha)
    } else {
        cell.colour
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::reference::shade;
    use crate::render::{AgentView, ColourScale, RenderOptions, BLOCKED_LABEL, NO_LABEL};
    use crate::world::{Frame, Grid, World};
    use glam::DVec2;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A scene of host grids at t = 0 with the default options and the grids' colour range.
    fn host_scene<'a>(
        frame: Frame,
        density: &'a [f32],
        labels: &'a [u32],
        agents: &'a [AgentView<'a>],
    ) -> Scene<'a> {
        Scene {
            frame,
            cells: Cells::Host { density, labels },
            agents,
            time: 0.0,
            scale: ColourScale::of(density),
            options: RenderOptions::default(),
        }
    }

    /// One renderer drawing RGBA, one RGB, each keeping its caches from frame to frame,
    /// and one drawing RGB on the calling thread ([`Threads::Calling`]).
    struct Renderers {
        rgba: CpuRenderer,
        rgb: CpuRenderer,
        calling: CpuRenderer,
    }

    impl Default for Renderers {
        fn default() -> Renderers {
            Renderers {
                rgba: CpuRenderer::new(),
                rgb: CpuRenderer::new(),
                calling: CpuRenderer::with_threads(Threads::Calling),
            }
        }
    }

    /// Asserts that `renderers` (whatever frames they drew before) draw every pixel of
    /// `scene` as the per-pixel reference does, in RGBA and in RGB (into a recycled buffer
    /// of another size), on rayon's pool and on the calling thread.
    fn assert_matches_reference(renderers: &mut Renderers, scene: &Scene, what: &str) {
        let Cells::Host { density, labels } = scene.cells else {
            unreachable!("host scenes only")
        };
        let got = renderers.rgba.render(scene).expect("a valid scene");
        let rgb = renderers.rgb.render_rgb(scene, vec![7u8; 123]).unwrap();
        let alpha_dropped: Vec<u8> = got.pixels().flat_map(|p| [p[0], p[1], p[2]]).collect();
        assert!(
            rgb.as_raw() == &alpha_dropped,
            "{what}: the RGB raster differs"
        );
        let calling = renderers.calling.render_rgb(scene, vec![9u8; 77]).unwrap();
        assert!(
            calling.as_raw() == &alpha_dropped,
            "{what}: the raster drawn on the calling thread differs"
        );
        let enc = encode::encode(scene);
        let (w, h) = got.dimensions();
        let mut differ = Vec::new();
        for py in 0..h {
            for px in 0..w {
                let want = shade(&enc, density, labels, px, py);
                if got.get_pixel(px, py).0 != want {
                    differ.push((px, py, got.get_pixel(px, py).0, want));
                }
            }
        }
        assert!(
            differ.is_empty(),
            "{what} ({w}x{h}): {} pixels differ from the reference, first {:?}",
            differ.len(),
            &differ[..differ.len().min(4)]
        );
    }

    /// A busy scene: agents with long trails and targets, labels from nearest agents, the
    /// clock, and sizes where pixels share cells (800 x 700 on a 60 x 50 grid), cells are
    /// smaller than pixels (50 x 40) and the picture letterboxes the world.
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
        let mut renderers = Renderers::default();
        for (w, h, tint) in [(800, 700, false), (50, 40, true), (300, 120, true)] {
            let scene = Scene {
                time: 12.5,
                options: RenderOptions {
                    tint,
                    ..RenderOptions::sized(w, h)
                },
                ..host_scene(frame, &density, &labels, &agents)
            };
            assert_matches_reference(&mut renderers, &scene, &format!("busy scene {w}x{h}"));
        }
    }

    /// Random scenes against the reference: grids coarser and finer than the picture,
    /// letterboxed worlds, densities with flat stretches, blocked and unreached cells,
    /// agents duplicated, on a line, outside the world, without heading, with random-walk
    /// trails (some off the picture), long lines to far targets, tint and clock on or off.
    #[test]
    fn random_scenes_equal_the_per_pixel_shader_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let mut renderers = Renderers::default();
        for case in 0..24 {
            let (ww, wh) = (rng.random_range(1.0..20.0), rng.random_range(1.0..20.0));
            let grid = Grid::new(rng.random_range(1..90), rng.random_range(1..90)).unwrap();
            let frame =
                Frame::new(World::new(-2.0, 1.0, ww - 2.0, wh + 1.0).unwrap(), grid).unwrap();
            let n = rng.random_range(1..9usize);
            let mut pos: Vec<DVec2> = (0..n)
                .map(|_| {
                    DVec2::new(
                        rng.random_range(-3.0..ww - 1.0),
                        rng.random_range(0.0..wh + 2.0),
                    )
                })
                .collect();
            if n > 2 {
                pos[1] = pos[0];
                let t = rng.random_range(0.0..1.0);
                pos[2] = pos[0].lerp(pos[n - 1], t);
            }
            let flat = rng.random_range(0..3);
            let (mut density, mut labels) = (Vec::new(), Vec::new());
            for j in 0..grid.height {
                for i in 0..grid.width {
                    let c = frame.cell_centre(i, j);
                    let d: f32 = rng.random_range(0.0..1.0);
                    density.push(if flat == 0 || d < 0.3 { 0.25 } else { d * 2.0 });
                    let k = (0..n)
                        .min_by(|&a, &b| c.distance(pos[a]).total_cmp(&c.distance(pos[b])))
                        .unwrap();
                    labels.push(match rng.random_range(0..40) {
                        0 => BLOCKED_LABEL,
                        1 => NO_LABEL,
                        _ => k as u32,
                    });
                }
            }
            let trails: Vec<Vec<DVec2>> = pos
                .iter()
                .map(|&p| {
                    let mut q = p;
                    (0..rng.random_range(0..60))
                        .map(|_| {
                            q += DVec2::new(
                                rng.random_range(-0.3..0.3),
                                rng.random_range(-0.3..0.3),
                            );
                            q
                        })
                        .collect()
                })
                .collect();
            let agents: Vec<AgentView> = (0..n)
                .map(|k| AgentView {
                    x: pos[k].x,
                    y: pos[k].y,
                    phi: if k == 3 {
                        f64::NAN
                    } else {
                        rng.random_range(-7.0..7.0)
                    },
                    target: (k % 4 != 1).then(|| {
                        DVec2::new(
                            rng.random_range(-5.0..ww + 3.0),
                            rng.random_range(-3.0..wh + 5.0),
                        )
                    }),
                    trail: &trails[k],
                })
                .collect();
            let (w, h) = (rng.random_range(1..260), rng.random_range(1..260));
            let scene = Scene {
                time: rng.random_range(0.0..1000.0),
                scale: if flat == 1 {
                    ColourScale { min: 0.5, max: 0.5 }
                } else {
                    ColourScale::of(&density)
                },
                options: RenderOptions {
                    width: w,
                    height: h,
                    tint: rng.random_range(0..2) == 0,
                    show_time: rng.random_range(0..3) > 0,
                },
                ..host_scene(frame, &density, &labels, &agents)
            };
            assert_matches_reference(&mut renderers, &scene, &format!("random scene {case}"));
        }
    }

    /// Renderers drawing a run of frames on one grid, as a recorder does: each frame moves
    /// the agents (labels change along the borders), every other frame gives a quarter of
    /// the cells a new density, random cells are blocked and unreached, and some frames
    /// change the colour scale or the tint; the world is letterboxed (background rows).
    /// Every frame must equal the reference: a cell painted, or a base row kept, from a
    /// stale density, label or palette would show the previous frame's colour.
    #[test]
    fn frames_drawn_in_sequence_equal_the_reference() {
        let frame = Frame::new(
            World::new(0.0, 0.0, 10.0, 8.0).unwrap(),
            Grid::new(40, 32).unwrap(),
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let mut pos: Vec<DVec2> = (0..4)
            .map(|_| DVec2::new(rng.random_range(1.0..9.0), rng.random_range(1.0..9.0)))
            .collect();
        let mut density = vec![0.5f32; frame.grid.cells()];
        let mut renderers = Renderers::default();
        for f in 0..10 {
            for p in &mut pos {
                *p += DVec2::new(rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6));
            }
            for d in density.iter_mut().filter(|_| f % 2 == 0) {
                if rng.random_range(0..4) == 0 {
                    *d = rng.random_range(0.0..2.0);
                }
            }
            let mut labels = Vec::with_capacity(density.len());
            for j in 0..frame.grid.height {
                for i in 0..frame.grid.width {
                    let c = frame.cell_centre(i, j);
                    let k = (0..pos.len())
                        .min_by(|&a, &b| c.distance(pos[a]).total_cmp(&c.distance(pos[b])))
                        .unwrap();
                    labels.push(match rng.random_range(0..300) {
                        0 => BLOCKED_LABEL,
                        1 => NO_LABEL,
                        _ => k as u32,
                    });
                }
            }
            let agents: Vec<AgentView> = pos
                .iter()
                .map(|p| AgentView {
                    x: p.x,
                    y: p.y,
                    phi: 0.3,
                    target: None,
                    trail: &[],
                })
                .collect();
            let scene = Scene {
                scale: if f % 3 == 2 {
                    ColourScale { min: 0.2, max: 1.5 }
                } else {
                    ColourScale { min: 0.0, max: 2.0 }
                },
                options: RenderOptions {
                    tint: f % 4 == 3,
                    ..RenderOptions::sized(160, 160)
                },
                ..host_scene(frame, &density, &labels, &agents)
            };
            assert_matches_reference(&mut renderers, &scene, &format!("frame {f} of a run"));
        }
    }
}
