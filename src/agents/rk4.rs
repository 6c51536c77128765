//! The fixed-step classical Runge-Kutta integrator (RK4).
//!
//! Input: a state, a right-hand side `f(state) -> derivative` that is autonomous over the
//! step (the agents hold their commands constant over a step), and the step `dt` (s).
//! Output: the state after `dt`. Fourth-order accurate; exact for linear right-hand sides
//! up to their fourth Taylor term.

/// A state the integrator can combine: `self + k * d`.
pub trait State: Copy {
    /// `self + k * d`.
    fn axpy(self, k: f64, d: Self) -> Self;
}

impl State for [f64; 3] {
    fn axpy(self, k: f64, d: Self) -> Self {
        [self[0] + k * d[0], self[1] + k * d[1], self[2] + k * d[2]]
    }
}

/// One RK4 step of `x' = f(x)` of length `dt`.
pub fn step<S: State>(x: S, dt: f64, f: impl Fn(S) -> S) -> S {
    let k1 = f(x);
    let k2 = f(x.axpy(0.5 * dt, k1));
    let k3 = f(x.axpy(0.5 * dt, k2));
    let k4 = f(x.axpy(dt, k3));
    x.axpy(dt / 6.0, k1)
        .axpy(dt / 3.0, k2)
        .axpy(dt / 3.0, k3)
        .axpy(dt / 6.0, k4)
}

#[cfg(test)]
mod tests {
    #[test]
    fn rk4_is_fourth_order_on_exponential_decay() {
        // x' = -x, one step of 0.1: error of RK4 is about dt^5 / 120.
        let x = super::step([1.0, 0.0, 0.0], 0.1, |s: [f64; 3]| [-s[0], 0.0, 0.0]);
        assert!((x[0] - (-0.1f64).exp()).abs() < 1e-7);
    }
}
