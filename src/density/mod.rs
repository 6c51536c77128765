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

mod exp;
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

/// Lanes of the row loops: four SSE2 register pairs of independent `exp` chains.
const LANES: usize = 8;

/// The exponent of the ring's Gaussian at offset `(ex, ey)` (m) from its centre, `s` =
/// `-1 / (2 sigma2)`; its value is `floor + peak * exp(..)`. Written once so that pointwise
/// and row-wise sampling round alike.
#[inline(always)]
fn ring_arg(ex: f64, ey: f64, radius: f64, s: f64) -> f64 {
    let d = (ex * ex + ey * ey).sqrt() - radius;
    d * d * s
}

/// The exponent of a Gaussian at offset `(dx, dy)` (m) from its mean, `inv` the inverse
/// covariance; its value is `peak * exp(..)`.
#[inline(always)]
fn gaussian_arg(dx: f64, dy: f64, inv: &[f64; 3]) -> f64 {
    -0.5 * (inv[0] * dx * dx + 2.0 * inv[1] * dx * dy + inv[2] * dy * dy)
}

/// Where along one row a ring's value can differ from its floor: offsets `e` from the centre
/// along the row with `inner <= |e| <= outer` (m), an empty band when `outer < 0`. Outside
/// it, `floor + peak * exp(..)` rounds to `floor` exactly, so the row loop adds the floor
/// without evaluating `exp` (bit-identical to [`ResolvedDensity::value`]; the paper's ring
/// has most of the world in its flat floor while it is small).
#[derive(Clone, Copy, Debug)]
struct RingBand {
    inner: f64,
    outer: f64,
}

/// The [`RingBand`] of a ring for the row at offset `ey` (m) from its centre.
///
/// `floor + peak * e` rounds to `floor` when `peak * e < floor * 2^-54` (half an ulp of
/// `floor`); with `e = exp(a)` good to 2 ulp, `a < ln(floor / peak) - 56 ln 2` is enough.
/// Below `a = -708`, `exp` returns exactly 0 whatever the floor. With `a = -(d - r)^2 /
/// (2 sigma2)`, the band is `|d - r| <= sqrt(-2 sigma2 a_min)`, widened by a relative
/// 1e-9 and 1e-9 m against rounding (the column bounds add one more cell).
fn ring_band(radius: f64, sigma2: f64, peak: f64, floor: f64, ey: f64) -> RingBand {
    let a_min = if peak <= 0.0 {
        0.0
    } else if floor > 0.0 {
        ((floor / peak).ln() - 56.0 * std::f64::consts::LN_2).max(-708.0)
    } else {
        -708.0
    };
    if a_min >= 0.0 {
        return RingBand {
            inner: 0.0,
            outer: -1.0,
        };
    }
    let half = (-2.0 * sigma2 * a_min).sqrt() * (1.0 + 1e-9) + 1e-9;
    let (d_in, d_out) = (radius - half, radius + half);
    let ey2 = ey * ey;
    let outer = if d_out * d_out >= ey2 {
        (d_out * d_out - ey2).sqrt()
    } else {
        -1.0
    };
    let inner = if d_in > 0.0 && d_in * d_in > ey2 {
        (d_in * d_in - ey2).sqrt()
    } else {
        0.0
    };
    RingBand { inner, outer }
}

impl RingBand {
    /// The column ranges `[lo, hi)`, in order, of a row of `n` cells whose centre `i` is at
    /// offset `e0 + (i + 0.5) dx` (m) from the ring's centre, that must be evaluated; every
    /// column outside them is at the floor. Each bound is pushed out by a whole cell;
    /// an unused range is empty.
    fn columns(self, e0: f64, dx: f64, n: usize) -> [(usize, usize); 2] {
        // The column whose centre sits at offset e, as a real number.
        let col = |e: f64| (e - e0) / dx - 0.5;
        let clamp = |c: f64| c.clamp(0.0, n as f64) as usize;
        let (mut first, mut second) = ((0, 0), (0, 0));
        if self.outer >= 0.0 {
            let lo = clamp(col(-self.outer).floor() - 1.0);
            let hi = clamp(col(self.outer).ceil() + 2.0);
            let (hole_lo, hole_hi) = if self.inner > 0.0 {
                (
                    clamp(col(-self.inner).ceil() + 1.0),
                    clamp(col(self.inner).floor() - 1.0),
                )
            } else {
                (0, 0)
            };
            if hole_lo < hole_hi && lo <= hole_lo && hole_hi <= hi {
                first = (lo, hole_lo);
                second = (hole_hi, hi);
            } else {
                first = (lo, hi);
            }
        }
        [first, second]
    }
}

/// `store(&mut out[i], exp(arg(i)))` for every `i`, `LANES` values at a time.
#[inline(always)]
fn exp_row(out: &mut [f64], arg: impl Fn(usize) -> f64, store: impl Fn(&mut f64, f64)) {
    let mut chunks = out.chunks_exact_mut(LANES);
    let mut base = 0;
    for chunk in &mut chunks {
        let mut lanes: [f64; LANES] = std::array::from_fn(|l| arg(base + l));
        exp::exp_lanes(&mut lanes);
        for (o, e) in chunk.iter_mut().zip(lanes) {
            store(o, e);
        }
        base += LANES;
    }
    // The tail through the same vector code, padded (one scalar `exp` costs about as
    // much as a whole vector of them).
    let tail = chunks.into_remainder();
    if !tail.is_empty() {
        let mut lanes: [f64; LANES] =
            std::array::from_fn(|l| if l < tail.len() { arg(base + l) } else { 0.0 });
        exp::exp_lanes(&mut lanes);
        for (o, e) in tail.iter_mut().zip(lanes) {
            store(o, e);
        }
    }
}

/// Whether offsets `ex(i)` of a row of `n` columns are symmetric bit for bit:
/// `ex(n - 1 - i) == -ex(i)` for every `i`. Without an early exit, so the check vectorises.
#[inline(always)]
fn is_mirrored(n: usize, ex: impl Fn(usize) -> f64) -> bool {
    n > 1 && (0..n / 2).fold(true, |ok, i| ok & (ex(n - 1 - i) == -ex(i)))
}

/// Columns per block of [`add_ring_row`]'s stack buffer.
const BLOCK: usize = 128;

/// Adds a ring's values to the row `out`, whose column `i` sits at offset `ex(i)` (m) from
/// the ring's centre along the row and `ey` across. Only the ring's band is evaluated (see
/// [`RingBand`]); and when the row is mirror-symmetric about the centre (`ex(n - 1 - i) ==
/// -ex(i)` bit for bit, as for a ring centred in the world), only its left half, each value
/// added to both mirror columns: the values are bit-identical since only `ex^2` enters.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn add_ring_row(
    out: &mut [f64],
    ex: impl Fn(usize) -> f64,
    e0: f64,
    dx: f64,
    ey: f64,
    radius: f64,
    sigma2: f64,
    peak: f64,
    floor: f64,
) {
    let n = out.len();
    let s = -0.5 / sigma2;
    let bands = ring_band(radius, sigma2, peak, floor, ey).columns(e0, dx, n);
    let mirrored = is_mirrored(n, &ex);
    let half = if mirrored { n.div_ceil(2) } else { n };
    let mut block = [0.0; BLOCK];
    for start in (0..half).step_by(BLOCK) {
        let end = (start + BLOCK).min(half);
        let vals = &mut block[..end - start];
        vals.fill(floor);
        for &(lo, hi) in &bands {
            let (a, b) = (lo.max(start), hi.min(end));
            if a < b {
                exp_row(
                    &mut vals[a - start..b - start],
                    |i| ring_arg(ex(a + i), ey, radius, s),
                    |o, e| *o = floor + peak * e,
                );
            }
        }
        for (o, v) in out[start..end].iter_mut().zip(vals.iter()) {
            *o += v;
        }
        if mirrored {
            // Column `start + k` mirrors to `n - 1 - start - k`; the middle column of an odd
            // row is its own mirror and already added.
            let (lo, hi) = ((n - end).max(half), n - start);
            for (o, v) in out[lo..hi].iter_mut().rev().zip(vals.iter()) {
                *o += v;
            }
        }
    }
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
    moving: bool,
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
    fn fill_row_portable(&self, x0: f64, dx: f64, y: f64, out: &mut [f64]) {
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

    fn uniform(seed: &mut u64) -> f64 {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The row loops skip `exp` outside each ring's band and evaluate mirror-symmetric rows
    /// by halves; neither may change a single bit against the pointwise values. Random
    /// rings, narrow to wide, with and without floor, centred (mirrored rows) or not,
    /// inside the world or outside, after another term or first.
    #[test]
    fn ring_shortcuts_equal_pointwise_values_bit_for_bit() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut mirrored_cases = 0;
        for case in 0..400 {
            let u = |s: &mut u64| uniform(s);
            let w = [16, 32, 64, 256, 7, 33, 100][case % 7];
            let h = 1 + (u(&mut seed) * 12.0) as u32;
            let centred = case % 2 == 0;
            let world = if centred {
                World::new(0.0, 0.0, 10.0, 10.0).unwrap()
            } else {
                let x0 = -3.0 + 6.0 * u(&mut seed);
                World::new(x0, -1.0, x0 + 0.5 + 20.0 * u(&mut seed), 4.0).unwrap()
            };
            let frame = Frame::new(world, Grid::new(w, h).unwrap()).unwrap();
            let centre = if centred {
                DVec2::new(5.0, 10.0 * u(&mut seed))
            } else {
                DVec2::new(-10.0 + 30.0 * u(&mut seed), -5.0 + 14.0 * u(&mut seed))
            };
            let ring = Ring {
                centre,
                radius: Radius::Fixed(8.0 * u(&mut seed)),
                sigma2: 10f64.powf(-3.0 + 4.0 * u(&mut seed)),
                peak: [0.0, 1.0, 10f64.powf(-3.0 + 6.0 * u(&mut seed))][case % 3],
                floor: [0.0, 1e-3, 10f64.powf(-8.0 + 8.0 * u(&mut seed)), 5.0][case % 4],
            };
            let mut terms = vec![Term::always(Shape::Ring(ring))];
            if case % 5 == 0 {
                terms.insert(
                    0,
                    Term::always(Shape::Gaussian(Gaussian::isotropic(centre, 2.0, 1.0))),
                );
            }
            let d = Density::new(terms).unwrap();
            let r = d.at(0.0);
            let dx = frame.cell_size().x;
            let ex = |i: usize| frame.world.x0 + ((i as i32) as f64 + 0.5) * dx - centre.x;
            mirrored_cases += usize::from(is_mirrored(w as usize, ex));
            let grid = r.sample_grid(&frame);
            let mut row = vec![0.0; w as usize];
            for j in 0..h {
                let y = frame.world.y0 + (j as f64 + 0.5) * frame.cell_size().y;
                r.fill_row_portable(frame.world.x0, dx, y, &mut row);
                for i in 0..w {
                    let v = r.value(frame.cell_centre(i, j));
                    let k = (j * w + i) as usize;
                    assert_eq!(
                        grid[k].to_bits(),
                        v.to_bits(),
                        "case {case}, cell ({i}, {j})"
                    );
                    assert_eq!(
                        row[i as usize].to_bits(),
                        v.to_bits(),
                        "case {case}, portable"
                    );
                }
            }
        }
        // The power-of-two widths of a 10 m world centred at 5 m are exactly symmetric.
        assert!(mirrored_cases >= 100, "{mirrored_cases} mirrored cases");
    }

    /// `same_rows` may only claim rows whose samples are bit-identical; for densities
    /// centred in the world it finds the mirror pairs.
    #[test]
    fn same_rows_means_bit_identical_rows() {
        let world = World::new(0.0, 0.0, 10.0, 10.0).unwrap();
        let mut seed = 0x853c_49e6_748f_ea9bu64;
        let mut paired = 0;
        for case in 0..60 {
            let h = [64u32, 100, 33, 256][case % 4];
            let frame = Frame::new(world, Grid::new(48, h).unwrap()).unwrap();
            let cy = if case % 3 == 0 {
                5.0
            } else {
                10.0 * uniform(&mut seed)
            };
            let ring = Shape::Ring(Ring {
                centre: DVec2::new(3.0, cy),
                radius: Radius::Fixed(4.0 * uniform(&mut seed)),
                sigma2: 0.05 + uniform(&mut seed),
                peak: 1.0,
                floor: 1e-3,
            });
            let sxy = if case % 2 == 0 { 0.0 } else { 0.3 };
            let gauss = Shape::Gaussian(Gaussian {
                mean: DVec2::new(7.0, cy),
                cov: [1.0, sxy, 2.0],
                weight: 1.0,
            });
            let d = Density::new(vec![Term::always(ring), Term::always(gauss)]).unwrap();
            let r = d.at(0.0);
            let dy = frame.cell_size().y;
            let y = |j: u32| (j as f64 + 0.5) * dy;
            let (mut a, mut b) = (vec![0.0; 48], vec![0.0; 48]);
            for j in 0..h {
                let m = h - 1 - j;
                if r.same_rows(y(j), y(m)) {
                    paired += usize::from(j != m);
                    r.fill_row(0.0, frame.cell_size().x, y(j), &mut a);
                    r.fill_row(0.0, frame.cell_size().x, y(m), &mut b);
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&a), bits(&b), "case {case}: rows {j} and {m}");
                }
            }
        }
        assert!(paired >= 200, "{paired} mirror pairs found");
    }

    #[test]
    fn mirror_check_needs_exact_symmetry() {
        let ex = |c: f64| move |i: usize| ((i as f64) + 0.5) * (10.0 / 256.0) - c;
        assert!(is_mirrored(256, ex(5.0)));
        assert!(!is_mirrored(256, ex(5.01)));
        assert!(!is_mirrored(1, ex(0.5 * 10.0 / 256.0)));
    }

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
