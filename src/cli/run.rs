//! `swarmcover run`: one closed-loop run of a scenario into the output directory, through
//! [`crate::sim::outputs`] (which writes `metrics.csv`, `summary.json`, `scenario.toml`,
//! frames and plots); this module only turns flags into a scenario and [`RunOptions`] and
//! prints the table.

use super::frames::FrameArgs;
use super::progress::{stopped, CliHooks};
use crate::control::ControllerKind;
use crate::error::{Error, Result};
use crate::scenario::{presets, Overrides, Scenario};
use crate::sim::outputs::{self, RunOptions};
use crate::sim::summary::table;

use crate::Backend;
use std::path::PathBuf;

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
    /// Obstacle SPEC (`[world] obstacles`): rect:x0=,y0=,x1=,y1= | disc:cx=,cy=,r= |
    /// polygon:x=..;..,y=..;.. | image:PATH[,threshold=T], joined with `+`. CPU backend.
    #[arg(long)]
    pub obstacles: Option<String>,
    /// Sensing range in metres (`[world] range`). CPU backend.
    #[arg(long, allow_hyphen_values = true)]
    pub range: Option<f64>,
    /// Output directory (default: the scenario's `output.dir`, else `out`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record one metrics row every K steps.
    #[arg(long, allow_hyphen_values = true)]
    pub record_every: Option<u64>,
    /// Replace the outputs an earlier run recorded in the output directory (its manifest);
    /// every other file stays.
    #[arg(long)]
    pub force: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Frames and video.
    #[command(flatten)]
    pub frames: FrameArgs,
    /// Also write DIR/run.mcap: poses, targets, metrics, density and cells as ROS 2
    /// messages for `ros2 bag` and Foxglove (also `mcap = true` under `[output]` in the scenario).
    #[arg(long)]
    pub mcap: bool,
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
        if self.obstacles.is_some() || self.range.is_some() {
            if self.obstacles.is_some() {
                s.world.obstacles.clone_from(&self.obstacles);
            }
            if self.range.is_some() {
                s.world.range = self.range;
            }
            s.validate()?;
        }
        Ok(s)
    }

    /// The output directory for `scenario` ([`outputs::out_dir`]).
    pub fn out_dir(&self, scenario: &Scenario) -> PathBuf {
        outputs::out_dir(scenario, self.out.as_deref())
    }

    /// The library's run options from these flags.
    pub fn run_options(&self) -> RunOptions {
        RunOptions {
            backend: self.backend,
            out: self.out.clone(),
            force: self.force,
            frames: self.frames.settings(),
            video: self.frames.video,
            mcap: self.mcap,
            skip_plots: self.frames.no_plots,
        }
    }
}

/// Runs the command; prints where the results went and the summary table to `out`. An
/// interrupted run ends with [`Error::Stopped`] once its outputs are written.
pub fn run(args: &RunArgs, out: &mut dyn std::io::Write) -> Result<()> {
    let scenario = args.scenario.load(args.controller)?;
    let name = scenario.controller.kind.name().to_string();
    let title = format!(
        "{}: {} agents, {} steps of {} s, {}",
        scenario.name,
        scenario.agents.count,
        scenario.steps(),
        scenario.dt,
        name
    );
    let mut hooks = CliHooks::new(&title, !args.scenario.quiet);
    let outcome = outputs::run(scenario, &args.scenario.run_options(), &mut hooks)?;
    drop(hooks);
    if let Some(e) = stopped(&outcome.summary, &outcome.dir) {
        return Err(e);
    }
    let text = format!(
        "{title} on {}\n{}wrote {}/metrics.csv and summary.json\n{}",
        outcome.summary.adapter,
        table(&[name], std::slice::from_ref(&outcome.summary)),
        outcome.dir.display(),
        outcome
            .notes
            .iter()
            .map(|n| format!("{n}\n"))
            .collect::<String>(),
    );
    out.write_all(text.as_bytes()).map_err(|e| Error::Io {
        path: "stdout".into(),
        source: e,
    })
}
