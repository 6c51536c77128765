//! `swarmcover plot DIR`: redraw a run's plots from its `metrics.csv`, or, on a sweep
//! directory, draw the robustness heat maps from its `results.csv`
//! ([`crate::plots::robustness`]) and print their tables as Markdown.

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
    coverage_cost.png. Trigger times come from --triggers, else from DIR/summary.json.\n\n\
    On a sweep directory (results.csv, sweep.toml) of FL and BGF runs over b1 x b2\n\
    (`sweep --controllers fl,bgf --set b1=... --set b2=...`): writes DIR/robustness.csv\n\
    (BGF/FL ISE ratio per gain set and grid point, median over seeds), DIR/fl_chatter.csv,\n\
    DIR/plots/robustness-<set>.png and robustness-fl-chatter.png, and prints the tables.")]
pub struct PlotArgs {
    /// A run's output directory (metrics.csv), or a sweep directory (results.csv).
    pub dir: PathBuf,
    /// Trigger times (s) to mark, comma-separated; default: those in DIR/summary.json.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub triggers: Option<Vec<f64>>,
}

/// Draws the plots and lists what was written on `out`. A summary.json that cannot be
/// read for the trigger times is one warning on `warn` (stderr), and the plots are drawn
/// without trigger lines.
pub fn run(args: &PlotArgs, out: &mut impl Write, warn: &mut dyn Write) -> Result<()> {
    let io = |e| crate::error::Error::Io {
        path: "stdout".into(),
        source: e,
    };
    if plots::robustness::is_sweep_dir(&args.dir) {
        if args.triggers.is_some() {
            return Err(crate::error::Error::Input(format!(
                "{}: --triggers is for a run's plots; this is a sweep directory",
                args.dir.display()
            )));
        }
        let done = plots::robustness::plot_sweep(&args.dir)?;
        for p in &done.written {
            writeln!(out, "wrote {}", p.display()).map_err(io)?;
        }
        return write!(out, "\n{}", done.study.markdown()).map_err(io);
    }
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
    for p in &report.written {
        writeln!(out, "wrote {}", p.display()).map_err(io)?;
    }
    for why in &report.skipped {
        writeln!(out, "skipped: {why}").map_err(io)?;
    }
    Ok(())
}
