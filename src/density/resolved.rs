//! A density at one instant ([`ResolvedDensity`]): the CPU twin of `shaders/density.wgsl`,
//! evaluated in f64 pointwise or a row at a time, with its bound, its cache key and whether it
//! moves.

use super::exp;
use super::image_field::ImageField;
use super::rows::*;
use glam::DVec2;

/// One term with its time dependence fixed: what the shader and the CPU twin evaluate.
#[derive(Clone, Debug)]
pub(crate) enum Resolved<'a> {
    Uniform(f64),
    Ring {
        centre: DVec2,
        radius: f64,
        sigma2: f64,
        peak: f64,
        floor: f64,
    },
    Gaussian {
        mean: DVec2,
        inv: [f64; 3],
        peak: f64,
    },
    Image(&'a ImageField),
}

/// One resolved term at `q` (m).
#[inline(always)]
fn term_value(term: &Resolved<'_>, q: DVec2) -> f64 {
    match term {
        Resolved::Uniform(v) => *v,
        Resolved::Ring {
            centre,
            radius,
            sigma2,
            peak,
            floor,
        } => {
            let arg = ring_arg(q.x - centre.x, q.y - centre.y, *radius, -0.5 / sigma2);
            floor + peak * exp::exp(arg)
        }
        Resolved::Gaussian { mean, inv, peak } => {
            peak * exp::exp(gaussian_arg(q.x - mean.x, q.y - mean.y, inv))
        }
        Resolved::Image(img) => img.sample(q),
    }
}

/// A density at one instant: the CPU twin of the density shader.
#[derive(Clone, Debug)]
pub struct ResolvedDensity<'a> {
    pub(crate) terms: Vec<Resolved<'a>>,
    pub(super) moving: bool,
}

impl ResolvedDensity<'_> {
    /// Psi at `q` (m), in f64.
    pub fn value(&self, q: DVec2) -> f64 {
        self.terms.iter().map(|term| term_value(term, q)).sum()
    }

    /// Psi at the points `(x0 + (i + 0.5) dx, y)` for every `i` of `out`: the same values as
    /// [`ResolvedDensity::value`] bit for bit (terms added in the same order), evaluated term
    /// by term along the row so each term's loop is tight.
    pub fn fill_row(&self, x0: f64, dx: f64, y: f64, out: &mut [f64]) {
        crate::simd::vectorised(
            #[inline(always)]
            || self.fill_row_portable(x0, dx, y, out),
        );
    }

    #[inline(always)]
    pub(super) fn fill_row_portable(&self, x0: f64, dx: f64, y: f64, out: &mut [f64]) {
        out.fill(0.0);
        // Column centres through i32 so the conversion vectorises (rows are far narrower).
        let x = |i: usize| x0 + ((i as i32) as f64 + 0.5) * dx;
        for term in &self.terms {
            match term {
                Resolved::Uniform(v) => out.iter_mut().for_each(|o| *o += v),
                Resolved::Ring {
                    centre,
                    radius,
                    sigma2,
                    peak,
                    floor,
                } => {
                    add_ring_row(
                        out,
                        |i| x(i) - centre.x,
                        x0 - centre.x,
                        dx,
                        y - centre.y,
                        *radius,
                        *sigma2,
                        *peak,
                        *floor,
                    );
                }
                Resolved::Gaussian { mean, inv, peak } => {
                    let dy = y - mean.y;
                    exp_row(
                        out,
                        |i| gaussian_arg(x(i) - mean.x, dy, inv),
                        |o, e| *o += peak * e,
                    );
                }
                Resolved::Image(img) => {
                    for (i, o) in out.iter_mut().enumerate() {
                        *o += img.sample(DVec2::new(x(i), y));
                    }
                }
            }
        }
    }

    /// Whether the rows at heights `ya` and `yb` (m) hold the same values bit for bit,
    /// [`Self::fill_row`] for one standing for the other: every term depends on the height
    /// only through its offset from the term's centre squared, and the two offsets are
    /// equal or exact negatives (a ring or axis-aligned Gaussian centred between them).
    pub fn same_rows(&self, ya: f64, yb: f64) -> bool {
        let mirror = |c: f64| {
            let (a, b) = (ya - c, yb - c);
            a == b || a == -b
        };
        self.terms.iter().all(|term| match term {
            Resolved::Uniform(_) => true,
            Resolved::Ring { centre, .. } => mirror(centre.y),
            // With no cross term, dy enters as dy * dy only (the cross product is +-0 and
            // leaves the sum unchanged).
            Resolved::Gaussian { mean, inv, .. } => inv[1] == 0.0 && mirror(mean.y),
            Resolved::Image(_) => ya == yb,
        })
    }

    /// An upper bound of Psi over the plane (sum of each term's maximum).
    pub fn bound(&self) -> f64 {
        self.terms
            .iter()
            .map(|term| match term {
                Resolved::Uniform(v) => *v,
                Resolved::Ring { peak, floor, .. } => peak + floor,
                Resolved::Gaussian { peak, .. } => *peak,
                Resolved::Image(img) => img.scale() * img.max_luminance() as f64,
            })
            .sum()
    }

    /// A value that is equal for two instants exactly when their fields are equal term by
    /// term (parameters as f64 bits, images by identity): the CPU backend resamples the grid
    /// only when it changes.
    pub fn key(&self) -> Vec<u64> {
        let mut key = Vec::with_capacity(8 * self.terms.len());
        for term in &self.terms {
            match term {
                Resolved::Uniform(v) => key.extend([0, v.to_bits()]),
                Resolved::Ring {
                    centre,
                    radius,
                    sigma2,
                    peak,
                    floor,
                } => key.extend([
                    1,
                    centre.x.to_bits(),
                    centre.y.to_bits(),
                    radius.to_bits(),
                    sigma2.to_bits(),
                    peak.to_bits(),
                    floor.to_bits(),
                ]),
                Resolved::Gaussian { mean, inv, peak } => key.extend([
                    2,
                    mean.x.to_bits(),
                    mean.y.to_bits(),
                    inv[0].to_bits(),
                    inv[1].to_bits(),
                    inv[2].to_bits(),
                    peak.to_bits(),
                ]),
                Resolved::Image(img) => key.extend([
                    3,
                    img.luminance().as_ptr() as u64,
                    img.scale().to_bits(),
                    img.luminance().len() as u64,
                ]),
            }
        }
        key
    }

    /// Whether a term changes continuously at this instant (a ring in its growth phase), so
    /// that the next step's field will differ: the CPU backend then samples it afresh each
    /// step instead of caching it. A property of the density and the instant alone, so the
    /// backend's results do not depend on the calls before.
    pub fn is_moving(&self) -> bool {
        self.moving
    }

    /// Whether no term is active at this instant (Psi = 0 everywhere).
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Psi at every cell centre of `frame`, row-major, in f64 (multi-threaded).
    pub fn sample_grid(&self, frame: &crate::world::Frame) -> Vec<f64> {
        use rayon::prelude::*;
        let w = frame.grid.width as usize;
        let mut out = vec![0.0; frame.grid.cells()];
        out.par_chunks_mut(w)
            .enumerate()
            .for_each(|(j, row)| self.fill_grid_row(frame, j, row));
        out
    }

    /// [`ResolvedDensity::sample_grid`]'s values as f32 (`v as f32`) into `out` (resized),
    /// on the calling thread, through one reused row of f64 (`row`): for a caller that
    /// samples once per frame and already keeps the other cores busy (the frame recorder),
    /// where rayon's hand-off and a fresh grid would cost more than the sampling.
    pub fn sample_grid_f32_into(
        &self,
        frame: &crate::world::Frame,
        out: &mut Vec<f32>,
        row: &mut Vec<f64>,
    ) {
        let w = frame.grid.width as usize;
        out.clear();
        row.resize(w, 0.0);
        for j in 0..frame.grid.height as usize {
            self.fill_grid_row(frame, j, row);
            out.extend(row.iter().map(|&v| v as f32));
        }
    }

    /// Psi at the cell centres of grid row `j` of `frame`.
    fn fill_grid_row(&self, frame: &crate::world::Frame, j: usize, row: &mut [f64]) {
        let d = frame.cell_size();
        let y = frame.world.y0 + (j as f64 + 0.5) * d.y;
        self.fill_row(frame.world.x0, d.x, y, row);
    }
}
