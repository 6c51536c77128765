//! The density model: terms (uniform, rings, Gaussians, images), their time windows, their
//! validation, and [`Density::at`], which fixes every time-dependent parameter at one instant.

use super::image_field::ImageField;
use super::resolved::{Resolved, ResolvedDensity};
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
        Density::new(super::spec::parse_terms(spec, world)?)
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
        let moving = self.terms.iter().any(|term| {
            term.active(t)
                && matches!(term.shape, Shape::Ring(Ring {
                    radius: Radius::Growing { t0, duration, .. },
                    ..
                }) if duration > 0.0 && t >= t0 && t < t0 + duration)
        });
        ResolvedDensity { terms, moving }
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
