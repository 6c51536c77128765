//! `swarmcover run` end to end: frames, plots, the output-directory guard and Ctrl-C.

use std::path::Path;
use std::process::{Command, Stdio};

fn swarmcover() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarmcover"))
}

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

    // --force replaces only a run's own files.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let refused = tiny_run(&out, &["--force"]);
    assert!(!refused.status.success());
    assert!(out.join("notes.txt").exists());

    let none = tmp.join("noframes");
    let r = tiny_run(&none, &["--no-frames"]);
    assert!(r.status.success());
    assert!(!none.join("frames").exists() && none.join("plots").exists());
}

#[test]
fn ctrl_c_stops_cleanly_with_whole_frames() {
    let tmp = tempdir("interrupt");
    let out = tmp.join("run");
    let child = swarmcover()
        .args([
            "run",
            "--preset",
            "paper",
            "--grid",
            "64",
            "--duration",
            "120",
            "--backend",
            "cpu",
            "--frame-size",
            "96x96",
            "--quiet",
        ])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let frames = out.join("frames");
    let start = std::time::Instant::now();
    while std::fs::read_dir(&frames).map_or(0, |d| d.count()) < 5 {
        assert!(start.elapsed().as_secs() < 60, "no frames appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    assert!(!output.status.success());
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.contains("interrupted at t ="), "{err}");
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
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(csv.lines().count() > 1);
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("swarmcover-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
