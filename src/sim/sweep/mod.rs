//! Sweeps: many runs of one scenario over lists of controllers, seeds and scenario keys.
//!
//! Input: a [`SweepDef`] (see [`plan`]; keys through [`set`]), [`SweepOptions`] (backend,
//! frames, jobs, force), a [`Selection`] (all runs, or one for a scheduler's array task) and
//! [`SweepHooks`] (one progress report for the whole sweep, and a stop request).
//!
//! Output, in the sweep directory `DIR`:
//! - `DIR/sweep.toml`: the definition; a later sweep into `DIR` with another definition is
//!   refused ([`Error::Input`]) unless `force`, which reruns every run;
//! - `DIR/runs/<id>/`: one ordinary run directory per run, written by
//!   [`crate::sim::outputs::run`];
//! - `DIR/results.csv` ([`table`]): rebuilt after a sweep of all runs (not after a single
//!   `--only`/`--index` run, since array tasks finish in any order: `--collect` then).
//!
//! Invariants: every run's scenario is built and validated before any run starts; a run is
//! done once its manifest says `complete`, and a rerun runs only the runs not done (an
//! interrupted, failed or killed one is rerun from the start, replacing what it recorded);
//! `jobs` runs at a time on a rayon pool of that many threads (the engine's own parallel
//! stages run on the same pool).

pub mod plan;
pub mod set;
pub mod table;

pub use plan::{parse_seeds, BgfGains, Plan, PlannedRun, SweepDef};
pub use set::SetList;
pub use table::{collect, Collected, RESULTS_FILE};

use crate::atomic_file::{io_error, write_atomic};
use crate::engine::Backend;
use crate::error::{Error, Result};
use crate::sim::outputs::{self, FrameSettings, RunHooks, RunOptions};
use rayon::prelude::*;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

/// Name of the stored definition inside a sweep directory.
pub const DEFINITION_FILE: &str = "sweep.toml";

/// How a sweep's runs are carried out.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SweepOptions {
    /// Where each run's grid numerics run.
    pub backend: Backend,
    /// Frames for every run; `None` for none.
    pub frames: Option<FrameSettings>,
    /// Assemble each run's `run.mp4` (ffmpeg on `PATH`).
    pub video: bool,
    /// Draw no `plots/` for the runs ([`RunOptions::skip_plots`]).
    pub skip_plots: bool,
    /// Runs at a time; 0: the number of cores.
    pub jobs: usize,
    /// Accept a changed definition and rerun every run, finished or not.
    pub force: bool,
}

/// Which runs to carry out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Selection {
    /// Every run not done yet; then `results.csv`.
    All,
    /// The run with this id.
    Only(String),
    /// The run at this index of [`Plan::runs`].
    Index(usize),
}

/// What the caller hears from a sweep. Called from the worker threads, hence `&self`.
pub trait SweepHooks: Sync {
    /// Once, before the first run: the runs to carry out and their steps in all.
    fn planned(&self, _runs: usize, _steps: u64) {}
    /// `steps` more steps are done (summed over the runs in flight).
    fn advanced(&self, _steps: u64) {}
    /// A run ended (well, stopped or with an error).
    fn run_ended(&self, _id: &str, _result: &Result<outputs::RunOutcome>) {}
    /// Asked between steps and before each run: `true` stops the sweep there (runs in
    /// flight end as interrupted, later ones do not start).
    fn stop_requested(&self) -> bool {
        false
    }
}

/// No reports, no stops.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoSweepHooks;

impl SweepHooks for NoSweepHooks {}

/// What a sweep did.
#[derive(Debug, Default)]
pub struct SweepReport {
    /// Runs in the sweep.
    pub total: usize,
    /// Ids run to completion now.
    pub ran: Vec<String>,
    /// Ids already done before (skipped).
    pub skipped: Vec<String>,
    /// Ids stopped by a stop request.
    pub interrupted: Vec<String>,
    /// Ids that failed, with the error's message.
    pub failed: Vec<(String, String)>,
    /// The table, when it was rebuilt ([`Selection::All`]).
    pub collected: Option<Collected>,
}

/// Checks `def` against `dir/sweep.toml` (writing it when absent or with `force`).
pub fn check_definition(dir: &Path, def: &SweepDef, force: bool) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_error(dir))?;
    let path = dir.join(DEFINITION_FILE);
    let text = toml::to_string(def).expect("a sweep definition always serialises");
    let wanted: SweepDef = toml::from_str(&text).expect("a definition parses back");
    if !force {
        match std::fs::read_to_string(&path) {
            Ok(old) => {
                let same = toml::from_str::<SweepDef>(&old).is_ok_and(|o| o == wanted);
                if same {
                    return Ok(());
                }
                return Err(Error::Input(format!(
                    "{}: {} holds another sweep definition (controllers, seeds, --set lists or \
                     scenario differ); use --force to rerun every run under the new one, or \
                     another --out",
                    dir.display(),
                    DEFINITION_FILE
                )));
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io_error(&path)(e)),
        }
    }
    write_atomic(&path, text.as_bytes())
}

/// Reads the definition stored in `dir` (for `--collect`, `--list` on a directory).
pub fn read_definition(dir: &Path) -> Result<SweepDef> {
    let path = dir.join(DEFINITION_FILE);
    let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
    toml::from_str(&text).map_err(|e| {
        Error::Input(format!(
            "{}: not a sweep definition: {}",
            path.display(),
            e.message()
        ))
    })
}

/// Runs the selected runs of `plan` into `dir`; see the module docs. Run failures are in
/// the report, not an `Err` (the other runs go on); `Err` is for the sweep itself (a
/// changed definition, an unknown id, an unwritable table).
pub fn run_sweep(
    dir: &Path,
    plan: &Plan,
    options: &SweepOptions,
    selection: &Selection,
    hooks: &dyn SweepHooks,
) -> Result<SweepReport> {
    let chosen: Vec<&PlannedRun> = match selection {
        Selection::All => plan.runs.iter().collect(),
        Selection::Only(id) => vec![plan.find(id)?],
        Selection::Index(k) => vec![plan.at(*k)?],
    };
    check_definition(dir, &plan.def, options.force)?;
    let mut report = SweepReport {
        total: plan.runs.len(),
        ..SweepReport::default()
    };
    let mut todo = Vec::new();
    for run in chosen {
        if !options.force && table::is_complete(&table::run_dir(dir, &run.id))? {
            report.skipped.push(run.id.clone());
        } else {
            todo.push(run);
        }
    }
    hooks.planned(todo.len(), todo.iter().map(|r| r.scenario.steps()).sum());
    let jobs = if options.jobs == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        options.jobs
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| Error::Input(format!("sweep: cannot start {jobs} worker threads: {e}")))?;
    let stopped = AtomicBool::new(false);
    let results = Mutex::new(Vec::new());
    pool.install(|| {
        todo.par_iter().with_max_len(1).for_each(|run| {
            if stopped.load(Ordering::SeqCst) || hooks.stop_requested() {
                stopped.store(true, Ordering::SeqCst);
                return;
            }
            let run_options = RunOptions {
                backend: options.backend,
                out: Some(table::run_dir(dir, &run.id)),
                // A run not done is rerun whole: its own recorded files are replaced.
                force: true,
                frames: options.frames,
                video: options.video,
                // `output.mcap` in the sweep's scenario still turns it on for every run.
                mcap: false,
                skip_plots: options.skip_plots,
            };
            let mut run_hooks = PerRun {
                hooks,
                reported: 0,
                total: run.scenario.steps(),
                stopped: &stopped,
            };
            let result = outputs::run(run.scenario.clone(), &run_options, &mut run_hooks);
            hooks.run_ended(&run.id, &result);
            results
                .lock()
                .expect("no worker panics while holding the lock")
                .push((run.id.clone(), result));
        })
    });
    for (id, result) in results.into_inner().expect("the workers are done") {
        match result {
            Ok(o) if o.summary.interrupted => report.interrupted.push(id),
            Ok(_) => report.ran.push(id),
            Err(e) => report.failed.push((id, e.to_string())),
        }
    }
    if *selection == Selection::All {
        report.collected = Some(collect(dir, plan)?);
    }
    Ok(report)
}

/// One run's [`RunHooks`]: its progress as increments, the sweep's stop request.
struct PerRun<'a> {
    hooks: &'a dyn SweepHooks,
    reported: u64,
    total: u64,
    stopped: &'a AtomicBool,
}

impl PerRun<'_> {
    fn advance_to(&mut self, done: u64) {
        if done > self.reported {
            self.hooks.advanced(done - self.reported);
            self.reported = done;
        }
    }
}

impl RunHooks for PerRun<'_> {
    fn progress(&mut self, done: u64, _total: u64) {
        self.advance_to(done);
    }

    /// A whole run counts all its steps (the last `progress` call is before the last step).
    fn finished(&mut self) {
        if !self.stopped.load(Ordering::Relaxed) {
            self.advance_to(self.total);
        }
    }

    fn stop_requested(&mut self) -> bool {
        if self.stopped.load(Ordering::Relaxed) || self.hooks.stop_requested() {
            self.stopped.store(true, Ordering::Relaxed);
            return true;
        }
        false
    }
}
