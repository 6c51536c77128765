//! `swarmcover docs`: regenerates the measured tables of `docs/paper.md` and
//! `BENCHMARKS.md` from the code.
//!
//! Each generated table sits between two HTML comments that Markdown renders as nothing:
//!
//! ```text
//! <!-- BEGIN GENERATED paper-ise (swarmcover docs) -->
//! ...
//! <!-- END GENERATED paper-ise -->
//! ```
//!
//! `swarmcover docs` rewrites every block in place (the prose around it is untouched);
//! `swarmcover docs --check` only compares and fails naming the stale blocks, which
//! `tests/docs_tables.rs` runs so that committed figures cannot drift from what the binary
//! produces. Every figure comes from deterministic CPU runs (fixed seeds, the f64 backend), so
//! regenerating on any machine gives the same text; the one exception, BENCHMARKS.md's
//! device-memory table, is measured from the buffers of GPU steps ([`super::docs_memory`]),
//! which are the same on every adapter, and is skipped where no adapter exists.

use crate::control::ControllerKind;
use crate::error::{Error, Result};
use crate::scenario::{presets, Overrides};
use crate::sim::summary::{Summary, SETTLE_HOLD, SETTLE_THRESHOLD};
use crate::sim::Simulation;
use crate::Backend;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `swarmcover docs`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:\n  \
    swarmcover docs            # rewrite the generated tables in docs/paper.md\n  \
    swarmcover docs --check    # fail if any committed table differs from the code's")]
pub struct DocsArgs {
    /// Only compare; exit non-zero naming every stale block.
    #[arg(long)]
    pub check: bool,
    /// The repository root holding docs/.
    #[arg(long, default_value = ".")]
    pub root: PathBuf,
}

/// The documents with generated blocks, relative to the repository root.
pub const FILES: [&str; 2] = ["docs/paper.md", "BENCHMARKS.md"];

/// The block measured on a GPU adapter ([`super::docs_memory`]): rewritten and checked only
/// where an adapter exists (under `SWARMCOVER_REQUIRE_GPU`, a missing one is an error).
const DEVICE_BLOCK: (&str, &str) = ("BENCHMARKS.md", "device-memory");

/// The device-memory table, `None` without an adapter (an error where one is required).
fn device_table() -> Result<Option<String>> {
    let table = super::docs_memory::table()?;
    if table.is_none() && std::env::var_os("SWARMCOVER_REQUIRE_GPU").is_some() {
        return Err(Error::Input(format!(
            "generated block `{}`: no GPU adapter to measure it, and SWARMCOVER_REQUIRE_GPU is set",
            DEVICE_BLOCK.1
        )));
    }
    Ok(table)
}

/// One closed-loop run behind a table cell.
#[derive(Clone, Copy, Debug)]
struct Run {
    preset: &'static str,
    controller: ControllerKind,
    gains: [f64; 2],
    seed: u64,
    /// `None`: the preset's own grid and duration (the full scenario).
    reduced: Option<(u32, f64)>,
}

impl Run {
    fn key(&self) -> String {
        format!("{self:?}")
    }

    fn summary(&self) -> Result<Summary> {
        let mut s = presets::preset(self.preset)?;
        s.apply(&Overrides {
            controller: Some(self.controller),
            gains: Some(self.gains),
            seed: Some(self.seed),
            grid: self.reduced.map(|r| r.0),
            duration: self.reduced.map(|r| r.1),
            ..Default::default()
        })?;
        Simulation::new(s, Backend::Cpu)?.run(&mut [])
    }
}

const FL: ControllerKind = ControllerKind::Fl;
const BGF: ControllerKind = ControllerKind::Bgf;
const GAINS: [[f64; 2]; 3] = [[1.0, 1.0], [0.7, 1.3], [1.3, 0.7]];
/// The reduced scenario of `tests/controllers.rs`' headline tests.
const REDUCED: Option<(u32, f64)> = Some((64, 60.0));

fn full(preset: &'static str, controller: ControllerKind, gains: [f64; 2], seed: u64) -> Run {
    Run {
        preset,
        controller,
        gains,
        seed,
        reduced: None,
    }
}

fn reduced(controller: ControllerKind, gains: [f64; 2], seed: u64) -> Run {
    Run {
        reduced: REDUCED,
        ..full("paper-tuned", controller, gains, seed)
    }
}

/// The runs of every block, each once.
fn all_runs() -> Vec<Run> {
    let mut runs = Vec::new();
    for b in GAINS {
        runs.push(full("paper", FL, b, 1));
        runs.push(full("paper", BGF, b, 1));
        runs.push(full("paper-tuned", BGF, b, 1));
    }
    for seed in 2..=4 {
        runs.push(full("paper", FL, [0.7, 1.3], seed));
        runs.push(full("paper-tuned", BGF, [0.7, 1.3], seed));
    }
    for seed in 1..=8 {
        for b in [[0.7, 1.3], [1.3, 0.7]] {
            runs.push(reduced(FL, b, seed));
            runs.push(reduced(BGF, b, seed));
        }
    }
    runs
}

/// Summaries of every run, run in parallel (each run is small and single-threaded in effect).
struct Results(BTreeMap<String, Summary>);

impl Results {
    fn measure() -> Result<Results> {
        let runs = all_runs();
        let summaries: Vec<Summary> = runs.par_iter().map(Run::summary).collect::<Result<_>>()?;
        Ok(Results(runs.iter().map(Run::key).zip(summaries).collect()))
    }

    fn get(&self, run: Run) -> &Summary {
        // Every block asks only for runs listed in all_runs().
        &self.0[&run.key()]
    }
}

fn gains(b: [f64; 2]) -> String {
    format!("({}, {})", b[0], b[1])
}

/// Integral of sum e^2, reversals and max |w| of one run, as one table cell.
fn ise_cell(s: &Summary) -> String {
    format!(
        "{:.1} ({} rev., max abs w {:.0} rad/s)",
        s.integral_e2, s.reversals, s.max_abs_w
    )
}

fn paper_ise(r: &Results) -> String {
    let mut t = String::from(
        "| b | FL | BGF printed gains (`paper`) | BGF `paper-tuned` |\n|---|---|---|---|\n",
    );
    for b in GAINS {
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} |",
            gains(b),
            ise_cell(r.get(full("paper", FL, b, 1))),
            ise_cell(r.get(full("paper", BGF, b, 1))),
            ise_cell(r.get(full("paper-tuned", BGF, b, 1))),
        );
    }
    t
}

fn settling(t: Option<f64>) -> String {
    t.map_or("never".into(), |t| format!("{t:.1}"))
}

fn paper_settling(r: &Results) -> String {
    let fl = r.get(full("paper", FL, [0.7, 1.3], 1));
    let bgf = r.get(full("paper-tuned", BGF, [0.7, 1.3], 1));
    let mut t = format!(
        "Settling time after each trigger (s), b = (0.7, 1.3), seed 1: ours (max_k e_k < {SETTLE_THRESHOLD} m \
         from then to the window's end) / held (the first time from which it stays below \
         {SETTLE_THRESHOLD} m for {SETTLE_HOLD} s).\n\n\
         | trigger at (s) | FL ours | FL held | BGF `paper-tuned` ours | BGF `paper-tuned` held |\n\
         |---|---|---|---|---|\n"
    );
    for (f, b) in fl.triggers.iter().zip(&bgf.triggers) {
        let _ = writeln!(
            t,
            "| {:.0} | {} | {} | {} | {} |",
            f.at,
            settling(f.settling_time),
            settling(f.settling_time_hold),
            settling(b.settling_time),
            settling(b.settling_time_hold),
        );
    }
    t
}

fn paper_seeds(r: &Results) -> String {
    let mut t = String::from(
        "| seed | FL | BGF `paper-tuned` | BGF / FL | BGF final max abs(a_hat - a) |\n\
         |---|---|---|---|---|\n",
    );
    for seed in 1..=4 {
        let f = r.get(full("paper", FL, [0.7, 1.3], seed));
        let b = r.get(full("paper-tuned", BGF, [0.7, 1.3], seed));
        let _ = writeln!(
            t,
            "| {seed} | {:.1} | {:.1} | {:.2} | {:.3} |",
            f.integral_e2,
            b.integral_e2,
            b.integral_e2 / f.integral_e2,
            b.final_max_aerr,
        );
    }
    t
}

fn reduced_table(r: &Results) -> String {
    let mut t = String::from(
        "| seed | b = (0.7, 1.3): FL | BGF | BGF / FL | b = (1.3, 0.7): FL rev. | FL max abs w (rad/s) | BGF rev. | BGF max abs w (rad/s) |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for seed in 1..=8 {
        let f = r.get(reduced(FL, [0.7, 1.3], seed));
        let b = r.get(reduced(BGF, [0.7, 1.3], seed));
        let f2 = r.get(reduced(FL, [1.3, 0.7], seed));
        let b2 = r.get(reduced(BGF, [1.3, 0.7], seed));
        let _ = writeln!(
            t,
            "| {seed} | {:.1} | {:.1} | {:.2} | {} | {:.0} | {} | {:.1} |",
            f.integral_e2,
            b.integral_e2,
            b.integral_e2 / f.integral_e2,
            f2.reversals,
            f2.max_abs_w,
            b2.reversals,
            b2.max_abs_w,
        );
    }
    t
}

/// One generated block: its name in the markers, the file it lives in, how it is drawn.
struct Block {
    file: &'static str,
    name: &'static str,
    render: fn(&Results) -> String,
}

const BLOCKS: [Block; 4] = [
    Block {
        file: "docs/paper.md",
        name: "paper-ise",
        render: paper_ise,
    },
    Block {
        file: "docs/paper.md",
        name: "paper-settling",
        render: paper_settling,
    },
    Block {
        file: "docs/paper.md",
        name: "paper-seeds",
        render: paper_seeds,
    },
    Block {
        file: "docs/paper.md",
        name: "reduced",
        render: reduced_table,
    },
];

fn begin_marker(name: &str) -> String {
    format!("<!-- BEGIN GENERATED {name} (swarmcover docs) -->\n")
}

fn end_marker(name: &str) -> String {
    format!("<!-- END GENERATED {name} -->")
}

/// `text` with the body of block `name` replaced by `body`; an error when the markers are
/// missing, repeated or out of order.
pub fn replace_block(text: &str, name: &str, body: &str) -> Result<String> {
    let (begin, end) = (begin_marker(name), end_marker(name));
    let bad = |what: &str| Error::Input(format!("generated block `{name}`: {what}"));
    if text.matches(&begin).count() != 1 || text.matches(&end).count() != 1 {
        return Err(bad("needs exactly one BEGIN and one END marker"));
    }
    let start = text.find(&begin).map(|i| i + begin.len()).unwrap_or(0);
    let stop = text.find(&end).unwrap_or(0);
    if stop < start {
        return Err(bad("END marker before BEGIN"));
    }
    Ok(format!("{}{}{}", &text[..start], body, &text[stop..]))
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        source: e,
    })
}

/// Each file of [`FILES`] as the code would write it now: `(path, committed, regenerated)`.
pub fn regenerate(root: &Path) -> Result<Vec<(PathBuf, String, String)>> {
    let results = Results::measure()?;
    let device = device_table()?;
    FILES
        .iter()
        .map(|file| {
            let path = root.join(file);
            let committed = read(&path)?;
            let mut text = committed.clone();
            for block in BLOCKS.iter().filter(|b| b.file == *file) {
                text = replace_block(&text, block.name, &(block.render)(&results))?;
            }
            if let (true, Some(table)) = (DEVICE_BLOCK.0 == *file, &device) {
                text = replace_block(&text, DEVICE_BLOCK.1, table)?;
            }
            Ok((path, committed, text))
        })
        .collect()
}

/// The names of the blocks whose committed text differs from what the code produces now.
pub fn stale(root: &Path) -> Result<Vec<String>> {
    let results = Results::measure()?;
    let mut out = Vec::new();
    for block in &BLOCKS {
        let committed = read(&root.join(block.file))?;
        let body = (block.render)(&results);
        if replace_block(&committed, block.name, &body)? != committed {
            out.push(format!("{}: {}", block.file, block.name));
        }
    }
    if let Some(table) = device_table()? {
        let committed = read(&root.join(DEVICE_BLOCK.0))?;
        if replace_block(&committed, DEVICE_BLOCK.1, &table)? != committed {
            out.push(format!("{}: {}", DEVICE_BLOCK.0, DEVICE_BLOCK.1));
        }
    }
    Ok(out)
}

/// Rewrites the generated blocks (or, with `--check`, fails naming the stale ones).
pub fn run(args: &DocsArgs, out: &mut dyn std::io::Write) -> Result<()> {
    let say = |out: &mut dyn std::io::Write, line: String| {
        writeln!(out, "{line}").map_err(|e| Error::Io {
            path: "stdout".into(),
            source: e,
        })
    };
    if args.check {
        let stale = stale(&args.root)?;
        if !stale.is_empty() {
            return Err(Error::Input(format!(
                "generated tables differ from the code's (run `swarmcover docs`): {}",
                stale.join(", ")
            )));
        }
        return say(out, "every generated block is up to date".to_string());
    }
    for (path, committed, text) in regenerate(&args.root)? {
        if text == committed {
            say(out, format!("{}: up to date", path.display()))?;
            continue;
        }
        crate::atomic_file::write_atomic(&path, text.as_bytes())?;
        say(out, format!("{}: rewritten", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replace_block_rewrites_only_the_body() {
        let text = format!(
            "before\n{}old\n{}\nafter\n",
            begin_marker("t"),
            end_marker("t")
        );
        let new = replace_block(&text, "t", "new\n").unwrap();
        assert_eq!(
            new,
            format!(
                "before\n{}new\n{}\nafter\n",
                begin_marker("t"),
                end_marker("t")
            )
        );
    }

    #[test]
    fn replace_block_refuses_missing_or_reversed_markers() {
        assert!(replace_block("no markers", "t", "x").is_err());
        let reversed = format!("{}\n{}", end_marker("t"), begin_marker("t"));
        assert!(replace_block(&reversed, "t", "x").is_err());
        let twice = format!("{b}{e}{b}{e}", b = begin_marker("t"), e = end_marker("t"));
        assert!(replace_block(&twice, "t", "x").is_err());
    }

    #[test]
    fn every_block_is_measured_by_the_listed_runs() {
        // Rendering asks only for runs that all_runs() lists: with stand-in summaries for
        // exactly those keys, every block renders without a missing key.
        let runs = all_runs();
        let base = Run::summary(&reduced(FL, [1.0, 1.0], 1)).unwrap();
        let results = Results(runs.iter().map(|r| (r.key(), base.clone())).collect());
        for block in &BLOCKS {
            let body = (block.render)(&results);
            assert!(body.lines().count() >= 3, "{}: {body}", block.name);
        }
    }
}
