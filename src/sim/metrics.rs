//! `metrics.csv`: one row per recorded step.
//!
//! Columns: `t` (s), `J` (the locational cost, eq. 5), `mass_total`, `consensus_error`
//! (sum over neighbour pairs of `|a_hat_k - a_hat_l|`), then for each agent `k` in order:
//! `e_k` (m), `psi_k` (rad, driving frame), `u_k` (m/s), `w_k` (rad/s) (the applied
//! commands; a holonomic agent reports `u = |v|`, `w = 0`), `ahat1_k`, `ahat2_k`, `aerr_k`
//! (`|a_hat_k - a_k|`), `x_k`, `y_k` (m), `phi_k` (rad).

use super::{Observer, StepView};
use crate::agents::Command;
use crate::error::{Error, Result};
use std::fmt::Write as _;
use std::io::Write;

/// Per-agent column stems, in order.
pub const AGENT_COLUMNS: [&str; 10] = [
    "e", "psi", "u", "w", "ahat1", "ahat2", "aerr", "x", "y", "phi",
];

/// The header line (without newline) for `n` agents.
pub fn header(n: usize) -> String {
    let mut h = String::from("t,J,mass_total,consensus_error");
    for k in 0..n {
        for c in AGENT_COLUMNS {
            let _ = write!(h, ",{c}_{k}");
        }
    }
    h
}

/// An observer writing one CSV row every `every` steps to `out`.
pub struct CsvRecorder<W: Write> {
    out: W,
    every: u64,
    wrote_header: bool,
    name: String,
    line: String,
}

impl<W: Write> CsvRecorder<W> {
    /// A recorder writing to `out` (named `name` in errors), every `every` >= 1 steps.
    pub fn new(out: W, every: u64, name: &str) -> CsvRecorder<W> {
        CsvRecorder {
            out,
            every: every.max(1),
            wrote_header: false,
            name: name.to_string(),
            line: String::new(),
        }
    }

    /// The writer back.
    pub fn into_inner(self) -> W {
        self.out
    }

    fn io(&self, e: std::io::Error) -> Error {
        Error::Io {
            path: self.name.clone(),
            source: e,
        }
    }
}

impl<W: Write> Observer for CsvRecorder<W> {
    fn observe(&mut self, v: &StepView<'_>) -> Result<()> {
        if !v.step.is_multiple_of(self.every) {
            return Ok(());
        }
        let line = &mut self.line;
        line.clear();
        if !self.wrote_header {
            line.push_str(&header(v.poses.len()));
            line.push('\n');
            self.wrote_header = true;
        }
        let _ = write!(
            line,
            "{},{},{},{}",
            v.t, v.stats.total_cost, v.stats.total_mass, v.consensus_error
        );
        for k in 0..v.poses.len() {
            let (u, w) = match v.commands[k] {
                Command::Unicycle { u, w } => (u, w),
                Command::Velocity(d) => (d.length(), 0.0),
            };
            let a = v.estimates[k];
            let p = v.poses[k];
            let _ = write!(
                line,
                ",{},{},{},{},{},{},{},{},{},{}",
                v.errors[k].e,
                v.errors[k].psi,
                u,
                w,
                a.x,
                a.y,
                (a - v.truth[k]).length(),
                p.x,
                p.y,
                p.phi
            );
        }
        line.push('\n');
        let r = self.out.write_all(self.line.as_bytes());
        r.map_err(|e| self.io(e))
    }

    fn finish(&mut self) -> Result<()> {
        let r = self.out.flush();
        r.map_err(|e| self.io(e))
    }
}
