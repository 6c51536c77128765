//! The cells' paint: each grid cell's colour before borders and shapes, as the shader's
//! cell colour (`shaders/render.wgsl`) computes it, once per frame.
//!
//! Input: an [`Encoded`] scene's parameters and colour table, the host density and labels.
//! Output: per cell a [`CellPaint`], its colour in `[0, 1]` floats (what borders and shapes
//! are mixed into) and that colour quantised to RGBA8 (what a pixel with nothing mixed in
//! gets). A table ([`CellPaints`]) when the grid has no more cells than the picture has
//! pixels (several pixels then share a cell), else on demand per pixel. The table is kept
//! from frame to frame ([`PaintCache`]) and only the cells whose density or label changed
//! are painted again.
//!
//! Invariant: the arithmetic is the shader's operation for operation, so the colours are
//! bit-identical to it; the colour map's differences `b - a` are taken once per frame
//! instead of per cell, which is the same f32 subtraction. A cached paint is used only for
//! the same parameters, colours, density bits and label it was painted from. `cpu.rs`
//! tests it against the per-pixel reference, frame after frame through one cache.

use super::cpu::Threads;
use super::encode::{Encoded, Params, NO_CELL};
use super::{BLOCKED_LABEL, NO_LABEL};
use rayon::prelude::*;

/// A colour in `[0, 1]` floats, sRGB-encoded.
pub(super) type Rgb = [f32; 3];

/// `a` mixed towards `b` by `t`, channel by channel: `a + (b - a) * t`.
pub(super) fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// The colour channels of an RGBA colour.
pub(super) fn rgb(c: [f32; 4]) -> Rgb {
    [c[0], c[1], c[2]]
}

/// RGBA8 of a colour: `as` truncates, which is the shader's floor for these non-negative
/// values (and not a library call, as `f32::floor` is on baseline x86-64).
#[inline(always)]
pub(super) fn quantise(c: Rgb) -> [u8; 4] {
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    [q(c[0]), q(c[1]), q(c[2]), 255]
}

/// A grid cell's colour and that colour quantised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct CellPaint {
    /// The colour borders and shapes are mixed into.
    pub colour: Rgb,
    /// `quantise(colour)`: the pixel where nothing is mixed in.
    pub rgba: [u8; 4],
}

impl CellPaint {
    fn of(colour: Rgb) -> CellPaint {
        CellPaint {
            colour,
            rgba: quantise(colour),
        }
    }
}

/// What a cell's colour depends on besides its density and label, read once per frame.
struct Palette {
    /// Colour map entry `i` and its difference to entry `i + 1`.
    lut: Vec<(Rgb, Rgb)>,
    /// Agent tints, or none when cells are not tinted.
    tints: Option<Vec<Rgb>>,
    tint_alpha: f32,
    cmin: f32,
    inv_range: f32,
    blocked: CellPaint,
    unreached: CellPaint,
}

impl Palette {
    fn of(enc: &Encoded) -> Palette {
        let p: &Params = &enc.params;
        let (lut_len, palette_len) = (p.lut_len as usize, p.palette_len as usize);
        let entry = |i: usize| rgb(enc.colours[i]);
        let lut = (0..lut_len - 1)
            .map(|i| {
                let (a, b) = (entry(i), entry(i + 1));
                (a, [b[0] - a[0], b[1] - a[1], b[2] - a[2]])
            })
            .collect();
        let flat = lut_len + palette_len;
        Palette {
            lut,
            tints: (p.tint != 0).then(|| (lut_len..flat).map(entry).collect()),
            tint_alpha: p.tint_alpha,
            cmin: p.cmin,
            inv_range: p.inv_range,
            blocked: CellPaint::of(entry(flat)),
            unreached: CellPaint::of(entry(flat + 1)),
        }
    }

    /// The paint of a cell with this density and label: flat for blocked and unreached
    /// cells, else the colour map at the scaled density (the shader's `lut()`: clamped,
    /// NaN as 0, linear between two entries), mixed with the owner's tint.
    #[inline(always)]
    fn paint(&self, density: f32, label: u32) -> CellPaint {
        if label == BLOCKED_LABEL {
            return self.blocked;
        }
        if label == NO_LABEL {
            return self.unreached;
        }
        let t = ((density - self.cmin) * self.inv_range).clamp(0.0, 1.0);
        let t = if t.is_nan() { 0.0 } else { t };
        let x = t * self.lut.len() as f32;
        let i = (x as usize).min(self.lut.len() - 1);
        let f = x - i as f32;
        let (a, d) = self.lut[i];
        let mut c = [a[0] + d[0] * f, a[1] + d[1] * f, a[2] + d[2] * f];
        if let Some(tints) = &self.tints {
            c = mix(c, tints[label as usize % tints.len()], self.tint_alpha);
        }
        CellPaint::of(c)
    }
}

/// The cell paint table of the last frame a [`super::CpuRenderer`] drew, with the inputs
/// it was computed from: the scene's parameters and colour table, and each cell's density
/// (as bits) and label. A paint is a pure function of those, so the next frame recomputes
/// only the cells whose density or label changed (in a run most frames change a few
/// hundred cells of tens of thousands: labels along moving borders, and a density only
/// while it moves), and all of them when the parameters or colours changed.
#[derive(Debug, Default)]
pub(super) struct PaintCache {
    params: Option<Params>,
    colours: Vec<[f32; 4]>,
    density: Vec<u32>,
    labels: Vec<u32>,
    table: Vec<CellPaint>,
    /// Per cell: whether the last update saw its density or label change.
    changed: Vec<bool>,
    /// Updates so far: lets a user of [`Changes`] tell whether it saw the one before.
    updates: u64,
}

/// What the last [`PaintCache`] update changed, for caches built on the paints
/// ([`super::base_rows::BaseRows`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct Changes<'a> {
    /// The update's number: the changes are since update `update - 1`.
    pub update: u64,
    /// Per cell whether its density or label changed; `None`: every cell was repainted.
    pub cells: Option<&'a [bool]>,
}

impl PaintCache {
    /// Brings the table up to date with `density` and `labels` (grid-sized) under
    /// `palette`, by bands of grid rows in parallel with [`Threads::Pool`]; returns it and
    /// what changed.
    fn update(
        &mut self,
        enc: &Encoded,
        palette: &Palette,
        density: &[f32],
        labels: &[u32],
        threads: Threads,
    ) -> (&[CellPaint], Changes<'_>) {
        let cells = density.len();
        let valid = self.params == Some(enc.params)
            && self.colours == enc.colours
            && self.table.len() == cells;
        if !valid {
            self.params = Some(enc.params);
            self.colours.clone_from(&enc.colours);
            self.table.clear();
            self.table.resize(cells, CellPaint::of([0.0; 3]));
            self.density.clear();
            self.labels.clear();
            self.changed.clear();
        }
        // An empty cache (first frame, or invalidated) paints every cell.
        let fresh = self.density.is_empty();
        if fresh {
            self.density.extend(density.iter().map(|d| d.to_bits()));
            self.labels.extend_from_slice(labels);
            self.changed.resize(cells, true);
        }
        let repaint = |((((out, seen_d), seen_l), changed), (density, labels)): Band| {
            // Blocks of cells whose densities (as bits) and labels are all as seen (most of
            // a run's frames' blocks) are found by two slice comparisons and only flagged.
            let blocks = out
                .chunks_mut(SEEN_BLOCK)
                .zip(seen_d.chunks_mut(SEEN_BLOCK))
                .zip(seen_l.chunks_mut(SEEN_BLOCK))
                .zip(changed.chunks_mut(SEEN_BLOCK))
                .zip(density.chunks(SEEN_BLOCK).zip(labels.chunks(SEEN_BLOCK)));
            for ((((out, seen_d), seen_l), changed), (density, labels)) in blocks {
                let bits: &[u32] = bytemuck::cast_slice(density);
                if !fresh && *seen_d == *bits && *seen_l == *labels {
                    changed.fill(false);
                    continue;
                }
                let seen = seen_d.iter_mut().zip(seen_l).zip(changed);
                let cells = out.iter_mut().zip(seen).zip(density.iter().zip(labels));
                for ((o, ((seen_d, seen_l), changed)), (&d, &l)) in cells {
                    *changed = fresh || *seen_d != d.to_bits() || *seen_l != l;
                    if *changed {
                        *o = palette.paint(d, l);
                        *seen_d = d.to_bits();
                        *seen_l = l;
                    }
                }
            }
        };
        if threads.pool() {
            let rows = 32 * enc.params.grid_w.max(1) as usize;
            self.table
                .par_chunks_mut(rows)
                .zip(self.density.par_chunks_mut(rows))
                .zip(self.labels.par_chunks_mut(rows))
                .zip(self.changed.par_chunks_mut(rows))
                .zip(density.par_chunks(rows).zip(labels.par_chunks(rows)))
                .for_each(repaint);
        } else {
            let table = (&mut self.table[..], &mut self.density[..]);
            let seen = ((table, &mut self.labels[..]), &mut self.changed[..]);
            repaint((seen, (density, labels)));
        }
        self.updates += 1;
        let changes = Changes {
            update: self.updates,
            cells: (!fresh).then_some(&self.changed[..]),
        };
        (&self.table, changes)
    }
}

/// Cells per block that [`PaintCache::update`] first compares whole with what it saw.
const SEEN_BLOCK: usize = 64;

/// One piece of [`PaintCache::update`]'s work: the table, seen densities (as bits), seen
/// labels and change flags of some cells, then those cells' densities and labels.
type Band<'b> = (
    (
        ((&'b mut [CellPaint], &'b mut [u32]), &'b mut [u32]),
        &'b mut [bool],
    ),
    (&'b [f32], &'b [u32]),
);

/// Every grid cell's paint, as a table or computed when asked; see the module docs.
pub(super) struct CellPaints<'a> {
    palette: Palette,
    background: CellPaint,
    grid_w: u32,
    density: &'a [f32],
    labels: &'a [u32],
    table: Option<&'a [CellPaint]>,
    changes: Option<Changes<'a>>,
}

impl<'a> CellPaints<'a> {
    /// The paints of a frame's cells: a table when the picture has at least as many pixels
    /// as the grid has cells, kept in `cache` from frame to frame ([`PaintCache`]).
    pub fn new(
        enc: &Encoded,
        density: &'a [f32],
        labels: &'a [u32],
        cache: &'a mut PaintCache,
        threads: Threads,
    ) -> CellPaints<'a> {
        let p = &enc.params;
        let palette = Palette::of(enc);
        let (gw, gh) = (p.grid_w as usize, p.grid_h as usize);
        let (table, changes) = match gw * gh <= p.width as usize * p.height as usize {
            true => {
                let (table, changes) = cache.update(enc, &palette, density, labels, threads);
                (Some(table), Some(changes))
            }
            false => (None, None),
        };
        CellPaints {
            palette,
            background: CellPaint::of(rgb(p.background)),
            grid_w: p.grid_w,
            density,
            labels,
            table,
            changes,
        }
    }

    /// What changed since the cache's previous update, when the paints are a table.
    pub fn changes(&self) -> Option<Changes<'a>> {
        self.changes
    }

    /// The paint of cell `(ci, cj)`, or the background's when either is [`NO_CELL`].
    #[inline(always)]
    pub fn get(&self, ci: u32, cj: u32) -> CellPaint {
        if ci == NO_CELL || cj == NO_CELL {
            return self.background;
        }
        let cell = (cj * self.grid_w + ci) as usize;
        match &self.table {
            Some(t) => t[cell],
            None => self.palette.paint(self.density[cell], self.labels[cell]),
        }
    }
}
