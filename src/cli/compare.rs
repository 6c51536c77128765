//! `swarmcover compare`: the same scenario under several controllers, one table.
//!
//! Each run writes into `DIR/<controller>/` exactly what `swarmcover run` writes.

use super::run::{run_into, table, ScenarioArgs};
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
    let mut names = Vec::new();
    let mut summaries = Vec::new();
    for &kind in &args.controllers {
        let s = args.scenario.load(Some(kind))?;
        let sub = dir.join(kind.name());
        summaries.push(run_into(s, args.scenario.backend, &sub, &mut [])?);
        names.push(kind.name().to_string());
    }
    let text = format!(
        "{} on {} (runs under {}/<controller>/)\n{}",
        base.name,
        summaries[0].adapter,
        dir.display(),
        table(&names, &summaries)
    );
    out.write_all(text.as_bytes()).map_err(|e| Error::Io {
        path: "stdout".into(),
        source: e,
    })
}
