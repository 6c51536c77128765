//! `swarmcover run` end to end: frames, plots, the output-directory guard (`--force` and the
//! manifest, the lock), and SIGINT / SIGTERM.

#[path = "common/cli.rs"]
mod cli;

use std::path::Path;
use std::process::{Command, Stdio};

use cli::swarmcover;

fn tiny_run(out: &Path, extra: &[&str]) -> std::process::Output {
    swarmcover()
        .args([
            "run",
            "--preset",
            "paper",
            "--grid",
            "32",
            "--duration",
            "2",
            "--backend",
            "cpu",
            "--frame-size",
            "64x48",
            "--quiet",
        ])
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

fn pngs(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

#[test]
fn a_run_writes_frames_and_plots_and_guards_its_directory() {
    let tmp = tempdir("outputs");
    let out = tmp.join("run");
    let first = tiny_run(&out, &[]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    // 2 s at dt = 0.01 s and 25 frames per simulated second.
    let frames = pngs(&out.join("frames"));
    assert_eq!(frames.len(), 50);
    for f in [&frames[0], &frames[49]] {
        let img = image::open(f).unwrap();
        assert_eq!((img.width(), img.height()), (64, 48));
    }
    for plot in [
        "distance_errors",
        "angular_errors",
        "estimation_errors",
        "coverage_cost",
    ] {
        let img = image::open(out.join("plots").join(format!("{plot}.png"))).unwrap();
        assert!(img.width() > 100, "{plot}");
    }
    assert!(out.join("summary.json").exists() && out.join("metrics.csv").exists());

    let again = tiny_run(&out, &["--frames-every", "10"]);
    assert!(!again.status.success());
    let err = String::from_utf8_lossy(&again.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("--force"), "{err}");

    let forced = tiny_run(&out, &["--frames-every", "10", "--force"]);
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    assert_eq!(
        pngs(&out.join("frames")).len(),
        20,
        "stale frames must be gone"
    );

    // --force replaces only the files a run recorded: the user's own files stay, in every
    // folder, and the run goes on.
    let mine = [
        "notes.txt",
        "plots/mine/notes.txt",
        "frames/keep.txt",
        "frames/frame_notes.txt",
    ];
    std::fs::create_dir_all(out.join("plots/mine")).unwrap();
    for f in mine {
        std::fs::write(out.join(f), format!("mine: {f}")).unwrap();
    }
    let refused = tiny_run(&out, &[]);
    assert!(!refused.status.success(), "a run's directory is guarded");
    let kept = tiny_run(&out, &["--force", "--frames-every", "25"]);
    assert!(
        kept.status.success(),
        "{}",
        String::from_utf8_lossy(&kept.stderr)
    );
    for f in mine {
        assert_eq!(
            std::fs::read_to_string(out.join(f)).unwrap(),
            format!("mine: {f}"),
            "{f} was touched"
        );
    }
    let names: Vec<String> = pngs(&out.join("frames"))
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names.len(),
        8 + 2,
        "8 new frames and the user's two files: {names:?}"
    );
    let manifest = manifest(&out);
    assert_eq!(manifest["state"], "complete");
    assert_eq!(manifest["frames"], 8);
    let files: Vec<&str> = manifest["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert!(files.contains(&"metrics.csv") && files.contains(&"plots/coverage_cost.png"));
    assert!(!files
        .iter()
        .any(|f| f.contains("notes") || f.contains("keep")));

    // A file at an output's name that no run recorded is never replaced, even with --force.
    let foreign = tmp.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("summary.json"), "my own summary").unwrap();
    let r = tiny_run(&foreign, &["--force", "--no-frames"]);
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("summary.json") && err.contains("recorded"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(foreign.join("summary.json")).unwrap(),
        "my own summary"
    );
    assert!(!foreign.join("metrics.csv").exists());

    let none = tmp.join("noframes");
    let r = tiny_run(&none, &["--no-frames"]);
    assert!(r.status.success());
    assert!(!none.join("frames").exists() && none.join("plots").exists());
}

/// Starts a long run (`extra` added) into `out` and waits until `ready(out)`.
fn long_run(out: &Path, extra: &[&str], ready: impl Fn(&Path) -> bool) -> std::process::Child {
    let mut child = swarmcover()
        .args([
            "run",
            "--preset",
            "paper",
            "--grid",
            "64",
            "--backend",
            "cpu",
            "--quiet",
        ])
        .args(extra)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while !ready(out) {
        if child.try_wait().unwrap().is_some() {
            let output = child.wait_with_output().unwrap();
            panic!("the run ended: {}", String::from_utf8_lossy(&output.stderr));
        }
        assert!(start.elapsed().as_secs() < 120, "the run never got going");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child
}

fn signal(child: &std::process::Child, name: &str) {
    let status = Command::new("kill")
        .args([&format!("-{name}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
}

fn manifest(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join(".swarmcover-manifest.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// What an interrupted run must leave: a summary saying so, the scenario, plots, and
/// metrics rows (one every `every` steps) up to the time reached.
fn assert_interrupted_outputs(out: &Path, every: u64) {
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], true);
    let reached = summary["time_reached"].as_f64().unwrap();
    let scenario = swarmcover::Scenario::load(&out.join("scenario.toml")).unwrap();
    assert!(reached > 0.0 && reached < scenario.duration, "{reached}");
    let steps = summary["steps"].as_u64().unwrap();
    assert!((steps as f64 * 0.01 - reached).abs() < 1e-9);
    for plot in ["distance_errors", "coverage_cost"] {
        image::open(out.join("plots").join(format!("{plot}.png"))).unwrap();
    }
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(csv.ends_with('\n'));
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(
        rows.len() as u64,
        steps.div_ceil(every),
        "one whole row per recorded step"
    );
    let width = csv.lines().next().unwrap().split(',').count();
    assert!(rows.iter().all(|r| r.split(',').count() == width));
    assert_eq!(manifest(out)["state"], "interrupted");
}

#[test]
fn ctrl_c_stops_cleanly_and_still_writes_summary_scenario_and_plots() {
    let tmp = tempdir("interrupt");
    let out = tmp.join("run");
    let frames = out.join("frames");
    let child = long_run(
        &out,
        &["--duration", "120", "--frame-size", "96x96"],
        |_| std::fs::read_dir(&frames).map_or(0, |d| d.count()) >= 5,
    );
    signal(&child, "INT");
    let output = child.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(130), "SIGINT exits with 130");
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("interrupted at t =") && err.contains("SIGINT"),
        "{err}"
    );
    let written = pngs(&frames);
    assert!(written.len() >= 5 && written.len() < 3000);
    for f in &written {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            name.starts_with("frame_") && name.ends_with(".png"),
            "left behind: {name}"
        );
        image::open(f).unwrap_or_else(|e| panic!("{name} is not a whole PNG: {e}"));
    }
    assert_interrupted_outputs(&out, 1);
    assert_eq!(
        manifest(&out)["frames"].as_u64().unwrap(),
        written.len() as u64
    );
    // No temporary file is left anywhere.
    let top: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(top.is_empty(), "{top:?}");
}

#[test]
fn a_second_run_into_a_locked_directory_fails_at_once_and_sigterm_exits_143() {
    let tmp = tempdir("lock");
    let out = tmp.join("run");
    let lock = out.join(".swarmcover.lock");
    let mut first = long_run(
        &out,
        &["--no-frames", "--duration", "3600", "--record-every", "100"],
        |o| o.join("metrics.csv").exists() || o.join(".metrics.csv.tmp").exists(),
    );
    let holder = std::fs::read_to_string(&lock).unwrap();
    assert!(holder.contains(&format!("pid {}", first.id())), "{holder}");

    for extra in [&[][..], &["--force"]] {
        let second = tiny_run(&out, &[&["--no-frames"][..], extra].concat());
        // It returned while the first run still runs: it did not wait for the lock.
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first run ended early"
        );
        assert!(!second.status.success());
        let err = String::from_utf8_lossy(&second.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(&out.display().to_string()), "{err}");
        assert!(err.contains(&format!("pid {}", first.id())), "{err}");
        assert!(err.contains("in use by another swarmcover run"), "{err}");
    }

    signal(&first, "TERM");
    let output = first.wait_with_output().unwrap();
    assert_eq!(output.status.code(), Some(143), "SIGTERM exits with 143");
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.contains("SIGTERM"), "{err}");
    assert_interrupted_outputs(&out, 100);
    // The lock went with its holder.
    let again = tiny_run(&out, &["--no-frames", "--force"]);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
}

fn tempdir(name: &str) -> std::path::PathBuf {
    cli::tempdir("test", name)
}
