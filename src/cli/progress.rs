//! Progress and interruption for long runs: a progress bar with ETA and steps per second on
//! stderr (only on a terminal, only once a run has taken a second, never with `--quiet`),
//! and Ctrl-C turned into a clean stop between steps.

use crate::error::{Error, Result};
use crate::sim::{Observer, StepView};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler (once per process): the first Ctrl-C asks the run to stop
/// after the current step; a second one kills the process as usual.
pub fn catch_interrupts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
        });
    });
}

/// Stops a simulation with [`Error::Interrupted`] once Ctrl-C was pressed.
pub struct InterruptObserver;

impl Observer for InterruptObserver {
    fn observe(&mut self, view: &StepView<'_>) -> Result<()> {
        if INTERRUPTED.load(Ordering::SeqCst) {
            return Err(Error::Interrupted { t: view.t });
        }
        Ok(())
    }
}

/// A progress bar over the steps of one run.
pub struct ProgressObserver {
    bar: ProgressBar,
    enabled: bool,
    shown: bool,
    start: Instant,
}

impl ProgressObserver {
    /// A bar for `steps` steps titled `title`; `enabled` is false with `--quiet`.
    pub fn new(title: &str, steps: u64, enabled: bool) -> ProgressObserver {
        let bar = ProgressBar::with_draw_target(Some(steps), ProgressDrawTarget::hidden());
        bar.set_style(
            ProgressStyle::with_template(
                "{msg} [{bar:30}] {pos}/{len} steps, {per_sec}, ETA {eta}",
            )
            .expect("a valid template")
            .progress_chars("=> "),
        );
        bar.set_message(title.to_string());
        ProgressObserver {
            bar,
            enabled: enabled && std::io::stderr().is_terminal(),
            shown: false,
            start: Instant::now(),
        }
    }
}

impl Observer for ProgressObserver {
    fn observe(&mut self, view: &StepView<'_>) -> Result<()> {
        self.bar.set_position(view.step + 1);
        if self.enabled && !self.shown && self.start.elapsed() > Duration::from_secs(1) {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown = true;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<()> {
        self.bar.finish_and_clear();
        Ok(())
    }
}

impl Drop for ProgressObserver {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}
