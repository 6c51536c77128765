//! The run summary (`summary.json`) and the observer that accumulates it.
//!
//! Per trigger window `[t_i, t_{i+1})` (the last one ends with the run): two settling times
//! and the integral of `sum_k e_k^2 dt` (m^2 s, left Riemann sum over steps).
//!
//! - `settling_time`, our rule: the time after `t_i` from which `max_k e_k < 0.1 m` holds at
//!   every step until the window ends (`None` when it never does). It asks that the swarm
//!   stays settled for the rest of the window, so a late excursion resets it.
//! - `settling_time_hold`, the stricter textbook rule the paper's figures suggest: the first
//!   time after `t_i` from which `max_k e_k < 0.1 m` holds for [`SETTLE_HOLD`] (2 s) in a row
//!   (`None` when no such stretch starts and completes inside the window). It is never later
//!   than `settling_time` when that stretch fits before the window's end.
//!
//! Overall: the same integral, the final max `|a_hat - a|` and consensus error, the largest
//! applied |u| and |w|, the number of forward/backward reversals, wall time and steps per
//! second; whether the run was interrupted and the simulated time it reached. [`table`]
//! prints summaries side by side.

use super::{Observer, StepView};
use crate::agents::Command;
use crate::error::Result;
use crate::scenario::Scenario;

/// Forward commands smaller than this (m/s) are ignored when counting reversals (an agent
/// resting on its target flips direction harmlessly).
pub const REVERSAL_MIN_SPEED: f64 = 1e-3;

/// Distance (m) below which every agent must stay for a window to count as settled.
pub const SETTLE_THRESHOLD: f64 = 0.1;

/// How long (s) the errors must stay below [`SETTLE_THRESHOLD`] for
/// [`TriggerSummary::settling_time_hold`].
pub const SETTLE_HOLD: f64 = 2.0;

/// Figures of one trigger window.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TriggerSummary {
    /// Window start (s), the trigger instant.
    pub at: f64,
    /// Window end (s).
    pub until: f64,
    /// Seconds after `at` from which `max_k e_k < 0.1 m` until `until`; `None` if never.
    pub settling_time: Option<f64>,
    /// Seconds after `at` of the first step from which `max_k e_k < 0.1 m` holds for
    /// [`SETTLE_HOLD`] seconds in a row inside the window; `None` if never.
    #[serde(default)]
    pub settling_time_hold: Option<f64>,
    /// Integral of `sum_k e_k^2 dt` over the window (m^2 s).
    pub integral_e2: f64,
}

/// What `summary.json` holds.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    /// The scenario as run (after overrides).
    pub scenario: Scenario,
    /// The control law.
    pub controller: String,
    /// The adapter the numerics ran on ([`crate::Engine::backend_name`]).
    pub adapter: String,
    /// Steps run.
    pub steps: u64,
    /// Whether the run was stopped before its end (Ctrl-C, SIGTERM); the figures then cover
    /// the part that ran, up to `time_reached`.
    #[serde(default)]
    pub interrupted: bool,
    /// Simulated time reached (s): the steps run times `dt`, the duration for a whole run.
    #[serde(default)]
    pub time_reached: f64,
    /// One entry per trigger window.
    pub triggers: Vec<TriggerSummary>,
    /// Integral of `sum_k e_k^2 dt` over the whole run (m^2 s).
    pub integral_e2: f64,
    /// `max_k |a_hat_k - a_k|` at the last step.
    pub final_max_aerr: f64,
    /// Sum over neighbour pairs of `|a_hat_k - a_hat_l|` at the last step.
    pub final_consensus_error: f64,
    /// `max_k e_k` at the last step (m).
    pub final_max_e: f64,
    /// Largest applied |u| (m/s) over the run (|v| for holonomic agents).
    pub max_abs_u: f64,
    /// Largest applied |w| (rad/s) over the run.
    pub max_abs_w: f64,
    /// Sign changes of the applied forward command (ignoring |u| below
    /// [`REVERSAL_MIN_SPEED`]), summed over agents.
    pub reversals: u64,
    /// Wall-clock time of the run (s).
    pub wall_time_s: f64,
    /// Steps per wall-clock second.
    pub steps_per_second: f64,
}

/// Accumulates a [`Summary`] step by step.
pub struct Accumulator {
    windows: Vec<TriggerSummary>,
    settling: Vec<Settling>,
    current: usize,
    integral: f64,
    last_aerr: f64,
    last_consensus: f64,
    last_max_e: f64,
    max_u: f64,
    max_w: f64,
    last_sign: Vec<f64>,
    reversals: u64,
}

impl Accumulator {
    /// An empty accumulator with the trigger windows of `scenario`.
    pub fn new(scenario: &Scenario) -> Accumulator {
        let starts = scenario.trigger_times();
        let windows: Vec<TriggerSummary> = starts
            .iter()
            .enumerate()
            .map(|(i, &at)| TriggerSummary {
                at,
                until: starts.get(i + 1).copied().unwrap_or(scenario.duration),
                settling_time: None,
                settling_time_hold: None,
                integral_e2: 0.0,
            })
            .collect();
        Accumulator {
            settling: vec![Settling::default(); windows.len()],
            windows,
            current: 0,
            integral: 0.0,
            last_aerr: 0.0,
            last_consensus: 0.0,
            last_max_e: 0.0,
            max_u: 0.0,
            max_w: 0.0,
            last_sign: vec![0.0; scenario.agents.count],
            reversals: 0,
        }
    }

    /// The summary after the last step.
    pub fn finish(self, scenario: &Scenario, adapter: String, steps: u64, wall: f64) -> Summary {
        let windows = self
            .windows
            .into_iter()
            .zip(self.settling)
            .map(|(w, s)| TriggerSummary {
                settling_time: s.settled.map(|t| t - w.at),
                settling_time_hold: s.held.map(|t| t - w.at),
                ..w
            })
            .collect();
        Summary {
            scenario: scenario.clone(),
            controller: scenario.controller.kind.name().to_string(),
            adapter,
            steps,
            interrupted: false,
            time_reached: steps as f64 * scenario.dt,
            triggers: windows,
            integral_e2: self.integral,
            final_max_aerr: self.last_aerr,
            final_consensus_error: self.last_consensus,
            final_max_e: self.last_max_e,
            max_abs_u: self.max_u,
            max_abs_w: self.max_w,
            reversals: self.reversals,
            wall_time_s: wall,
            steps_per_second: if wall > 0.0 { steps as f64 / wall } else { 0.0 },
        }
    }
}

/// The two settling rules of one window, fed one step at a time.
#[derive(Clone, Copy, Debug, Default)]
struct Settling {
    /// Start of the current stretch of steps with `max_e < SETTLE_THRESHOLD` (`None` after a
    /// step at or above it): at the window's end, the `settling_time` instant.
    settled: Option<f64>,
    /// The first stretch start that lasted [`SETTLE_HOLD`].
    held: Option<f64>,
}

impl Settling {
    fn update(&mut self, t: f64, dt: f64, max_e: f64) {
        if max_e >= SETTLE_THRESHOLD {
            self.settled = None;
            return;
        }
        let start = *self.settled.get_or_insert(t);
        // Steps start..t cover [start, t + dt); the tolerance absorbs accumulated rounding
        // of t.
        if self.held.is_none() && t + dt - start >= SETTLE_HOLD - 1e-6 * dt {
            self.held = Some(start);
        }
    }
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "never".to_string(), |t| format!("{t:.2}"))
}

/// The figures of a summary as (label, value) rows, for the printed tables.
pub fn rows(s: &Summary) -> Vec<(String, String)> {
    let mut r = vec![(
        "integral sum e^2 dt (m^2 s)".to_string(),
        format!("{:.3}", s.integral_e2),
    )];
    for w in &s.triggers {
        r.push((
            format!("  trigger {:>5.1} s: integral", w.at),
            format!("{:.3}", w.integral_e2),
        ));
        r.push((
            format!("  trigger {:>5.1} s: settling (s)", w.at),
            fmt_opt(w.settling_time),
        ));
    }
    r.extend([
        (
            "final max |a_hat - a|".to_string(),
            format!("{:.4}", s.final_max_aerr),
        ),
        (
            "final consensus error".to_string(),
            format!("{:.4}", s.final_consensus_error),
        ),
        (
            "final max e (m)".to_string(),
            format!("{:.4}", s.final_max_e),
        ),
        ("max |u| (m/s)".to_string(), format!("{:.3}", s.max_abs_u)),
        ("max |w| (rad/s)".to_string(), format!("{:.3}", s.max_abs_w)),
        ("reversals".to_string(), s.reversals.to_string()),
        ("wall time (s)".to_string(), format!("{:.2}", s.wall_time_s)),
        ("steps/s".to_string(), format!("{:.0}", s.steps_per_second)),
    ]);
    r
}

/// Formats summaries side by side: one column per summary, headed by `names`.
pub fn table(names: &[String], summaries: &[Summary]) -> String {
    let columns: Vec<Vec<(String, String)>> = summaries.iter().map(rows).collect();
    let labels: Vec<&String> = columns
        .first()
        .map(|c| c.iter().map(|(l, _)| l).collect())
        .unwrap_or_default();
    let lw = labels.iter().map(|l| l.len()).max().unwrap_or(0).max(6);
    let mut out = format!("{:<lw$}", "metric");
    for n in names {
        out.push_str(&format!("  {n:>12}"));
    }
    out.push('\n');
    for (i, l) in labels.iter().enumerate() {
        out.push_str(&format!("{l:<lw$}"));
        for c in &columns {
            let v = c.get(i).map_or("", |(_, v)| v.as_str());
            out.push_str(&format!("  {v:>12}"));
        }
        out.push('\n');
    }
    out
}

impl Observer for Accumulator {
    fn observe(&mut self, v: &StepView<'_>) -> Result<()> {
        let sum_e2: f64 = v.errors.iter().map(|p| p.e * p.e).sum();
        let max_e = v.errors.iter().map(|p| p.e).fold(0.0, f64::max);
        self.integral += sum_e2 * v.dt;
        // Small tolerance so that a time exactly on a trigger lands in its window.
        while self.current + 1 < self.windows.len()
            && v.t >= self.windows[self.current + 1].at - 1e-9 * v.dt
        {
            self.current += 1;
        }
        if v.t >= self.windows[0].at - 1e-9 * v.dt {
            let i = self.current;
            self.windows[i].integral_e2 += sum_e2 * v.dt;
            self.settling[i].update(v.t, v.dt, max_e);
        }
        self.last_max_e = max_e;
        self.last_consensus = v.consensus_error;
        self.last_aerr = v
            .estimates
            .iter()
            .zip(v.truth)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max);
        for (k, c) in v.commands.iter().enumerate() {
            let (u, w) = match *c {
                Command::Unicycle { u, w } => (u, w),
                Command::Velocity(d) => (d.length(), 0.0),
            };
            self.max_u = self.max_u.max(u.abs());
            self.max_w = self.max_w.max(w.abs());
            if u.abs() > REVERSAL_MIN_SPEED {
                let s = u.signum();
                if self.last_sign[k] != 0.0 && s != self.last_sign[k] {
                    self.reversals += 1;
                }
                self.last_sign[k] = s;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds `max_e(t)` at steps of `dt` from 0 to `until`.
    fn settle(dt: f64, until: f64, max_e: impl Fn(f64) -> f64) -> Settling {
        let mut s = Settling::default();
        let steps = (until / dt).round() as u64;
        for n in 0..steps {
            let t = n as f64 * dt;
            s.update(t, dt, max_e(t));
        }
        s
    }

    #[test]
    fn both_rules_agree_on_a_monotone_decay() {
        // Below 0.1 m from t = 3 s on.
        let s = settle(0.01, 30.0, |t| if t < 3.0 { 1.0 } else { 0.05 });
        assert!((s.settled.unwrap() - 3.0).abs() < 1e-9);
        assert!((s.held.unwrap() - 3.0).abs() < 1e-9);
    }

    #[test]
    fn a_late_excursion_resets_our_rule_but_not_the_hold_rule() {
        // Settled from 3 s, out again over [10, 11) s, settled from 11 s.
        let s = settle(0.01, 30.0, |t| {
            if t < 3.0 || (10.0..11.0).contains(&t) {
                1.0
            } else {
                0.0
            }
        });
        assert!((s.settled.unwrap() - 11.0).abs() < 1e-9);
        assert!((s.held.unwrap() - 3.0).abs() < 1e-9);
    }

    #[test]
    fn a_dip_shorter_than_the_hold_does_not_count() {
        // Below 0.1 m over [3, 4.5) only, then from 20 s on.
        let s = settle(0.01, 30.0, |t| {
            if (3.0..4.5).contains(&t) || t >= 20.0 {
                0.0
            } else {
                1.0
            }
        });
        assert!((s.held.unwrap() - 20.0).abs() < 1e-9);
        // A final stretch shorter than the hold: our rule settles, the hold rule does not.
        let s = settle(0.01, 30.0, |t| if t >= 29.0 { 0.0 } else { 1.0 });
        assert!((s.settled.unwrap() - 29.0).abs() < 1e-9);
        assert!(s.held.is_none());
    }
}
