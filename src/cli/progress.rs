//! The command line's [`RunHooks`]: a progress bar with ETA and steps per second on stderr
//! (only on a terminal, only once a run has taken a second, never with `--quiet`), and
//! Ctrl-C (SIGINT) or SIGTERM turned into a stop between steps.
//!
//! The first SIGINT or SIGTERM asks the run to stop: it then writes its summary, scenario
//! and plots for the part that ran, and the command exits with 130 (SIGINT) or 143
//! (SIGTERM), see [`stopped`]. A second one ends the process at once with that status (every
//! file under its final name is still whole; only hidden `.NAME.tmp` files may remain, and
//! the next `--force` run removes them).

use crate::error::Error;
use crate::sim::outputs::RunHooks;
use crate::sim::summary::Summary;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use signal_hook::consts::{SIGINT, SIGTERM};
use std::io::IsTerminal;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The signal that asked the run to stop (0: none yet).
static SIGNAL: AtomicUsize = AtomicUsize::new(0);
/// Set by the first signal: a second one then exits at once.
static ARMED: AtomicBool = AtomicBool::new(false);

/// Installs the SIGINT and SIGTERM handlers (once per process); see the module docs.
pub fn catch_signals() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for sig in [SIGINT, SIGTERM] {
            // The order matters: the shutdown checks ARMED before this signal sets it.
            let installed = signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, &ARMED)
                .and_then(|_| signal_hook::flag::register_usize(sig, &SIGNAL, sig as usize))
                .and_then(|_| signal_hook::flag::register(sig, &ARMED));
            if let Err(e) = installed {
                eprintln!("swarmcover: warning: cannot handle signal {sig} ({e}); it will end runs abruptly");
            }
        }
    });
}

/// The signal that stopped the run, if any: its name and exit status.
pub(crate) fn received() -> Option<(&'static str, i32)> {
    match SIGNAL.load(Ordering::SeqCst) as i32 {
        0 => None,
        SIGINT => Some(("SIGINT", 128 + SIGINT)),
        SIGTERM => Some(("SIGTERM", 128 + SIGTERM)),
        s => Some(("a signal", 128 + s)),
    }
}

/// For an interrupted run, the error that makes the command exit with the signal's status.
pub fn stopped(summary: &Summary, dir: &Path) -> Option<Error> {
    summary.interrupted.then(|| {
        let (signal, exit_code) = received().unwrap_or(("SIGINT", 128 + SIGINT));
        Error::Stopped {
            signal: signal.to_string(),
            t: summary.time_reached,
            dir: dir.display().to_string(),
            exit_code,
        }
    })
}

/// A progress bar over the steps of one run, and the stop request from a signal.
pub struct CliHooks {
    bar: ProgressBar,
    enabled: bool,
    shown: bool,
    start: Instant,
}

impl CliHooks {
    /// A bar titled `title`; `enabled` is false with `--quiet`. Installs the signal handlers.
    pub fn new(title: &str, enabled: bool) -> CliHooks {
        catch_signals();
        let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden());
        bar.set_style(
            ProgressStyle::with_template(
                "{msg} [{bar:30}] {pos}/{len} steps, {per_sec}, ETA {eta}",
            )
            .expect("a valid template")
            .progress_chars("=> "),
        );
        bar.set_message(title.to_string());
        CliHooks {
            bar,
            enabled: enabled && std::io::stderr().is_terminal(),
            shown: false,
            start: Instant::now(),
        }
    }
}

impl RunHooks for CliHooks {
    fn progress(&mut self, done: u64, total: u64) {
        if done == 0 {
            self.bar.set_length(total);
            self.bar.reset_eta();
        }
        self.bar.set_position(done);
        if self.enabled && !self.shown && self.start.elapsed() > Duration::from_secs(1) {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown = true;
        }
    }

    fn stop_requested(&mut self) -> bool {
        received().is_some()
    }

    fn finished(&mut self) {
        self.bar.finish_and_clear();
    }
}

impl Drop for CliHooks {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
