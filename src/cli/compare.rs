//! `swarmcover compare`: the same scenario under several controllers, one table.
//!
//! Each run writes into `DIR/<controller>/` exactly what `swarmcover run` writes, through
//! [`crate::sim::outputs`]; `DIR` itself gets the overlay `plots/compare_distance_errors.png`.
//! Every directory is locked and checked before any run starts.

use super::progress::{stopped, CliHooks};
use super::run::ScenarioArgs;
use crate::atomic_file::io_error;
use crate::control::ControllerKind;
use crate::error::{Error, Result};
use crate::sim::outputs::{self, RunDir, RunState};
use crate::sim::summary::table;
use std::path::{Path, PathBuf};

/// The overlay figure, relative to the comparison's directory.
pub const OVERLAY: &str = "plots/compare_distance_errors.png";

/// Arguments of `swarmcover compare`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example:\n  \
    swarmcover compare --controllers fl,bgf --preset paper-tuned --gains 0.7,1.3 --backend cpu")]
pub struct CompareArgs {
    /// Control laws to compare, comma separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "fl,bgf")]
    pub controllers: Vec<ControllerKind>,
    /// Scenario and overrides (shared by every run).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
}

/// Runs every controller and prints the side-by-side table to `out`.
pub fn run(args: &CompareArgs, out: &mut dyn std::io::Write) -> Result<()> {
    if args.controllers.is_empty() {
        return Err(Error::Input("--controllers: give at least one".into()));
    }
    let base = args.scenario.load(None)?;
    let dir = args.scenario.out_dir(&base);
    let force = args.scenario.force;
    // Lock and check every directory before running anything.
    let mut top = RunDir::prepare_shared(&dir, force, &[OVERLAY])?;
    let mut runs = Vec::new();
    for &kind in &args.controllers {
        runs.push((kind, RunDir::prepare(&dir.join(kind.name()), force)?));
    }
    let options = args.scenario.run_options();
    let mut names = Vec::new();
    let mut summaries = Vec::new();
    let mut notes = Vec::new();
    for (kind, run_dir) in runs {
        let s = args.scenario.load(Some(kind))?;
        let mut hooks = CliHooks::new(
            &format!("{} / {}", s.name, kind.name()),
            !args.scenario.quiet,
        );
        let outcome = outputs::run_in(run_dir, s, &options, &mut hooks)?;
        if let Some(e) = stopped(&outcome.summary, &outcome.dir) {
            return Err(e);
        }
        notes.extend(outcome.notes);
        summaries.push(outcome.summary);
        names.push(kind.name().to_string());
    }
    let overlay = dir.join(OVERLAY);
    draw_overlay(&mut top, &dir, &names, &summaries, &overlay)?;
    notes.push(format!("wrote {}", overlay.display()));
    let text = format!(
        "{} on {} (runs under {}/<controller>/)\n{}{}",
        base.name,
        summaries[0].adapter,
        dir.display(),
        table(&names, &summaries),
        notes.iter().map(|n| format!("{n}\n")).collect::<String>(),
    );
    out.write_all(text.as_bytes())
        .map_err(io_error(Path::new("stdout")))
}

/// Draws the overlay of the runs `names` under `dir` and records it in `top`'s manifest.
fn draw_overlay(
    top: &mut RunDir,
    dir: &Path,
    names: &[String],
    summaries: &[crate::sim::summary::Summary],
    overlay: &Path,
) -> Result<()> {
    top.manifest_mut().add_dir("plots");
    top.manifest_mut().add_file(OVERLAY);
    top.save(RunState::Running)?;
    let dirs: Vec<PathBuf> = names.iter().map(|n| dir.join(n)).collect();
    let runs: Vec<(&str, &Path)> = names
        .iter()
        .map(String::as_str)
        .zip(dirs.iter().map(PathBuf::as_path))
        .collect();
    let triggers: Vec<f64> = summaries[0].triggers.iter().map(|w| w.at).collect();
    let drawn = crate::plots::plot_compare(&runs, &triggers, overlay);
    top.save(if drawn.is_ok() {
        RunState::Complete
    } else {
        RunState::Failed
    })?;
    drawn
}
