//! `swarmcover run`: one closed-loop run of a scenario, writing `metrics.csv` and
//! `summary.json` (plus `scenario.toml`, the scenario as run) into the output directory.

use super::frames::FrameArgs;
use super::progress::{catch_interrupts, InterruptObserver, ProgressObserver};
use crate::control::ControllerKind;
use crate::error::{Error, Result};
use crate::render::observer::FrameObserver;
use crate::render::recorder::Recorder;
use crate::render::{assemble_video, ColourScale, Renderer, VideoOutcome};
use crate::scenario::{presets, Overrides, Scenario};
use crate::sim::metrics::CsvRecorder;
use crate::sim::summary::Summary;
use crate::sim::{Observer, Simulation};

use crate::Backend;
use std::path::{Path, PathBuf};

/// The scenario selection and overrides shared by `run` and `compare`.
#[derive(Debug, Default, clap::Args)]
pub struct ScenarioArgs {
    /// Scenario file (TOML). Without it, `--preset` (default `paper`).
    pub scenario: Option<PathBuf>,
    /// Embedded preset: paper, paper-tuned or swarm.
    #[arg(long, conflicts_with = "scenario")]
    pub preset: Option<String>,
    /// Number of agents (drops listed poses of another count: random placement).
    #[arg(long, allow_hyphen_values = true)]
    pub agents: Option<usize>,
    /// Grid side N (an N x N grid).
    #[arg(long, allow_hyphen_values = true)]
    pub grid: Option<u32>,
    /// Simulated time (s).
    #[arg(long, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Step (s).
    #[arg(long, allow_hyphen_values = true)]
    pub dt: Option<f64>,
    /// Seed of the random initial placement.
    #[arg(long, allow_hyphen_values = true)]
    pub seed: Option<u64>,
    /// True actuator gains of every agent: b1,b2 (unknown to the controllers).
    #[arg(long, allow_hyphen_values = true)]
    pub gains: Option<String>,
    /// Where the grid numerics run.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Output directory (default: the scenario's `output.dir`, else `out`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record one metrics row every K steps.
    #[arg(long, allow_hyphen_values = true)]
    pub record_every: Option<u64>,
    /// Replace the outputs of an earlier run in the output directory.
    #[arg(long)]
    pub force: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Frames and video.
    #[command(flatten)]
    pub frames: FrameArgs,
}

/// Arguments of `swarmcover run`.
#[derive(Debug, Default, clap::Args)]
#[command(after_help = "Examples:\n  \
    swarmcover run                                   # paper preset, BGF, into ./out\n  \
    swarmcover run --preset paper-tuned --gains 0.7,1.3 --controller fl --backend cpu\n  \
    swarmcover run my.toml --out runs/a --record-every 10\n  \
    swarmcover run --preset swarm --agents 1000 --grid 512")]
pub struct RunArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Control law (default: the scenario's).
    #[arg(long, value_enum)]
    pub controller: Option<ControllerKind>,
}

/// Parses `b1,b2`.
pub fn parse_gains(s: &str) -> Result<[f64; 2]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| bad_gains(s))?;
    match v[..] {
        [b1, b2] => Ok([b1, b2]),
        _ => Err(bad_gains(s)),
    }
}

fn bad_gains(s: &str) -> Error {
    Error::Scenario {
        key: "agents.gains".into(),
        reason: format!("--gains expects b1,b2 (e.g. 0.7,1.3), got `{s}`"),
    }
}

impl ScenarioArgs {
    /// The selected scenario with the overrides applied (and `controller` when given).
    pub fn load(&self, controller: Option<ControllerKind>) -> Result<Scenario> {
        let mut s = match (&self.scenario, &self.preset) {
            (Some(path), _) => Scenario::load(path)?,
            (None, Some(name)) => presets::preset(name)?,
            (None, None) => presets::preset("paper")?,
        };
        let o = Overrides {
            controller,
            agents: self.agents,
            grid: self.grid,
            duration: self.duration,
            dt: self.dt,
            seed: self.seed,
            gains: self.gains.as_deref().map(parse_gains).transpose()?,
            record_every: self.record_every,
        };
        s.apply(&o)?;
        Ok(s)
    }

    /// The output directory for `scenario`.
    pub fn out_dir(&self, scenario: &Scenario) -> PathBuf {
        self.out
            .clone()
            .or_else(|| scenario.output.dir.as_ref().map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from("out"))
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::Io {
        path: path.display().to_string(),
        source: e,
    }
}

/// What a run writes besides `metrics.csv`, `summary.json` and `scenario.toml`.
pub const OUTPUTS: [&str; 6] = [
    "metrics.csv",
    "summary.json",
    "scenario.toml",
    "frames",
    "plots",
    "run.mp4",
];

/// Makes `dir` ready for a run: created if missing; refused if it holds anything, unless
/// `force`, which removes an earlier run's outputs (and only those).
pub fn prepare_dir(dir: &Path, force: bool) -> Result<()> {
    if let Ok(entries) = std::fs::read_dir(dir) {
        let mut found: Vec<String> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        found.sort();
        if !found.is_empty() {
            let ours = found.iter().all(|f| {
                OUTPUTS.contains(&f.as_str())
                    || OUTPUTS.iter().any(|o| f.starts_with(&format!("{o}.")))
            });
            if !force || !ours {
                let mut shown = found.iter().take(4).cloned().collect::<Vec<_>>().join(", ");
                if found.len() > 4 {
                    shown.push_str(", ...");
                }
                if force {
                    shown.push_str("; --force replaces only a run's own outputs");
                }
                return Err(Error::OutputExists {
                    dir: dir.display().to_string(),
                    found: shown,
                });
            }
            for name in OUTPUTS {
                let p = dir.join(name);
                if p.is_dir() {
                    std::fs::remove_dir_all(&p).map_err(io(&p))?;
                } else if p.exists() {
                    std::fs::remove_file(&p).map_err(io(&p))?;
                }
            }
        }
    }
    std::fs::create_dir_all(dir).map_err(io(dir))
}

/// How a run reports and what it draws.
#[derive(Clone, Debug, Default)]
pub struct RunOutputs {
    /// Frames (`None`: no frames) and whether to assemble a video.
    pub frames: Option<crate::render::recorder::RecorderConfig>,
    /// Assemble `run.mp4` after the frames.
    pub video: bool,
    /// Show a progress bar (on a terminal, for runs over a second).
    pub progress: bool,
    /// The progress bar's title.
    pub title: String,
}

impl RunOutputs {
    /// From the command-line flags for a scenario with step `dt` (s).
    pub fn from_args(args: &ScenarioArgs, dt: f64, title: String) -> RunOutputs {
        RunOutputs {
            frames: args.frames.recorder_config(dt),
            video: args.frames.video,
            progress: !args.quiet,
            title,
        }
    }
}

/// Runs `scenario` on `backend` into `dir` (prepared with [`prepare_dir`]): `metrics.csv`,
/// `summary.json`, `scenario.toml`, `frames/` and `plots/`; `notes` collects one-line remarks
/// for the user (frames written, video skipped...). On Ctrl-C the run stops between steps
/// with [`Error::Interrupted`], after every queued frame is written.
pub fn run_into(
    scenario: Scenario,
    backend: Backend,
    dir: &Path,
    outputs: &RunOutputs,
    notes: &mut Vec<String>,
) -> Result<Summary> {
    catch_interrupts();
    let density = scenario.density()?;
    let duration = scenario.duration;
    let mut sim = Simulation::new(scenario, backend)?;
    let csv_path = dir.join("metrics.csv");
    let file = std::fs::File::create(&csv_path).map_err(io(&csv_path))?;
    let mut csv = CsvRecorder::new(
        std::io::BufWriter::new(file),
        sim.scenario().output.record_every,
        &csv_path.display().to_string(),
    );
    let mut frames = match outputs.frames {
        Some(config) => {
            let scale = ColourScale::for_density(&density, duration);
            let frame = *sim.engine().frame();
            let recorder = Recorder::new(
                dir,
                Renderer::auto(),
                frame,
                sim.agents().len(),
                scale,
                config,
            )?;
            Some(FrameObserver::new(recorder, density))
        }
        None => None,
    };
    let mut progress =
        ProgressObserver::new(&outputs.title, sim.scenario().steps(), outputs.progress);
    let mut stop = InterruptObserver;
    let result = {
        let mut observers: Vec<&mut dyn Observer> = vec![&mut stop, &mut csv, &mut progress];
        if let Some(f) = frames.as_mut() {
            observers.push(f);
        }
        sim.run(&mut observers)
    };
    drop(progress);
    let written = match frames.as_mut() {
        Some(f) => {
            let renderer = f.describe();
            Some((f.close()?, renderer))
        }
        None => None,
    };
    let summary = result?;
    let toml_path = dir.join("scenario.toml");
    std::fs::write(&toml_path, summary.scenario.to_toml()).map_err(io(&toml_path))?;
    let json_path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).expect("a summary always serialises");
    std::fs::write(&json_path, json + "\n").map_err(io(&json_path))?;
    if let Some((n, renderer)) = written {
        notes.push(format!(
            "wrote {n} frames to {} ({renderer} renderer)",
            dir.join("frames").display()
        ));
        if outputs.video {
            match assemble_video(dir, std::env::var_os("PATH").as_deref())? {
                VideoOutcome::Written(p) => notes.push(format!("wrote {}", p.display())),
                VideoOutcome::Skipped(why) => notes.push(why),
            }
        }
    }
    let triggers: Vec<f64> = summary.triggers.iter().map(|w| w.at).collect();
    let report = crate::plots::plot_dir(dir, &triggers)?;
    notes.push(format!(
        "wrote {} plots to {}",
        report.written.len(),
        dir.join("plots").display()
    ));
    for s in &report.skipped {
        notes.push(format!("plot skipped: {s}"));
    }
    Ok(summary)
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "never".to_string(), |t| format!("{t:.2}"))
}

/// The figures of a summary as (label, value) rows, for the printed tables.
pub fn rows(s: &Summary) -> Vec<(String, String)> {
    let mut r = vec![(
        "integral sum e^2 dt (m^2 s)".to_string(),
        format!("{:.3}", s.integral_e2),
    )];
    for w in &s.triggers {
        r.push((
            format!("  trigger {:>5.1} s: integral", w.at),
            format!("{:.3}", w.integral_e2),
        ));
        r.push((
            format!("  trigger {:>5.1} s: settling (s)", w.at),
            fmt_opt(w.settling_time),
        ));
    }
    r.extend([
        (
            "final max |a_hat - a|".to_string(),
            format!("{:.4}", s.final_max_aerr),
        ),
        (
            "final consensus error".to_string(),
            format!("{:.4}", s.final_consensus_error),
        ),
        (
            "final max e (m)".to_string(),
            format!("{:.4}", s.final_max_e),
        ),
        ("max |u| (m/s)".to_string(), format!("{:.3}", s.max_abs_u)),
        ("max |w| (rad/s)".to_string(), format!("{:.3}", s.max_abs_w)),
        ("reversals".to_string(), s.reversals.to_string()),
        ("wall time (s)".to_string(), format!("{:.2}", s.wall_time_s)),
        ("steps/s".to_string(), format!("{:.0}", s.steps_per_second)),
    ]);
    r
}

/// Formats summaries side by side: one column per summary, headed by `names`.
pub fn table(names: &[String], summaries: &[Summary]) -> String {
    let columns: Vec<Vec<(String, String)>> = summaries.iter().map(rows).collect();
    let labels: Vec<&String> = columns
        .first()
        .map(|c| c.iter().map(|(l, _)| l).collect())
        .unwrap_or_default();
    let lw = labels.iter().map(|l| l.len()).max().unwrap_or(0).max(6);
    let mut out = format!("{:<lw$}", "metric");
    for n in names {
        out.push_str(&format!("  {n:>12}"));
    }
    out.push('\n');
    for (i, l) in labels.iter().enumerate() {
        out.push_str(&format!("{l:<lw$}"));
        for c in &columns {
            let v = c.get(i).map_or("", |(_, v)| v.as_str());
            out.push_str(&format!("  {v:>12}"));
        }
        out.push('\n');
    }
    out
}

/// Runs the command; prints where the results went and the summary table to `out`.
pub fn run(args: &RunArgs, out: &mut dyn std::io::Write) -> Result<()> {
    let scenario = args.scenario.load(args.controller)?;
    let dir = args.scenario.out_dir(&scenario);
    let name = scenario.controller.kind.name().to_string();
    let title = format!(
        "{}: {} agents, {} steps of {} s, {}",
        scenario.name,
        scenario.agents.count,
        scenario.steps(),
        scenario.dt,
        name
    );
    prepare_dir(&dir, args.scenario.force)?;
    let outputs = RunOutputs::from_args(&args.scenario, scenario.dt, title.clone());
    let mut notes = Vec::new();
    let summary = run_into(scenario, args.scenario.backend, &dir, &outputs, &mut notes)?;
    let text = format!(
        "{title} on {}\n{}wrote {}/metrics.csv and summary.json\n{}",
        summary.adapter,
        table(&[name], std::slice::from_ref(&summary)),
        dir.display(),
        notes.iter().map(|n| format!("{n}\n")).collect::<String>(),
    );
    out.write_all(text.as_bytes())
        .map_err(io(Path::new("stdout")))
}
