//! `swarmcover sweep`: the flags of a sweep turned into a [`SweepDef`], then
//! [`crate::sim::sweep::run_sweep`] with one progress bar over every run's steps, Ctrl-C
//! stopping the runs in flight (a rerun runs what is missing). `--list`, `--only`/`--index`
//! and `--collect` are for schedulers (a Slurm array, GNU parallel).

use super::progress::{catch_signals, received};
use super::run::ScenarioArgs;
use crate::control::ControllerKind;
use crate::error::{Error, Result};
use crate::sim::outputs::RunOutcome;
use crate::sim::sweep::{
    self, BgfGains, Plan, Selection, SetList, SweepDef, SweepHooks, SweepOptions,
};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Arguments of `swarmcover sweep`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    swarmcover sweep --preset paper --controllers fl,bgf --seeds 0..15 --set gains=0.7,1.3 \\\n      \
      --set agents=5,20 --duration 20 --no-frames --out sweeps/a\n  \
    swarmcover sweep --preset paper --set controller.bgf.k0=0.5,1,2 --set 'agents.gains=[0.7,1.3],[1,1]' --out s\n  \
    swarmcover sweep --preset paper --controllers fl,bgf --bgf-gains printed,tuned \\\n      \
      --set b1=0.5,1,1.5 --set b2=0.5,1,1.5 --seeds 0..3 --no-frames --out sweeps/b\n  \
    swarmcover sweep ... --list            # one run id per line\n  \
    swarmcover sweep ... --index $SLURM_ARRAY_TASK_ID\n  \
    swarmcover sweep --collect sweeps/a    # rebuild sweeps/a/results.csv\n\n\
    Seeds: numbers and inclusive ranges (0..15 is 16 seeds). --set KEY=V1,V2,...: KEY is a dotted\n\
    path into the scenario TOML (controller.bgf.k0, density.ring.sigma2) or agents, gains, b1, b2, grid;\n\
    an array key takes a bare list as one value (gains=0.7,1.3), bracket several ([0.7,1.3],[1,1]).\n\
    Rerunning the same command runs only the runs not finished and rewrites results.csv.")]
pub struct SweepArgs {
    /// The base scenario and its overrides (`--out` is the sweep directory).
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Control laws, comma-separated (default: the scenario's).
    #[arg(long, value_delimiter = ',', value_enum)]
    pub controllers: Vec<ControllerKind>,
    /// BGF gain sets, comma-separated: each BGF run is made once per set (printed: the
    /// paper's gains, as in `--preset paper`; tuned: as in `--preset paper-tuned`); other
    /// laws run once.
    #[arg(long, value_delimiter = ',', value_enum)]
    pub bgf_gains: Vec<BgfGains>,
    /// Seeds: numbers and inclusive ranges, e.g. `0..15` or `1,4,9`.
    #[arg(long, allow_hyphen_values = true)]
    pub seeds: Option<String>,
    /// KEY=V1,V2,...: sweep a scenario key over these values (repeatable).
    #[arg(long = "set", value_name = "KEY=V1,V2,...")]
    pub sets: Vec<String>,
    /// Runs at a time [default: the number of cores].
    #[arg(long, default_value_t = 0, allow_hyphen_values = true)]
    pub jobs: usize,
    /// Print one run id per line and run nothing.
    #[arg(long, conflicts_with_all = ["only", "index"])]
    pub list: bool,
    /// Run only the run with this id (results.csv is not rewritten: use --collect).
    #[arg(long, conflicts_with = "index")]
    pub only: Option<String>,
    /// Run only the run at this index (0 = the first line of --list).
    #[arg(long, allow_hyphen_values = true)]
    pub index: Option<usize>,
    /// Rebuild DIR/results.csv from DIR's run directories and its sweep.toml; run nothing.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["list", "only", "index"])]
    pub collect: Option<PathBuf>,
}

impl SweepArgs {
    /// The sweep definition from the flags, every run validated ([`Plan::new`]).
    pub fn plan(&self) -> Result<Plan> {
        let base = self.scenario.load(None)?;
        let seeds = self
            .seeds
            .as_deref()
            .map(sweep::parse_seeds)
            .transpose()?
            .unwrap_or_default();
        let set = self
            .sets
            .iter()
            .map(|s| SetList::parse(s, &base))
            .collect::<Result<Vec<_>>>()?;
        Plan::new(SweepDef {
            controllers: self.controllers.clone(),
            bgf_gains: self.bgf_gains.clone(),
            seeds,
            set,
            base,
        })
    }
}

/// Runs the command, printing to `out`.
pub fn run(args: &SweepArgs, out: &mut dyn std::io::Write) -> Result<()> {
    let write = |out: &mut dyn std::io::Write, text: String| {
        out.write_all(text.as_bytes()).map_err(|e| Error::Io {
            path: "stdout".into(),
            source: e,
        })
    };
    if let Some(dir) = &args.collect {
        let plan = Plan::new(sweep::read_definition(dir)?)?;
        let c = sweep::collect(dir, &plan)?;
        return write(out, collected_line(dir, plan.runs.len(), &c));
    }
    let plan = args.plan()?;
    if args.list {
        let ids: String = plan.runs.iter().map(|r| format!("{}\n", r.id)).collect();
        return write(out, ids);
    }
    let dir = args.scenario.out_dir(&plan.def.base);
    let selection = match (&args.only, args.index) {
        (Some(id), _) => Selection::Only(id.clone()),
        (None, Some(k)) => Selection::Index(k),
        (None, None) => Selection::All,
    };
    let options = SweepOptions {
        backend: args.scenario.backend,
        frames: args.scenario.frames.settings(),
        video: args.scenario.frames.video,
        skip_plots: args.scenario.frames.no_plots,
        jobs: args.jobs,
        force: args.scenario.force,
    };
    let bar = SweepBar::new(!args.scenario.quiet);
    let report = sweep::run_sweep(&dir, &plan, &options, &selection, &bar)?;
    drop(bar);
    let done = report.ran.len() + report.skipped.len();
    if !report.interrupted.is_empty() || (received().is_some() && done < report.total) {
        let (signal, exit_code) = received().unwrap_or(("SIGINT", 130));
        let finished = match &report.collected {
            Some(c) => c.rows,
            None => done,
        };
        return Err(Error::SweepStopped {
            signal: signal.to_string(),
            dir: dir.display().to_string(),
            done: finished,
            total: report.total,
            exit_code,
        });
    }
    if let Some((id, e)) = report.failed.first() {
        return Err(Error::SweepFailed {
            count: report.failed.len(),
            total: report.total,
            first_id: id.clone(),
            first_error: e.clone(),
            dir: dir.display().to_string(),
        });
    }
    let mut text = format!(
        "sweep {}: ran {}, {} already finished\n",
        dir.display(),
        report.ran.len(),
        report.skipped.len()
    );
    match &report.collected {
        Some(c) => text.push_str(&collected_line(&dir, report.total, c)),
        None => text.push_str(&format!(
            "results.csv not rewritten for a single run: `swarmcover sweep --collect {}` once all are done\n",
            dir.display()
        )),
    }
    write(out, text)
}

fn collected_line(dir: &Path, total: usize, c: &sweep::Collected) -> String {
    let mut s = format!(
        "wrote {} ({} of {total} runs)\n",
        dir.join(sweep::RESULTS_FILE).display(),
        c.rows
    );
    if !c.missing.is_empty() {
        s.push_str(&format!("not finished: {}\n", c.missing.join(" ")));
    }
    s
}

/// One progress bar over the steps of every run (stderr, terminals only, not with
/// `--quiet`), and Ctrl-C / SIGTERM as the stop request.
struct SweepBar {
    bar: ProgressBar,
    runs: AtomicUsize,
    ended: AtomicUsize,
}

impl SweepBar {
    fn new(enabled: bool) -> SweepBar {
        catch_signals();
        let target = if enabled && std::io::stderr().is_terminal() {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        };
        let bar = ProgressBar::with_draw_target(Some(0), target);
        bar.set_style(
            ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} steps, ETA {eta}")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        SweepBar {
            bar,
            runs: AtomicUsize::new(0),
            ended: AtomicUsize::new(0),
        }
    }
}

impl SweepHooks for SweepBar {
    fn planned(&self, runs: usize, steps: u64) {
        self.runs.store(runs, Ordering::SeqCst);
        self.bar.set_length(steps);
        self.bar.set_message(format!("sweep: 0/{runs} runs"));
    }

    fn advanced(&self, steps: u64) {
        self.bar.inc(steps);
    }

    fn run_ended(&self, id: &str, result: &Result<RunOutcome>) {
        let n = self.ended.fetch_add(1, Ordering::SeqCst) + 1;
        let runs = self.runs.load(Ordering::SeqCst);
        self.bar.set_message(format!("sweep: {n}/{runs} runs"));
        if let Err(e) = result {
            self.bar
                .println(format!("swarmcover: run {id} failed: {e}"));
        }
    }

    fn stop_requested(&self) -> bool {
        received().is_some()
    }
}

impl Drop for SweepBar {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
