//! `DIR/results.csv`: one row per finished run, its parameters and its summary figures.
//!
//! Input: a [`Plan`] and the run directories under `DIR/runs/`. A run counts once its
//! manifest says `complete` ([`is_complete`]); its row is read from its `summary.json`, so
//! the table is always rebuilt from what is on disk (`sweep --collect`). Columns: `id`, the
//! plan's parameter columns, `integral_e2`, per trigger window `i` `ise_w{i}`,
//! `settling_w{i}` and `settling_hold_w{i}` (empty when never settled, or when a run has
//! fewer windows), then `final_max_aerr`, `final_consensus_error`, `final_max_e`,
//! `max_abs_u`, `max_abs_w`, `reversals`, `steps`, `wall_time_s`, `adapter`. Numbers are
//! written in Rust's shortest round-trip form, so a cell parses back to the `summary.json`
//! value exactly. The file is written atomically. A `results.parquet` beside it (the
//! Python `sc.sweep` writes one from the CSV after each sweep) is removed whenever the CSV
//! is rewritten here, so that it never describes another table.

use super::plan::Plan;
use crate::atomic_file::{io_error, write_atomic};
use crate::error::{Error, Result};
use crate::sim::outputs::{Manifest, RunState};
use crate::sim::summary::Summary;
use std::path::{Path, PathBuf};

/// Name of the table inside a sweep directory.
pub const RESULTS_FILE: &str = "results.csv";

/// The Parquet copy of the table that the Python package writes (see the module docs).
pub const PARQUET_FILE: &str = "results.parquet";

/// The folder of run `id` in sweep directory `dir`.
pub fn run_dir(dir: &Path, id: &str) -> PathBuf {
    dir.join("runs").join(id)
}

/// Whether the run in `run_dir` finished whole (its manifest says `complete`).
pub fn is_complete(run_dir: &Path) -> Result<bool> {
    Ok(Manifest::read(run_dir)?.is_some_and(|m| m.state == RunState::Complete))
}

/// What [`collect`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct Collected {
    /// Rows written (finished runs).
    pub rows: usize,
    /// Ids of the runs not finished (no row).
    pub missing: Vec<String>,
}

/// Rebuilds `dir/results.csv` from the finished runs of `plan`.
pub fn collect(dir: &Path, plan: &Plan) -> Result<Collected> {
    let mut done = Vec::new();
    let mut missing = Vec::new();
    for run in &plan.runs {
        let rd = run_dir(dir, &run.id);
        if is_complete(&rd)? {
            done.push((run, read_summary(&rd)?));
        } else {
            missing.push(run.id.clone());
        }
    }
    let windows = done
        .iter()
        .map(|(_, s)| s.triggers.len())
        .max()
        .unwrap_or(0);
    let mut header = vec!["id".to_string()];
    header.extend(plan.columns.iter().cloned());
    header.push("integral_e2".into());
    for i in 0..windows {
        header.extend([
            format!("ise_w{i}"),
            format!("settling_w{i}"),
            format!("settling_hold_w{i}"),
        ]);
    }
    header.extend(
        [
            "final_max_aerr",
            "final_consensus_error",
            "final_max_e",
            "max_abs_u",
            "max_abs_w",
            "reversals",
            "steps",
            "wall_time_s",
            "adapter",
        ]
        .map(String::from),
    );
    let mut text = csv_line(&header);
    for (run, s) in &done {
        let mut row = vec![run.id.clone()];
        row.extend(run.params.iter().cloned());
        row.push(s.integral_e2.to_string());
        for i in 0..windows {
            let w = s.triggers.get(i);
            let opt = |v: Option<f64>| v.map_or_else(String::new, |x| x.to_string());
            row.push(opt(w.map(|w| w.integral_e2)));
            row.push(opt(w.and_then(|w| w.settling_time)));
            row.push(opt(w.and_then(|w| w.settling_time_hold)));
        }
        row.extend([
            s.final_max_aerr.to_string(),
            s.final_consensus_error.to_string(),
            s.final_max_e.to_string(),
            s.max_abs_u.to_string(),
            s.max_abs_w.to_string(),
            s.reversals.to_string(),
            s.steps.to_string(),
            s.wall_time_s.to_string(),
            s.adapter.clone(),
        ]);
        text.push_str(&csv_line(&row));
    }
    let parquet = dir.join(PARQUET_FILE);
    if parquet.is_file() {
        std::fs::remove_file(&parquet).map_err(io_error(&parquet))?;
    }
    write_atomic(&dir.join(RESULTS_FILE), text.as_bytes())?;
    Ok(Collected {
        rows: done.len(),
        missing,
    })
}

/// A finished run's `summary.json`.
pub fn read_summary(run_dir: &Path) -> Result<Summary> {
    let path = run_dir.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::Input(format!("{}: not a run summary: {e}", path.display())))
}

/// One CSV line (RFC 4180 quoting where a field needs it).
fn csv_line(fields: &[String]) -> String {
    let quoted: Vec<String> = fields
        .iter()
        .map(|f| {
            if f.contains([',', '"', '\n', '\r']) {
                format!("\"{}\"", f.replace('"', "\"\""))
            } else {
                f.clone()
            }
        })
        .collect();
    quoted.join(",") + "\n"
}

#[cfg(test)]
mod tests {
    use super::csv_line;

    #[test]
    fn fields_with_commas_or_quotes_are_quoted() {
        let f = ["a", "[0.7, 1.3]", "say \"hi\""].map(String::from);
        assert_eq!(csv_line(&f), "a,\"[0.7, 1.3]\",\"say \"\"hi\"\"\"\n");
    }
}
