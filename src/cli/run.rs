//! `swarmcover run`: one closed-loop run of a scenario, writing `metrics.csv` and
//! `summary.json` (plus `scenario.toml`, the scenario as run) into the output directory.

use crate::control::ControllerKind;
use crate::error::{Error, Result};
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
    #[arg(long)]
    pub agents: Option<usize>,
    /// Grid side N (an N x N grid).
    #[arg(long)]
    pub grid: Option<u32>,
    /// Simulated time (s).
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Step (s).
    #[arg(long, allow_negative_numbers = true)]
    pub dt: Option<f64>,
    /// Seed of the random initial placement.
    #[arg(long)]
    pub seed: Option<u64>,
    /// True actuator gains of every agent: b1,b2 (unknown to the controllers).
    #[arg(long, allow_negative_numbers = true)]
    pub gains: Option<String>,
    /// Where the grid numerics run.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Output directory (default: the scenario's `output.dir`, else `out`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record one metrics row every K steps.
    #[arg(long)]
    pub record_every: Option<u64>,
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

/// Runs `scenario` on `backend`, writing `metrics.csv`, `summary.json` and `scenario.toml`
/// into `dir` (created if needed); `extra` observers see every step too.
pub fn run_into(
    scenario: Scenario,
    backend: Backend,
    dir: &Path,
    extra: &mut [&mut dyn Observer],
) -> Result<Summary> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut sim = Simulation::new(scenario, backend)?;
    let csv_path = dir.join("metrics.csv");
    let file = std::fs::File::create(&csv_path).map_err(io(&csv_path))?;
    let mut csv = CsvRecorder::new(
        std::io::BufWriter::new(file),
        sim.scenario().output.record_every,
        &csv_path.display().to_string(),
    );
    let mut observers: Vec<&mut dyn Observer> = vec![&mut csv];
    for o in extra.iter_mut() {
        observers.push(&mut **o);
    }
    let summary = sim.run(&mut observers)?;
    let toml_path = dir.join("scenario.toml");
    std::fs::write(&toml_path, summary.scenario.to_toml()).map_err(io(&toml_path))?;
    let json_path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).expect("a summary always serialises");
    std::fs::write(&json_path, json + "\n").map_err(io(&json_path))?;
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
    let summary = run_into(scenario, args.scenario.backend, &dir, &mut [])?;
    let text = format!(
        "{title} on {}\nwrote {}/metrics.csv and summary.json\n{}",
        summary.adapter,
        dir.display(),
        table(&[name], std::slice::from_ref(&summary))
    );
    out.write_all(text.as_bytes())
        .map_err(io(Path::new("stdout")))
}
