//! `swarmcover bench`: the table's shape, the JSON, and one-line errors for bad flags.

use std::process::Command;

fn bench(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .arg("bench")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

#[test]
fn prints_one_row_per_grid_and_agent_count() {
    let (code, out, err) = bench(&[
        "--backend",
        "cpu",
        "--grid",
        "32,40x24",
        "--agents",
        "3,10",
        "--repeats",
        "2",
    ]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<&str> = out.lines().filter(|l| l.starts_with('|')).collect();
    assert_eq!(
        rows[0],
        "| backend | grid | N | ms/step | Mcells/s | steps |"
    );
    assert_eq!(rows.len(), 2 + 4);
    let mut seen = Vec::new();
    for r in &rows[2..] {
        let f: Vec<&str> = r.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(f.len(), 6, "{r}");
        assert!(f[0].starts_with("cpu"), "{r}");
        let ms: f64 = f[3].parse().unwrap();
        let rate: f64 = f[4].parse().unwrap();
        assert!(ms > 0.0 && rate > 0.0, "{r}");
        assert_eq!(f[5], "2");
        seen.push((f[1].to_string(), f[2].to_string()));
    }
    assert_eq!(
        seen,
        [
            ("32x32", "3"),
            ("32x32", "10"),
            ("40x24", "3"),
            ("40x24", "10")
        ]
        .map(|(g, n)| (g.to_string(), n.to_string()))
    );
    // One progress line per configuration on stderr.
    assert_eq!(err.lines().filter(|l| l.starts_with("bench: ")).count(), 4);
}

#[test]
fn json_has_one_result_per_configuration() {
    let (code, out, err) = bench(&[
        "--backend",
        "cpu",
        "--grid",
        "16",
        "--agents",
        "1,4",
        "--repeats",
        "3",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let rs = v["results"].as_array().unwrap();
    assert_eq!(rs.len(), 2);
    for (r, n) in rs.iter().zip([1, 4]) {
        assert_eq!(r["n"], n);
        assert_eq!(r["width"], 16);
        assert_eq!(r["samples_ms"].as_array().unwrap().len(), 3);
        assert!(r["ms_per_step"].as_f64().unwrap() > 0.0);
        assert!(r["skipped"].is_null());
    }
}

#[test]
fn batch_rows_time_all_worlds_together_and_report_world_steps() {
    let (code, out, err) = bench(&[
        "--backend",
        "cpu",
        "--grid",
        "16,24",
        "--agents",
        "3",
        "--repeats",
        "2",
        "--batch",
        "4",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let rs = v["results"].as_array().unwrap();
    assert_eq!(rs.len(), 2);
    for (r, w) in rs.iter().zip([16, 24]) {
        assert_eq!((r["width"].as_u64(), r["n"].as_u64()), (Some(w), Some(3)));
        assert_eq!(r["batch"], 4);
        assert!(r["skipped"].is_null(), "{r}");
        let ms = r["ms_per_step"].as_f64().unwrap();
        let wps = r["world_steps_per_s"].as_f64().unwrap();
        // Four worlds per timed call: world-steps per second is 4 over the call's median time.
        assert!((wps - 4.0 / (ms * 1e-3)).abs() <= 1e-9 * wps, "{r}");
        let cells = r["mcells_per_s"].as_f64().unwrap();
        assert!(
            (cells - (4 * w * w) as f64 / (ms * 1e-3) / 1e6).abs() <= 1e-9 * cells,
            "{r}"
        );
    }
    assert!(err.contains("x 4 worlds"), "{err}");
}

#[test]
fn a_config_over_budget_is_skipped_with_a_note_and_larger_ones_are_not_run() {
    let (code, out, err) = bench(&[
        "--backend",
        "cpu",
        "--grid",
        "64,128",
        "--agents",
        "2",
        "--budget",
        "1e-9",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("| skipped |"), "{out}");
    assert!(out.contains("over the 0.000000001 s budget"), "{out}");
    assert!(
        out.contains("not run: 64x64 with N = 2 already exceeded"),
        "{out}"
    );
}

#[test]
fn bad_flags_are_one_line_errors() {
    for args in [
        &["--grid", "0"][..],
        &["--grid", "abc"],
        &["--grid", "64,"],
        &["--agents", "0"],
        &["--agents", "5,x"],
        &["--repeats", "0"],
        &["--budget", "-1"],
        &["--time-step", "-1"],
        &["--time-step", "nan"],
        &["--density", "gauss:cx=1"],
        &["--world", "0,0,1"],
        &["--backend", "tpu"],
        &["--positions", "/nonexistent/agents.csv"],
        &["--batch", "0"],
    ] {
        let backend: &[&str] = if args.contains(&"--backend") {
            &[]
        } else {
            &["--backend", "cpu"]
        };
        let (code, out, err) = bench(&[backend, args].concat());
        assert_ne!(code, 0, "{args:?} should fail");
        assert!(out.is_empty(), "{args:?} printed {out}");
        assert!(!err.trim().is_empty(), "{args:?}");
        if backend.is_empty() {
            assert!(err.contains("tpu"), "{err}");
        } else {
            assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        }
    }
}

#[test]
fn gpu_without_an_adapter_is_an_error_not_an_empty_table() {
    let run = |backend: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_swarmcover"))
            .args([
                "bench",
                "--backend",
                backend,
                "--grid",
                "16",
                "--agents",
                "2",
            ])
            .args(["--repeats", "1"])
            .env("WGPU_ADAPTER_NAME", "no-such-adapter")
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8(out.stdout).unwrap(),
            String::from_utf8(out.stderr).unwrap(),
        )
    };
    let (code, out, err) = run("gpu");
    assert_ne!(code, 0, "{out}");
    assert!(out.is_empty(), "{out}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("no GPU adapter") && err.contains("no-such-adapter"),
        "{err}"
    );
    // `all` still times the CPU and lists the GPU as skipped.
    let (code, out, err) = run("all");
    assert_eq!(code, 0, "{err}");
    assert!(out.lines().any(|l| l.starts_with("| cpu")), "{out}");
    assert!(out.contains("no GPU adapter"), "{out}");
}

/// GPU rows report one submit and one read-back per timed step, and 24 bytes per agent (20
/// without costs) beside the 16-byte queue header; CPU rows report no traffic.
#[test]
fn gpu_rows_report_one_submit_and_readback_per_step() {
    for (flag, per_agent) in [(None, 24.0), (Some("--no-costs"), 20.0)] {
        let mut args = vec![
            "--backend",
            "all",
            "--grid",
            "48",
            "--agents",
            "10,200",
            "--repeats",
            "3",
            "--no-neighbours",
            "--json",
        ];
        args.extend(flag);
        let (code, out, err) = bench(&args);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["costs"], flag.is_none());
        for r in v["results"].as_array().unwrap() {
            if r["backend"] == "cpu" {
                assert!(r["submits_per_step"].is_null(), "{r}");
                continue;
            }
            if r["skipped"].is_string() {
                continue; // no adapter here
            }
            assert_eq!(r["submits_per_step"].as_f64(), Some(1.0), "{r}");
            assert_eq!(r["readbacks_per_step"].as_f64(), Some(1.0), "{r}");
            let n = r["n"].as_f64().unwrap();
            let bytes = r["readback_bytes_per_agent"].as_f64().unwrap();
            assert!(
                bytes >= per_agent && bytes <= per_agent + 16.0 / n,
                "{bytes} bytes per agent: {r}"
            );
            // One fused pass over the grid (the static density was evaluated in the
            // warm-up): brute force writes labels and reads Psi (8 bytes a cell), the tree
            // query also reads its hint (12); the few queued cells add a little.
            assert_eq!(r["grid_passes_per_step"].as_f64(), Some(1.0), "{r}");
            let per_cell = r["grid_bytes_per_cell"].as_f64().unwrap();
            let least = if n <= 32.0 { 8.0 } else { 12.0 };
            assert!(
                per_cell >= least && per_cell < least + 2.0,
                "{per_cell} grid bytes per cell: {r}"
            );
        }
    }
}

#[test]
fn a_moving_density_is_evaluated_in_the_first_pass_unless_asked_apart() {
    // A growing ring at a new instant every timed step: every step evaluates it, in the
    // exact labelling's first pass (one pass over the grid), or by its own pass.
    let density = "ring:cx=5,cy=5,r0=0.2,r1=4,t0=0,T=100,sigma2=0.05,peak=1,floor=0.001";
    for (flag, passes) in [(None, 1.0), (Some("--separate-density"), 2.0)] {
        let mut args = vec![
            "--backend",
            "all",
            "--grid",
            "40",
            "--agents",
            "5,100",
            "--repeats",
            "2",
            "--no-neighbours",
            "--density",
            density,
            "--time-step",
            "0.5",
            "--json",
        ];
        args.extend(flag);
        let (code, out, err) = bench(&args);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        for r in v["results"].as_array().unwrap() {
            if r["backend"] == "cpu" || r["skipped"].is_string() {
                continue; // no adapter here
            }
            assert_eq!(
                r["grid_passes_per_step"].as_f64(),
                Some(passes),
                "{flag:?}: {r}"
            );
        }
    }
}
