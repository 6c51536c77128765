//! Stage 1: the density field Psi over the world.
//!
//! Input: a [`Density`] (a sum of analytic terms and images, each optionally active only in
//! a time window) and a time `t` in seconds. Output: Psi >= 0 sampled at every cell centre.
//! The GPU evaluates the same resolved terms in `shaders/density.wgsl` ([`gpu`]); the CPU twin
//! ([`ResolvedDensity::value`]) evaluates them in f64 and is the reference.
//!
//! Invariants: every term is non-negative everywhere, so Psi >= 0; [`ResolvedDensity::bound`]
//! is an upper bound of Psi over the whole plane (the integral stage derives its fixed-point
//! scale from it).

pub mod gpu;
mod image_field;
mod spec;

pub use image_field::ImageField;

use crate::error::{Error, Result};
use glam::DVec2;
use std::f64::consts::PI;

/// The radius of a ring, fixed or growing linearly in time (the paper's expanding circle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Radius {
    /// A constant radius (m).
    Fixed(f64),
    /// `r0` until `t0`, then linear growth to `r1` over `duration` seconds, then `r1`.
    Growing {
        /// Radius before `t0` (m).
        r0: f64,
        /// Final radius (m).
        r1: f64,
        /// Start of growth (s).
        t0: f64,
        /// Length of the growth phase (s); 0 jumps straight to `r1`.
        duration: f64,
    },
}

impl Radius {
    /// The radius at time `t` (s), in metres.
    pub fn at(&self, t: f64) -> f64 {
        match *self {
            Radius::Fixed(r) => r,
            Radius::Growing {
                r0,
                r1,
                t0,
                duration,
            } => {
                if t < t0 {
                    r0
                } else if duration <= 0.0 || t >= t0 + duration {
                    r1
                } else {
                    r0 + (r1 - r0) * (t - t0) / duration
                }
            }
        }
    }
}

/// A ring of Gaussians: `floor + peak * exp(-(|q - centre| - r)^2 / (2 sigma2))`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ring {
    /// Centre of the ring (m).
    pub centre: DVec2,
    /// Radius (m), possibly growing in time.
    pub radius: Radius,
    /// Variance of the radial Gaussian profile (m^2), > 0.
    pub sigma2: f64,
    /// Height of the profile on the ring, >= 0.
    pub peak: f64,
    /// Constant added everywhere, >= 0 (keeps every cell's mass positive).
    pub floor: f64,
}

/// A weighted bivariate normal pdf: `weight * N(q; mean, cov)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gaussian {
    /// Mean (m).
    pub mean: DVec2,
    /// Covariance `[sxx, sxy, syy]` (m^2); must be positive definite.
    pub cov: [f64; 3],
    /// Weight (the integral of the term over the plane), >= 0.
    pub weight: f64,
}

impl Gaussian {
    /// An isotropic Gaussian with variance `sigma2` (m^2) on both axes.
    pub fn isotropic(mean: DVec2, sigma2: f64, weight: f64) -> Gaussian {
        Gaussian {
            mean,
            cov: [sigma2, 0.0, sigma2],
            weight,
        }
    }

    fn det(&self) -> f64 {
        self.cov[0] * self.cov[2] - self.cov[1] * self.cov[1]
    }

    /// Inverse covariance `[a, b, c]` such that the exponent is `-(a dx^2 + 2 b dx dy + c dy^2)/2`,
    /// and the peak value `weight / (2 pi sqrt(det))`.
    pub(crate) fn inverse_and_peak(&self) -> ([f64; 3], f64) {
        let d = self.det();
        (
            [self.cov[2] / d, -self.cov[1] / d, self.cov[0] / d],
            self.weight / (2.0 * PI * d.sqrt()),
        )
    }
}

/// The shape of one density term.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    /// A constant value, >= 0.
    Uniform(f64),
    /// A ring of Gaussians.
    Ring(Ring),
    /// A weighted normal pdf.
    Gaussian(Gaussian),
    /// An image's luminance stretched over the world rectangle, times a scale.
    Image(ImageField),
}

/// A half-open time window `[from, until)` in seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// Start (s), inclusive.
    pub from: f64,
    /// End (s), exclusive.
    pub until: f64,
}

/// One additive term of a density.
#[derive(Clone, Debug, PartialEq)]
pub struct Term {
    /// What the term looks like.
    pub shape: Shape,
    /// When it is active; `None` means always.
    pub window: Option<Window>,
}

impl Term {
    /// A term active at all times.
    pub fn always(shape: Shape) -> Term {
        Term {
            shape,
            window: None,
        }
    }

    /// A term active during `[from, until)` seconds.
    pub fn during(shape: Shape, from: f64, until: f64) -> Term {
        Term {
            shape,
            window: Some(Window { from, until }),
        }
    }

    fn active(&self, t: f64) -> bool {
        self.window.is_none_or(|w| t >= w.from && t < w.until)
    }
}

/// A density field Psi: the sum of its terms that are active at the time asked for.
#[derive(Clone, Debug, PartialEq)]
pub struct Density {
    terms: Vec<Term>,
}

impl Density {
    /// A density from validated terms. Errors name the first bad parameter.
    pub fn new(terms: Vec<Term>) -> Result<Density> {
        if terms.is_empty() {
            return Err(Error::InvalidDensity(
                "a density needs at least one term".into(),
            ));
        }
        for (k, term) in terms.iter().enumerate() {
            validate_term(term)
                .map_err(|m| Error::InvalidDensity(format!("term {}: {m}", k + 1)))?;
        }
        Ok(Density { terms })
    }

    /// Psi = `value` everywhere.
    pub fn uniform(value: f64) -> Result<Density> {
        Density::new(vec![Term::always(Shape::Uniform(value))])
    }

    /// Parses the CLI grammar, e.g. `ring:cx=5,cy=5,r=3.5,sigma2=0.05,peak=1,floor=0.001`,
    /// `gauss:cx=2,cy=3,sigma2=0.5,w=1 + uniform:value=0.01`, `image:map.png,scale=2`.
    /// Every term also takes `from=..,until=..` (s) to make it active only in that window,
    /// and rings take `r0=..,r1=..,t0=..,T=..` instead of `r=..` to grow in time.
    /// `world` is the rectangle image terms are stretched over.
    pub fn parse(spec: &str, world: &crate::world::World) -> Result<Density> {
        Density::new(spec::parse_terms(spec, world)?)
    }

    /// The terms, in order.
    pub fn terms(&self) -> &[Term] {
        &self.terms
    }

    /// The terms active at `t`, with time-dependent parameters fixed at their value at `t`.
    pub fn at(&self, t: f64) -> ResolvedDensity<'_> {
        let terms = self
            .terms
            .iter()
            .filter(|term| term.active(t))
            .map(|term| match &term.shape {
                Shape::Uniform(v) => Resolved::Uniform(*v),
                Shape::Ring(r) => Resolved::Ring {
                    centre: r.centre,
                    radius: r.radius.at(t),
                    sigma2: r.sigma2,
                    peak: r.peak,
                    floor: r.floor,
                },
                Shape::Gaussian(g) => {
                    let (inv, peak) = g.inverse_and_peak();
                    Resolved::Gaussian {
                        mean: g.mean,
                        inv,
                        peak,
                    }
                }
                Shape::Image(img) => Resolved::Image(img),
            })
            .collect();
        ResolvedDensity { terms }
    }
}

fn validate_term(term: &Term) -> std::result::Result<(), String> {
    fn nonneg(name: &str, v: f64) -> std::result::Result<(), String> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(format!("{name} must be finite and >= 0, got {v}"))
        }
    }
    fn finite(name: &str, v: f64) -> std::result::Result<(), String> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(format!("{name} must be finite, got {v}"))
        }
    }
    if let Some(w) = term.window {
        if w.from.is_nan() || w.until.is_nan() || w.until <= w.from {
            return Err(format!(
                "time window needs from < until, got from={} until={}",
                w.from, w.until
            ));
        }
    }
    match &term.shape {
        Shape::Uniform(v) => nonneg("value", *v),
        Shape::Ring(r) => {
            finite("cx", r.centre.x)?;
            finite("cy", r.centre.y)?;
            match r.radius {
                Radius::Fixed(v) => nonneg("r", v)?,
                Radius::Growing {
                    r0,
                    r1,
                    t0,
                    duration,
                } => {
                    nonneg("r0", r0)?;
                    nonneg("r1", r1)?;
                    finite("t0", t0)?;
                    nonneg("T", duration)?;
                }
            }
            if !(r.sigma2.is_finite() && r.sigma2 > 0.0) {
                return Err(format!("sigma2 must be finite and > 0, got {}", r.sigma2));
            }
            nonneg("peak", r.peak)?;
            nonneg("floor", r.floor)
        }
        Shape::Gaussian(g) => {
            finite("cx", g.mean.x)?;
            finite("cy", g.mean.y)?;
            nonneg("w", g.weight)?;
            let [sxx, sxy, syy] = g.cov;
            for (n, v) in [("sxx", sxx), ("sxy", sxy), ("syy", syy)] {
                finite(n, v)?;
            }
            if !(sxx > 0.0 && syy > 0.0 && sxx * syy - sxy * sxy > 0.0) {
                return Err(format!(
                    "covariance [sxx={sxx}, sxy={sxy}, syy={syy}] is not positive definite"
                ));
            }
            Ok(())
        }
        Shape::Image(img) => nonneg("scale", img.scale()),
    }
}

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
            let d = (q - *centre).length() - radius;
            floor + peak * (-d * d / (2.0 * sigma2)).exp()
        }
        Resolved::Gaussian { mean, inv, peak } => {
            let d = q - *mean;
            let quad = inv[0] * d.x * d.x + 2.0 * inv[1] * d.x * d.y + inv[2] * d.y * d.y;
            peak * (-0.5 * quad).exp()
        }
        Resolved::Image(img) => img.sample(q),
    }
}

/// A density at one instant: the CPU twin of the density shader.
#[derive(Clone, Debug)]
pub struct ResolvedDensity<'a> {
    pub(crate) terms: Vec<Resolved<'a>>,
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
        out.fill(0.0);
        for term in &self.terms {
            for (i, o) in out.iter_mut().enumerate() {
                *o += term_value(term, DVec2::new(x0 + (i as f64 + 0.5) * dx, y));
            }
        }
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

    /// Whether no term is active at this instant (Psi = 0 everywhere).
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Psi at every cell centre of `frame`, row-major, in f64 (multi-threaded).
    pub fn sample_grid(&self, frame: &crate::world::Frame) -> Vec<f64> {
        use rayon::prelude::*;
        let w = frame.grid.width as usize;
        let mut out = vec![0.0; frame.grid.cells()];
        let d = frame.cell_size();
        out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
            self.fill_row(
                frame.world.x0,
                d.x,
                frame.world.y0 + (j as f64 + 0.5) * d.y,
                row,
            );
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Frame, Grid, World};

    #[test]
    fn row_evaluation_equals_pointwise_values_bit_for_bit() {
        let world = World::new(-1.0, 0.5, 11.0, 9.5).unwrap();
        let frame = Frame::new(world, Grid::new(37, 23).unwrap()).unwrap();
        let img = ImageField::from_luminance(3, 2, vec![0.1, 0.5, 0.9, 0.3, 0.0, 1.0], 2.0, world)
            .unwrap();
        let d = Density::new(vec![
            Term::always(Shape::Uniform(0.25)),
            Term::always(Shape::Ring(Ring {
                centre: DVec2::new(5.0, 5.0),
                radius: Radius::Fixed(3.0),
                sigma2: 0.05,
                peak: 1.0,
                floor: 1e-3,
            })),
            Term::always(Shape::Gaussian(Gaussian {
                mean: DVec2::new(3.0, 4.0),
                cov: [1.5, 0.6, 0.8],
                weight: 2.0,
            })),
            Term::always(Shape::Image(img)),
        ])
        .unwrap();
        let r = d.at(0.0);
        let grid = r.sample_grid(&frame);
        let mut sums = crate::integrals::rows::RowSums::empty();
        let mut psi = Vec::new();
        sums.sample(&r, &frame, &mut psi);
        for j in 0..23u32 {
            for i in 0..37u32 {
                let v = r.value(frame.cell_centre(i, j));
                let k = (j * 37 + i) as usize;
                assert_eq!(grid[k].to_bits(), v.to_bits(), "cell ({i}, {j})");
                assert_eq!(psi[k].to_bits(), v.to_bits(), "cell ({i}, {j})");
            }
        }
    }
}
