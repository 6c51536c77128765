//! Runs never lose or corrupt files: the library's run orchestration (`sim::outputs`) under
//! concurrent runs and write failures, and `compare --force`.

#[path = "common/cli.rs"]
mod cli;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::mpsc;
use swarmcover::sim::outputs::{self, RunHooks, RunOptions};
use swarmcover::{Backend, Error, Scenario};

fn tempdir(name: &str) -> PathBuf {
    cli::tempdir("safety", name)
}

fn small(duration: f64) -> Scenario {
    cli::small_paper(duration, None)
}

fn options(out: &Path) -> RunOptions {
    RunOptions {
        backend: Backend::Cpu,
        out: Some(out.to_path_buf()),
        ..Default::default()
    }
}

/// Hooks that hold the run at its first step until told to go on.
struct Gate {
    started: mpsc::Sender<()>,
    go: mpsc::Receiver<()>,
    steps: u64,
}

impl RunHooks for Gate {
    fn progress(&mut self, done: u64, _total: u64) {
        if done == 1 {
            self.started.send(()).unwrap();
            self.go.recv().unwrap();
        }
        self.steps = done;
    }
}

#[test]
fn two_runs_into_one_directory_at_once_one_is_refused_and_the_other_is_whole() {
    let out = tempdir("threads").join("run");
    let (started_tx, started_rx) = mpsc::channel();
    let (go_tx, go_rx) = mpsc::channel();
    let first = {
        let out = out.clone();
        std::thread::spawn(move || {
            let mut gate = Gate {
                started: started_tx,
                go: go_rx,
                steps: 0,
            };
            outputs::run(small(0.5), &options(&out), &mut gate)
        })
    };
    // The first run holds the directory mid-run (one metrics row written).
    started_rx.recv().unwrap();
    let second = {
        let out = out.clone();
        std::thread::spawn(move || outputs::run(small(0.5), &options(&out), &mut outputs::NoHooks))
            .join()
            .unwrap()
    };
    match second {
        Err(Error::OutputLocked { dir, holder }) => {
            assert_eq!(dir, out.display().to_string());
            assert!(
                holder.contains(&format!("pid {}", std::process::id())),
                "{holder}"
            );
        }
        other => panic!("the second run was not refused: {other:?}"),
    }
    go_tx.send(()).unwrap();
    let outcome = first.join().unwrap().unwrap();
    assert!(!outcome.summary.interrupted);
    assert_eq!(outcome.summary.steps, 50);
    // One run's rows only: a header and one row per step, times strictly increasing.
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let t: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(t.len(), 50);
    assert!(t.windows(2).all(|w| w[1] > w[0]), "{t:?}");
    assert_eq!(csv.lines().filter(|l| l.starts_with("t,")).count(), 1);
}

#[test]
fn a_write_error_mid_run_leaves_no_partial_file_under_a_final_name() {
    let tmp = tempdir("full");
    let out = tmp.join("run");
    // A file-size limit makes writing metrics.csv fail part-way (EFBIG, as a full disk
    // would fail it): ~1 kB per row, 200 rows, 32 kB allowed. SIGXFSZ is ignored so that the
    // write returns the error instead of killing the process.
    let output = Command::new("sh")
        .arg("-c")
        .arg("trap '' XFSZ; ulimit -f 64; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_swarmcover"))
        .args([
            "run",
            "--preset",
            "paper",
            "--grid",
            "32",
            "--duration",
            "2",
        ])
        .args([
            "--backend",
            "cpu",
            "--frame-size",
            "64x48",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("metrics.csv"), "{err}");

    // metrics.csv is absent (its writing failed), not half a row under its final name.
    assert!(!out.join("metrics.csv").exists());
    assert!(!out.join("summary.json").exists());
    let mut seen = Vec::new();
    for dir in [out.clone(), out.join("frames")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            assert!(!name.ends_with(".tmp"), "temporary file left: {name}");
            if p.is_file() {
                seen.push(name.clone());
            }
            if name.ends_with(".png") {
                image::open(&p).unwrap_or_else(|e| panic!("{name} is not whole: {e}"));
            }
        }
    }
    // What was written whole is kept: the scenario, the frames so far, the manifest.
    swarmcover::Scenario::load(&out.join("scenario.toml")).unwrap();
    assert!(seen.iter().any(|n| n.starts_with("frame_")), "{seen:?}");
    let manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join(".swarmcover-manifest.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(manifest["state"], "failed");
    let files = manifest["files"].as_array().unwrap();
    assert!(files.iter().all(|f| f != "metrics.csv"), "{files:?}");
    assert!(files.iter().any(|f| f == "scenario.toml"), "{files:?}");

    // And --force then clears exactly that run's files.
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let again = Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .args([
            "run",
            "--preset",
            "paper",
            "--grid",
            "32",
            "--duration",
            "1",
        ])
        .args([
            "--backend",
            "cpu",
            "--no-frames",
            "--quiet",
            "--force",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert!(
        !out.join("frames").exists(),
        "the failed run's frames were recorded"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
}

#[test]
fn compare_force_keeps_the_users_files() {
    let out = tempdir("compare").join("cmp");
    let compare = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_swarmcover"))
            .args(["compare", "--controllers", "fl,bgf", "--preset", "paper"])
            .args([
                "--grid",
                "32",
                "--duration",
                "1",
                "--backend",
                "cpu",
                "--no-frames",
            ])
            .args(["--quiet", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let first = compare(&[]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let overlay = out.join("plots/compare_distance_errors.png");
    assert!(overlay.is_file());
    let refused = compare(&[]);
    assert!(!refused.status.success());
    let mine = ["plots/mine/notes.txt", "fl/plots/mine.txt", "notes.txt"];
    std::fs::create_dir_all(out.join("plots/mine")).unwrap();
    for f in mine {
        std::fs::write(out.join(f), "mine").unwrap();
    }
    let forced = compare(&["--force"]);
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    for f in mine {
        assert_eq!(std::fs::read_to_string(out.join(f)).unwrap(), "mine", "{f}");
    }
    image::open(&overlay).unwrap();
    image::open(out.join("bgf/plots/distance_errors.png")).unwrap();
}

/// Hooks that ask the run to stop after `after` steps and record the progress reports.
struct StopAfter {
    after: u64,
    seen: Vec<(u64, u64)>,
    finished: bool,
}

impl RunHooks for StopAfter {
    fn progress(&mut self, done: u64, total: u64) {
        self.seen.push((done, total));
    }
    fn stop_requested(&mut self) -> bool {
        self.seen
            .last()
            .is_some_and(|&(done, _)| done >= self.after)
    }
    fn finished(&mut self) {
        self.finished = true;
    }
}

#[test]
fn a_stop_request_ends_the_run_between_steps_with_every_output_written() {
    let out = tempdir("stop").join("run");
    let mut hooks = StopAfter {
        after: 10,
        seen: Vec::new(),
        finished: false,
    };
    let mut opts = options(&out);
    opts.frames = Some(outputs::FrameSettings {
        width: 40,
        height: 30,
        ..Default::default()
    });
    let outcome = outputs::run(small(1.0), &opts, &mut hooks).unwrap();
    assert!(hooks.finished);
    assert_eq!(
        hooks.seen,
        (0..=10).map(|d| (d, 100)).collect::<Vec<_>>(),
        "progress before every step, and the stop asked before the 11th"
    );
    let s = &outcome.summary;
    assert!(s.interrupted);
    assert_eq!(s.steps, 10);
    assert!((s.time_reached - 0.1).abs() < 1e-12, "{}", s.time_reached);
    // Steps 0, 4 and 8 drew frames (25 per simulated second at dt = 0.01 s).
    assert_eq!(outcome.frames, 3);
    let on_disk: swarmcover::sim::summary::Summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    // (Compared field by field: serde_json's default parser may round the last bit.)
    assert_eq!(
        (on_disk.interrupted, on_disk.time_reached, on_disk.steps),
        (true, s.time_reached, 10)
    );
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 10);
    assert_eq!(
        Scenario::load(&out.join("scenario.toml")).unwrap(),
        s.scenario
    );
    for f in swarmcover::plots::Figure::ALL {
        image::open(out.join("plots").join(f.file_name())).unwrap();
    }
    let m = outputs::Manifest::read(&out).unwrap().unwrap();
    assert_eq!(m.state, outputs::RunState::Interrupted);
    assert_eq!(m.frames, 3);
}

#[cfg(unix)]
#[test]
fn the_video_appears_under_its_name_only_when_ffmpeg_succeeded() {
    use std::os::unix::fs::PermissionsExt;
    use swarmcover::render::{assemble_video, VideoOutcome};
    let tmp = tempdir("video");
    let out = tmp.join("run");
    std::fs::create_dir_all(out.join("frames")).unwrap();
    image::RgbaImage::new(4, 4)
        .save(out.join("frames/frame_00000.png"))
        .unwrap();
    // A stand-in ffmpeg: writes half a video to its last argument, then succeeds or fails.
    let bin = tmp.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let fake = |code: i32| {
        let script = format!(
            "#!/bin/sh\nfor a in \"$@\"; do last=\"$a\"; done\n\
             case \"$*\" in *'-f mp4'*) ;; *) exit 3;; esac\n\
             printf 'half a video' > \"$last\"\nexit {code}\n"
        );
        let p = bin.join("ffmpeg");
        std::fs::write(&p, script).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    };
    let leftovers = || {
        std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect::<Vec<_>>()
    };
    fake(1);
    let e = assemble_video(&out, Some(bin.as_os_str())).unwrap_err();
    assert!(e.to_string().contains("ffmpeg failed"), "{e}");
    assert!(
        !out.join("run.mp4").exists(),
        "a failed video left under its name"
    );
    assert!(leftovers().is_empty(), "{:?}", leftovers());
    fake(0);
    match assemble_video(&out, Some(bin.as_os_str())).unwrap() {
        VideoOutcome::Written(p) => assert_eq!(p, out.join("run.mp4")),
        other => panic!("{other:?}"),
    }
    assert_eq!(
        std::fs::read_to_string(out.join("run.mp4")).unwrap(),
        "half a video"
    );
    assert!(leftovers().is_empty(), "{:?}", leftovers());
}

#[test]
fn a_run_refused_before_it_writes_leaves_nothing_behind() {
    let tmp = tempdir("refused");
    let bin = env!("CARGO_BIN_EXE_swarmcover");
    // The engine is refused (the memory estimate): no directory, no lock file.
    let fresh = tmp.join("fresh");
    let out = Command::new(bin)
        .args(["run", "--grid", "8192", "--no-frames", "--quiet", "--out"])
        .arg(&fresh)
        .env("SWARMCOVER_MEMORY_LIMIT", "1G")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs about"));
    assert!(!fresh.exists(), "a refused run left {}", fresh.display());
    // A directory that holds someone's files is refused; it gets no lock file either.
    let theirs = tmp.join("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::write(theirs.join("notes.txt"), "mine").unwrap();
    let out = Command::new(bin)
        .args(["run", "--grid", "32", "--no-frames", "--quiet", "--out"])
        .arg(&theirs)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let left: Vec<_> = std::fs::read_dir(&theirs)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, ["notes.txt"]);
    // After a run, the lock file stays (it is the run's bookkeeping) and a refused second
    // run into the same directory keeps it.
    let done = tmp.join("done");
    let run = |args: &[&str]| {
        Command::new(bin)
            .args([
                "run",
                "--grid",
                "32",
                "--duration",
                "0.2",
                "--no-frames",
                "--quiet",
            ])
            .args(args)
            .arg("--out")
            .arg(&done)
            .output()
            .unwrap()
    };
    assert!(run(&[]).status.success());
    assert!(!run(&[]).status.success());
    assert!(done.join(".swarmcover.lock").exists());
    assert!(done.join("summary.json").exists());
}
