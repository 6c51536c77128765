//! `swarmcover compare`: the same scenario under several controllers, one table.
//!
//! Each run writes into `DIR/<controller>/` exactly what `swarmcover run` writes.

use super::run::{prepare_dir, run_into, table, RunOutputs, ScenarioArgs};
use crate::control::ControllerKind;
use crate::error::{Error, Result};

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
    // Refuse before running anything if any run's directory holds another run.
    for kind in &args.controllers {
        prepare_dir(&dir.join(kind.name()), args.scenario.force)?;
    }
    let overlay = dir.join("plots").join("compare_distance_errors.png");
    if overlay.exists() && !args.scenario.force {
        return Err(Error::OutputExists {
            dir: dir.display().to_string(),
            found: "plots/compare_distance_errors.png".into(),
        });
    }
    let mut names = Vec::new();
    let mut summaries = Vec::new();
    let mut notes = Vec::new();
    for &kind in &args.controllers {
        let s = args.scenario.load(Some(kind))?;
        let sub = dir.join(kind.name());
        let title = format!("{} / {}", s.name, kind.name());
        let outputs = RunOutputs::from_args(&args.scenario, s.dt, title);
        summaries.push(run_into(
            s,
            args.scenario.backend,
            &sub,
            &outputs,
            &mut notes,
        )?);
        names.push(kind.name().to_string());
    }
    let dirs: Vec<std::path::PathBuf> = names.iter().map(|n| dir.join(n)).collect();
    let runs: Vec<(&str, &std::path::Path)> = names
        .iter()
        .map(String::as_str)
        .zip(dirs.iter().map(|d| d.as_path()))
        .collect();
    let triggers: Vec<f64> = summaries[0].triggers.iter().map(|w| w.at).collect();
    crate::plots::plot_compare(&runs, &triggers, &overlay)?;
    notes.push(format!("wrote {}", overlay.display()));
    let text = format!(
        "{} on {} (runs under {}/<controller>/)\n{}{}",
        base.name,
        summaries[0].adapter,
        dir.display(),
        table(&names, &summaries),
        notes.iter().map(|n| format!("{n}\n")).collect::<String>(),
    );
    out.write_all(text.as_bytes()).map_err(|e| Error::Io {
        path: "stdout".into(),
        source: e,
    })
}
