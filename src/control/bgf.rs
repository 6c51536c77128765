//! The BGF composite adaptive controller (eqs. 15-30), one instance per agent.
//!
//! Unknown parameters: the inverse actuator gains `a = (1/b1, 1/b2)`. Per step, using only
//! the agent's own pose, its own last applied input and its neighbours' estimates:
//! 1. *Measurement.* Body velocities `(v_act, w_act)` from the pose difference over the last
//!    step (`w_act = wrap(dphi)/dt`; `v_act` is the chord projected on the mid-step heading,
//!    divided by `sinc(dphi/2)` so that it is exact for a constant-input arc). Exactly,
//!    `(u, w) = diag(v_act, w_act) a`.
//! 2. *Filters (eqs. 27-28).* Both sides pass through `lambda_f / (p + lambda_f)` (exact
//!    discretisation of the first-order lag): `W = filtered diag(v_act, w_act)`,
//!    `y = filtered (u, w)`, prediction error `e_pred = W a_hat - y`.
//! 3. *Control (eq. 24).* Certainty equivalence: `(u, w) = Y a_hat` with `Y` from
//!    [`Shaping::regressor`], `u` signed by the driving direction.
//! 4. *Adaptation (eq. 25).* `a_hat' = -P (T + W^T R e_pred) - eta P sum_l (a_hat - a_hat_l)`
//!    with the tracking term `T = -chi0 (k_e (e^2 - psi tan(psi)), psi Y22)`. The terms linear
//!    in `a_hat` (prediction and consensus) are stiff (`P R W^2` reaches hundreds per second
//!    with `R = 100 I`), so the step is linearly implicit Euler in them: stable at any `dt`,
//!    first order like explicit Euler.
//! 5. *BGF gain (eqs. 29-30).* `d/dt P^-1 = -lambda(t) P^-1 + W^T W`,
//!    `lambda(t) = lambda0 (1 - ||P|| / k0)` (spectral norm), integrated exactly over the step
//!    with `lambda` frozen at its start value; this keeps `P^-1` positive definite and
//!    `||P||` at or below `k0` once there (from above, `lambda < 0` shrinks `P`).
//!
//! With `a_hat(0) = a` and `b = (1, 1)` the control is exactly FL's; the estimates then move
//! only through the tracking term, which the prediction term pulls back.
//! Invariant: `a_hat` stays finite and inside [`BgfParams::bounds`] (a projection that is
//! inactive in normal runs), `P` stays symmetric positive definite.

use super::shaping::COS_FLOOR;
use super::{Command, Controller, Observation, Polar, Pose, Shaping};
use crate::agents::wrap_angle;
use glam::{DMat2, DVec2};

/// Parameters of eqs. (24)-(30); defaults are the paper's printed values (Section V).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BgfParams {
    /// `chi0` (dimensionless), weight of the tracking term (`s = chi0 x`, eqs. 15-16).
    pub chi0: f64,
    /// Diagonal of the initial gain `P0` (dimensionless).
    pub p0: [f64; 2],
    /// Diagonal of the prediction-error weight `R`.
    pub r: [f64; 2],
    /// Low-pass filter corner `lambda_f` (1/s, eq. 28).
    pub lambda_f: f64,
    /// Gain bound `k0` on `||P||` (eq. 30).
    pub k0: f64,
    /// Largest forgetting factor `lambda0` (1/s, eq. 30).
    pub lambda0: f64,
    /// Consensus weight `eta` (the paper's `mu`, eq. 25).
    pub eta: f64,
    /// Initial estimate `a_hat(0)`; `(1, 1)` is the nominal model.
    pub a0: [f64; 2],
    /// Projection interval `[lo, hi]` for each component of `a_hat` (safety net only).
    pub bounds: [f64; 2],
}

impl Default for BgfParams {
    /// Paper values: `chi0 = 0.1`, `P0 = diag(0.01, 0.2)`, `R = I`, `lambda_f = 1e-4`,
    /// `k0 = 0.1`, `lambda0 = 10`, `eta = mu = 3`, `a_hat(0) = (1, 1)`, bounds `[0.01, 100]`.
    fn default() -> BgfParams {
        BgfParams {
            chi0: 0.1,
            p0: [0.01, 0.2],
            r: [1.0, 1.0],
            lambda_f: 1e-4,
            k0: 0.1,
            lambda0: 10.0,
            eta: 3.0,
            a0: [1.0, 1.0],
            bounds: [0.01, 100.0],
        }
    }
}

impl BgfParams {
    /// The `paper-tuned` set of the spec, under which the estimates converge:
    /// `R = 100 I`, `k0 = 1`, `P0 = 0.5 I`, `lambda_f = 10`; the rest as printed.
    pub fn tuned() -> BgfParams {
        BgfParams {
            r: [100.0, 100.0],
            k0: 1.0,
            p0: [0.5, 0.5],
            lambda_f: 10.0,
            ..BgfParams::default()
        }
    }
}

/// The spectral norm (largest singular value) of a 2x2 matrix.
pub fn spectral_norm(m: DMat2) -> f64 {
    let g = m.transpose() * m; // symmetric PSD
    let (a, b, d) = (g.x_axis.x, g.y_axis.x, g.y_axis.y);
    let half = 0.5 * (a + d);
    let rad = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (half + rad).max(0.0).sqrt()
}

/// Body velocities `(v_act, w_act)` (m/s, rad/s) measured from two poses `dt` apart.
pub fn measure_velocity(prev: Pose, now: Pose, dt: f64) -> DVec2 {
    let dphi = wrap_angle(now.phi - prev.phi);
    let mid = prev.phi + 0.5 * dphi;
    let along = (now.position() - prev.position()).dot(DVec2::from_angle(mid));
    let half = 0.5 * dphi;
    let sinc = if half.abs() < 1e-6 {
        1.0
    } else {
        half.sin() / half
    };
    DVec2::new(along / (dt * sinc.max(0.1)), dphi / dt)
}

/// One agent's BGF controller and its adaptive state.
#[derive(Clone, Debug, PartialEq)]
pub struct Bgf {
    shaping: Shaping,
    params: BgfParams,
    a_hat: DVec2,
    p: DMat2,
    p_inv: DMat2,
    w_filt: DVec2,
    y_filt: DVec2,
    prev_pose: Option<Pose>,
    lambda: f64,
}

impl Bgf {
    /// A fresh controller: `a_hat = a0`, `P = P0`, filters at rest.
    pub fn new(shaping: Shaping, params: BgfParams) -> Bgf {
        let p = DMat2::from_diagonal(DVec2::from(params.p0));
        Bgf {
            shaping,
            params,
            a_hat: DVec2::from(params.a0),
            p,
            p_inv: p.inverse(),
            w_filt: DVec2::ZERO,
            y_filt: DVec2::ZERO,
            prev_pose: None,
            lambda: 0.0,
        }
    }

    /// Replaces the current estimate (e.g. to start agents apart).
    pub fn with_estimate(mut self, a_hat: DVec2) -> Bgf {
        self.a_hat = a_hat;
        self
    }

    /// The gain matrix `P(t)`.
    pub fn gain(&self) -> DMat2 {
        self.p
    }

    /// The forgetting factor `lambda(t)` (1/s) used in the last step.
    pub fn forgetting(&self) -> f64 {
        self.lambda
    }

    /// The filtered regressor diagonal `W` (m/s, rad/s).
    pub fn filtered_regressor(&self) -> DVec2 {
        self.w_filt
    }

    /// The parameters.
    pub fn params(&self) -> &BgfParams {
        &self.params
    }

    fn filter(&mut self, obs: &Observation<'_>) {
        if let (Some(prev), Some(Command::Unicycle { u, w })) = (self.prev_pose, obs.applied) {
            let meas = measure_velocity(prev, obs.pose, obs.dt);
            let alpha = 1.0 - (-self.params.lambda_f * obs.dt).exp();
            if meas.is_finite() {
                self.w_filt += (meas - self.w_filt) * alpha;
                self.y_filt += (DVec2::new(u, w) - self.y_filt) * alpha;
            }
        }
        self.prev_pose = Some(obs.pose);
    }

    fn adapt(&mut self, obs: &Observation<'_>, p: &Polar, y: DVec2) {
        let BgfParams {
            chi0,
            r,
            eta,
            k0,
            lambda0,
            bounds,
            ..
        } = self.params;
        let dt = obs.dt;
        let (k_e, _) = self.shaping.rates(p.psi);
        let tan = p.psi.sin() / p.psi.cos().max(COS_FLOOR);
        let tracking = DVec2::new(k_e * (p.e * p.e - p.psi * tan), p.psi * y.y) * -chi0;
        // Linear part in a_hat: W^T R W a_hat + eta n a_hat; affine part: T - W^T R y - eta sum a_l.
        let r = DVec2::from(r);
        let wrw = DMat2::from_diagonal(self.w_filt * r * self.w_filt);
        let n = obs.neighbour_estimates.len() as f64;
        let sum_l: DVec2 = obs.neighbour_estimates.iter().copied().sum();
        let affine = tracking - self.w_filt * r * self.y_filt - sum_l * eta;
        let lin = wrw + DMat2::IDENTITY * (eta * n);
        // (I + dt P lin) a_new = a_old - dt P affine
        let m = DMat2::IDENTITY + self.p * lin * dt;
        let rhs = self.a_hat - self.p * affine * dt;
        if m.determinant().abs() > 1e-300 {
            let next = m.inverse() * rhs;
            if next.is_finite() {
                self.a_hat = next.clamp(DVec2::splat(bounds[0]), DVec2::splat(bounds[1]));
            }
        }
        // BGF gain update, eqs. (29)-(30).
        self.lambda = lambda0 * (1.0 - spectral_norm(self.p) / k0);
        let x = self.lambda * dt;
        let decay = (-x).exp();
        let phi = if x.abs() < 1e-12 {
            dt
        } else {
            (1.0 - decay) / self.lambda
        };
        let wtw = DMat2::from_diagonal(self.w_filt * self.w_filt);
        let p_inv = self.p_inv * decay + wtw * phi;
        let p_inv = 0.5 * (p_inv + p_inv.transpose());
        if p_inv.determinant() > 0.0 && p_inv.is_finite() {
            let p = p_inv.inverse();
            if p.is_finite() {
                self.p_inv = p_inv;
                self.p = 0.5 * (p + p.transpose());
            }
        }
    }
}

impl Controller for Bgf {
    fn name(&self) -> &'static str {
        "bgf"
    }

    fn command(&mut self, obs: &Observation<'_>) -> Command {
        self.filter(obs);
        let p = Polar::new(obs.pose, obs.target);
        let y = self.shaping.regressor(&p);
        let command = Command::Unicycle {
            u: p.direction * y.x * self.a_hat.x,
            w: y.y * self.a_hat.y,
        };
        self.adapt(obs, &p, y);
        command
    }

    fn estimate(&self) -> DVec2 {
        self.a_hat
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spectral_norm_of_diagonal_and_rotation() {
        assert!((spectral_norm(DMat2::from_diagonal(DVec2::new(0.3, -2.0))) - 2.0).abs() < 1e-12);
        assert!((spectral_norm(DMat2::from_angle(0.7)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn velocity_measurement_is_exact_on_an_arc() {
        let b = DVec2::new(0.7, 1.3);
        let p0 = Pose::new(1.0, 2.0, 0.4);
        let p1 = crate::agents::unicycle::step(p0, b, 2.0, 3.0, 0.01);
        let m = measure_velocity(p0, p1, 0.01);
        assert!((m.x - 1.4).abs() < 1e-8, "{m}");
        assert!((m.y - 3.9).abs() < 1e-8, "{m}");
    }

    #[test]
    fn gain_norm_approaches_k0_from_above() {
        // Paper values: ||P0|| = 0.2 > k0 = 0.1, so lambda < 0 and P must shrink to k0.
        let mut c = Bgf::new(Shaping::default(), BgfParams::default());
        let obs = Observation {
            t: 0.0,
            dt: 0.01,
            pose: Pose::new(0.0, 0.0, 0.0),
            target: DVec2::new(1.0, 0.0),
            applied: None,
            neighbour_estimates: &[],
        };
        let mut last = spectral_norm(c.gain());
        for _ in 0..2000 {
            c.command(&obs);
            let n = spectral_norm(c.gain());
            assert!(n <= last + 1e-15);
            last = n;
        }
        assert!((last - 0.1).abs() < 1e-3, "{last}");
    }
}
