//! `swarmcover plot DIR`: redraw a run's plots from its `metrics.csv`.

use crate::error::Result;
use crate::plots;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `swarmcover plot`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    swarmcover plot out\n  \
    swarmcover plot out --triggers 0,30,60,90\n\n\
    Writes DIR/plots/distance_errors.png, angular_errors.png, estimation_errors.png and\n\
    coverage_cost.png. Trigger times come from --triggers, else from DIR/summary.json.")]
pub struct PlotArgs {
    /// A run's output directory, holding metrics.csv.
    pub dir: PathBuf,
    /// Trigger times (s) to mark, comma-separated; default: those in DIR/summary.json.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub triggers: Option<Vec<f64>>,
}

/// Draws the plots and lists what was written on `out`. A summary.json that cannot be
/// read for the trigger times is one warning on `warn` (stderr), and the plots are drawn
/// without trigger lines.
pub fn run(args: &PlotArgs, out: &mut impl Write, warn: &mut dyn Write) -> Result<()> {
    let triggers = match &args.triggers {
        Some(t) => t.clone(),
        None => plots::read_triggers(&args.dir).unwrap_or_else(|e| {
            let _ = writeln!(
                warn,
                "swarmcover: warning: {e}; drawing without trigger lines"
            );
            Vec::new()
        }),
    };
    let report = plots::plot_dir(&args.dir, &triggers)?;
    let io = |e| crate::error::Error::Io {
        path: "stdout".into(),
        source: e,
    };
    for p in &report.written {
        writeln!(out, "wrote {}", p.display()).map_err(io)?;
    }
    for why in &report.skipped {
        writeln!(out, "skipped: {why}").map_err(io)?;
    }
    Ok(())
}
