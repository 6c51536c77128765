//! Scenario files, presets, the `run` / `compare` commands and their outputs.

use glam::DVec2;
use std::path::PathBuf;
use swarmcover::cli::compare::{self, CompareArgs};
use swarmcover::cli::run::{self as run_cmd, RunArgs, ScenarioArgs};
use swarmcover::control::{BgfParams, ControllerKind, Shaping};
use swarmcover::scenario::{presets, Overrides, Scenario};
use swarmcover::{Backend, Error};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarmcover-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const SMALL: &str = r#"
name = "small"
seed = 4
duration = 2.0
dt = 0.02

[world]
x0 = 0.0
y0 = 0.0
x1 = 10.0
y1 = 10.0

[grid]
width = 32
height = 32

[agents]
count = 3
gains = [0.7, 1.3]
poses = [[2.0, 2.0, 0.0], [8.0, 3.0, 1.0], [5.0, 8.0, -2.0]]
agent_gains = [[1.0, 1.0], [0.8, 1.2], [1.3, 0.7]]

[agents.limits]
max_u = 3.0
max_w = 6.0

[density]
spec = "uniform:value=0.01"

[density.ring]
centre = [5.0, 5.0]
sigma2 = 0.05
peak = 1.0
floor = 0.001
r0 = 0.2
grow = 1.0

[[density.triggers]]
at = 0.0
radius = 3.0

[[density.triggers]]
at = 1.0
radius = 2.0

[controller]
kind = "fl"

[controller.bgf]
k0 = 1.0

[output]
record_every = 3
"#;

fn small() -> Scenario {
    Scenario::from_toml(SMALL, "SMALL").unwrap()
}

#[test]
fn paper_preset_is_section_v_with_the_printed_gains() {
    let s = presets::preset("paper").unwrap();
    assert_eq!(s.agents.count, 5);
    assert_eq!(
        (s.world.x1 - s.world.x0, s.world.y1 - s.world.y0),
        (10.0, 10.0)
    );
    assert_eq!((s.duration, s.dt), (120.0, 0.01));
    let at: Vec<f64> = s.density.triggers.iter().map(|t| t.at).collect();
    let radii: Vec<f64> = s.density.triggers.iter().map(|t| t.radius).collect();
    assert_eq!(at, [0.0, 30.0, 60.0, 90.0]);
    assert_eq!(radii, [3.5, 2.0, 3.0, 2.5]);
    let ring = s.density.ring.unwrap();
    assert_eq!(
        (ring.sigma2, ring.peak, ring.floor, ring.r0, ring.grow),
        (0.05, 1.0, 0.001, 0.2, 10.0)
    );
    assert_eq!(s.controller.kind, ControllerKind::Bgf);
    assert_eq!(s.controller.bgf, BgfParams::default());
    assert_eq!(s.controller.shaping, Shaping::default());
    let b = BgfParams::default();
    assert_eq!(
        (b.chi0, b.p0, b.r, b.lambda_f, b.k0, b.lambda0, b.eta),
        (0.1, [0.01, 0.2], [1.0, 1.0], 1e-4, 0.1, 10.0, 3.0)
    );
    assert_eq!(
        (
            s.controller.shaping.s,
            s.controller.shaping.xi,
            s.controller.shaping.kd
        ),
        (1.0, 0.01, [0.4, 0.4])
    );
    assert_eq!(
        (s.controller.baseline.gamma, s.controller.baseline.lambda),
        (1.6, 0.4)
    );

    // The ring grows from 0.2 m to 3.5 m over 10 s, then each trigger restarts it.
    let d = s.density().unwrap();
    let on_ring = |t: f64, r: f64| d.at(t).value(DVec2::new(5.0 + r, 5.0));
    assert!((on_ring(5.0, 0.2 + 3.3 * 0.5) - 1.001).abs() < 1e-12);
    assert!((on_ring(20.0, 3.5) - 1.001).abs() < 1e-12);
    assert!((on_ring(35.0, 0.2 + 1.8 * 0.5) - 1.001).abs() < 1e-12);
    assert!((on_ring(119.0, 2.5) - 1.001).abs() < 1e-12);
    assert_eq!(s.trigger_times(), [0.0, 30.0, 60.0, 90.0]);

    let t = presets::preset("paper-tuned").unwrap();
    assert_eq!(t.controller.bgf, BgfParams::tuned());
    assert_eq!(
        (
            t.controller.bgf.r,
            t.controller.bgf.k0,
            t.controller.bgf.p0,
            t.controller.bgf.lambda_f
        ),
        ([100.0, 100.0], 1.0, [0.5, 0.5], 10.0)
    );
    assert_eq!(
        Scenario {
            name: s.name.clone(),
            controller: s.controller,
            ..t
        },
        s
    );

    let w = presets::preset("swarm").unwrap();
    assert_eq!(w.controller.kind, ControllerKind::Lloyd);
    assert!(presets::preset("nope").is_err());
}

#[test]
fn scenarios_round_trip_through_toml() {
    let mut all: Vec<Scenario> = presets::NAMES
        .iter()
        .map(|n| presets::preset(n).unwrap())
        .collect();
    all.push(small());
    for s in all {
        let text = s.to_toml();
        let back = Scenario::from_toml(&text, "round trip").unwrap();
        assert_eq!(back, s, "{text}");
    }
}

fn scenario_key(text: &str) -> (Option<String>, String) {
    match Scenario::from_toml(text, "test") {
        Err(Error::Scenario { key, .. }) => (Some(key), String::new()),
        Err(e @ Error::ScenarioFile { .. }) => {
            let msg = e.to_string();
            match e {
                Error::ScenarioFile { key, .. } => (key, msg),
                _ => unreachable!(),
            }
        }
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("accepted:\n{text}"),
    }
}

#[test]
fn unknown_keys_are_errors_naming_the_key() {
    for (section, bogus) in [
        ("name = \"small\"", "speling = 1"),
        ("[agents]", "colour = 2"),
        ("[controller.bgf]", "lambda_ff = 10.0"),
        ("[agents.limits]", "max_v = 1.0"),
        ("[[density.triggers]]", "radios = 1.0"),
    ] {
        let text = SMALL.replacen(section, &format!("{section}\n{bogus}"), 1);
        let key = bogus.split(' ').next().unwrap();
        let (found, msg) = scenario_key(&text);
        assert_eq!(found.as_deref(), Some(key), "{msg}");
        assert!(msg.contains(key), "{msg}");
    }
}

#[test]
fn bad_values_are_errors_naming_the_key() {
    let cases = [
        ("dt = 0.02", "dt = -0.01", "dt"),
        ("dt = 0.02", "dt = nan", "dt"),
        ("duration = 2.0", "duration = inf", "duration"),
        ("count = 3", "count = 0", "agents.count"),
        (
            "gains = [0.7, 1.3]",
            "gains = [0.7, nan]",
            "agents.gains[1]",
        ),
        (
            "[controller.bgf]\nk0 = 1.0",
            "[controller.bgf]\nk0 = nan",
            "controller.bgf.k0",
        ),
        ("sigma2 = 0.05", "sigma2 = -1.0", "density.ring.sigma2"),
        ("at = 1.0", "at = -1.0", "density.triggers[1].at"),
        ("max_u = 3.0", "max_u = 0.0", "agents.limits.max_u"),
        (
            "record_every = 3",
            "record_every = 0",
            "output.record_every",
        ),
        ("[2.0, 2.0, 0.0]", "[2.0, nan, 0.0]", "agents.poses[0][1]"),
        ("width = 32", "width = 0", "grid"),
    ];
    for (from, to, key) in cases {
        assert!(SMALL.contains(from), "{from}");
        let text = SMALL.replacen(from, to, 1);
        let (found, msg) = scenario_key(&text);
        assert_eq!(found.as_deref(), Some(key), "{to}: {msg}");
        let e = Scenario::from_toml(&text, "test").unwrap_err().to_string();
        assert!(e.contains(key), "{e}");
    }
    // A missing key is named by the parser.
    let e = Scenario::from_toml(&SMALL.replacen("duration = 2.0", "", 1), "t").unwrap_err();
    assert!(e.to_string().contains("duration"), "{e}");
    // Overrides are validated the same way.
    let mut s = small();
    let e = s
        .apply(&Overrides {
            dt: Some(-0.5),
            ..Default::default()
        })
        .unwrap_err();
    assert!(
        matches!(e, Error::Scenario { ref key, .. } if key == "dt"),
        "{e}"
    );
}

#[test]
fn placement_is_seeded_and_overrides_apply() {
    let mut s = presets::preset("paper").unwrap();
    let a = s.initial_poses();
    assert_eq!(a, s.initial_poses());
    assert!(a
        .iter()
        .all(|p| p.x >= 0.5 && p.x <= 9.5 && p.y >= 0.5 && p.y <= 9.5));
    s.apply(&Overrides {
        seed: Some(2),
        ..Default::default()
    })
    .unwrap();
    assert_ne!(a, s.initial_poses());

    let mut m = small();
    m.apply(&Overrides {
        agents: Some(4),
        gains: Some([1.2, 0.9]),
        grid: Some(48),
        controller: Some(ControllerKind::Baseline),
        ..Default::default()
    })
    .unwrap();
    assert_eq!((m.agents.count, m.initial_poses().len()), (4, 4));
    assert!(m.agents.poses.is_none() && m.agents.agent_gains.is_none());
    assert_eq!(m.gains_of(3), DVec2::new(1.2, 0.9));
    assert_eq!((m.grid.width, m.grid.height), (48, 48));
    assert_eq!(small().gains_of(2), DVec2::new(1.3, 0.7));
}

fn args_for(path: &std::path::Path, out: &std::path::Path) -> ScenarioArgs {
    ScenarioArgs {
        scenario: Some(path.to_path_buf()),
        backend: Backend::Cpu,
        out: Some(out.to_path_buf()),
        ..Default::default()
    }
}

#[test]
fn run_writes_metrics_and_summary() {
    let dir = temp_dir("run");
    let file = dir.join("small.toml");
    std::fs::write(&file, SMALL).unwrap();
    let out = dir.join("out");
    let args = RunArgs {
        scenario: args_for(&file, &out),
        controller: Some(ControllerKind::Bgf),
    };
    let mut printed = Vec::new();
    run_cmd::run(&args, &mut printed).unwrap();
    let printed = String::from_utf8(printed).unwrap();
    assert!(
        printed.contains("bgf") && printed.contains("integral"),
        "{printed}"
    );

    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    let mut expected = vec!["t", "J", "mass_total", "consensus_error"]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
    for k in 0..3 {
        for c in [
            "e", "psi", "u", "w", "ahat1", "ahat2", "aerr", "x", "y", "phi",
        ] {
            expected.push(format!("{c}_{k}"));
        }
    }
    assert_eq!(header, expected.join(","));
    let rows: Vec<&str> = lines.collect();
    assert_eq!(
        rows.len(),
        100usize.div_ceil(3),
        "100 steps, every 3rd recorded"
    );
    let first: Vec<f64> = rows[0].split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(first.len(), expected.len());
    assert_eq!(
        (first[0], first[4 + 7], first[4 + 8]),
        (0.0, 2.0, 2.0),
        "t, x_0, y_0"
    );
    let second: Vec<f64> = rows[1].split(',').map(|v| v.parse().unwrap()).collect();
    assert!((second[0] - 0.06).abs() < 1e-12);
    // Agent 2 has b = (1.3, 0.7): a = (1/1.3, 1/0.7); a_hat starts at (1, 1).
    let aerr2 = first[4 + 20 + 6];
    assert!((aerr2 - (DVec2::ONE - DVec2::new(1.0 / 1.3, 1.0 / 0.7)).length()).abs() < 1e-12);
    // Limits hold in the applied commands.
    for r in &rows {
        let v: Vec<f64> = r.split(',').map(|v| v.parse().unwrap()).collect();
        for k in 0..3 {
            assert!(v[4 + 10 * k + 2].abs() <= 3.0 && v[4 + 10 * k + 3].abs() <= 6.0);
        }
    }

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "adapter",
        "triggers",
        "integral_e2",
        "final_max_aerr",
        "final_consensus_error",
        "wall_time_s",
        "steps_per_second",
    ] {
        assert!(json.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(
        json["adapter"].as_str().unwrap(),
        "cpu (f64 reference, rayon)"
    );
    assert_eq!(json["scenario"]["controller"]["kind"], "bgf");
    let triggers = json["triggers"].as_array().unwrap();
    assert_eq!(triggers.len(), 2);
    assert_eq!(
        (triggers[0]["at"].as_f64(), triggers[0]["until"].as_f64()),
        (Some(0.0), Some(1.0))
    );
    let sum: f64 = triggers
        .iter()
        .map(|t| t["integral_e2"].as_f64().unwrap())
        .sum();
    assert!((sum - json["integral_e2"].as_f64().unwrap()).abs() < 1e-9);
    // The scenario as run parses back.
    let again = Scenario::load(&out.join("scenario.toml")).unwrap();
    assert_eq!(again.controller.kind, ControllerKind::Bgf);
}

#[test]
fn compare_runs_each_controller_into_its_own_directory() {
    let dir = temp_dir("compare");
    let file = dir.join("small.toml");
    std::fs::write(&file, SMALL).unwrap();
    let out = dir.join("cmp");
    let args = CompareArgs {
        controllers: vec![
            ControllerKind::Fl,
            ControllerKind::Bgf,
            ControllerKind::Baseline,
        ],
        scenario: args_for(&file, &out),
    };
    let mut printed = Vec::new();
    compare::run(&args, &mut printed).unwrap();
    let printed = String::from_utf8(printed).unwrap();
    let header = printed.lines().nth(1).unwrap();
    assert!(
        header.contains("fl") && header.contains("bgf") && header.contains("baseline"),
        "{printed}"
    );
    let overlay = image::open(out.join("plots").join("compare_distance_errors.png")).unwrap();
    assert!(overlay.width() > 100);
    for name in ["fl", "bgf", "baseline"] {
        assert!(out.join(name).join("metrics.csv").exists());
        let json = std::fs::read_to_string(out.join(name).join("summary.json")).unwrap();
        assert!(json.contains(&format!("\"controller\": \"{name}\"")));
    }
}

#[test]
fn default_command_is_the_paper_preset_with_bgf_into_out() {
    let args = RunArgs::default();
    let s = args.scenario.load(args.controller).unwrap();
    assert_eq!(s, presets::preset("paper").unwrap());
    assert_eq!(s.controller.kind, ControllerKind::Bgf);
    assert_eq!(args.scenario.out_dir(&s), PathBuf::from("out"));
    assert_eq!(args.scenario.backend, Backend::Auto);
}

#[test]
fn cli_errors_are_one_line_and_nonzero() {
    let exe = env!("CARGO_BIN_EXE_swarmcover");
    let dir = temp_dir("cli");
    for (extra, key) in [
        (vec!["--dt", "-0.01"], "dt"),
        (vec!["--agents", "0"], "agents.count"),
        (vec!["--gains", "1,nan"], "agents.gains[1]"),
        (vec!["--preset", "nope"], "preset"),
    ] {
        let out = std::process::Command::new(exe)
            .arg("run")
            .args(&extra)
            .args(["--backend", "cpu", "--out"])
            .arg(dir.join("o"))
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(key), "{err}");
    }
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, SMALL.replacen("[agents]", "[agents]\nwheels = 3", 1)).unwrap();
    let out = std::process::Command::new(exe)
        .arg("run")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("wheels"), "{err}");
}
