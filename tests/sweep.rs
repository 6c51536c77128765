//! `swarmcover sweep` end to end: the product and its ids, `--set` errors before anything
//! runs, resuming after an interrupted sweep, `--list`/`--only`/`--index`/`--collect`, a
//! changed definition, and `results.csv` against every run's `summary.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn swarmcover() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarmcover"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarmcover-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A tiny sweep: 2 controllers x 2 seeds x 2 gains = 8 runs of 2 s on a 32^2 grid.
const SWEEP: [&str; 16] = [
    "sweep",
    "--preset",
    "paper",
    "--grid",
    "32",
    "--duration",
    "2",
    "--backend",
    "cpu",
    "--no-frames",
    "--quiet",
    "--controllers",
    "fl,bgf",
    "--seeds",
    "3..4",
    "--set=agents.gains=[0.7,1.3],[1,1]",
];

fn sweep(out: Option<&Path>, extra: &[&str]) -> Output {
    let mut c = swarmcover();
    c.args(SWEEP);
    if let Some(o) = out {
        c.arg("--out").arg(o);
    }
    c.args(extra).output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "status {:?}\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn list() -> Vec<String> {
    ok(&sweep(None, &["--list"]))
        .lines()
        .map(String::from)
        .collect()
}

/// The rows of a CSV with RFC 4180 quoting, as header -> value maps.
fn read_csv(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let split = |line: &str| {
        let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '"' if quoted && chars.peek() == Some(&'"') => {
                    cur.push('"');
                    chars.next();
                }
                '"' => quoted = !quoted,
                ',' if !quoted => out.push(std::mem::take(&mut cur)),
                c => cur.push(c),
            }
        }
        out.push(cur);
        out
    };
    let mut lines = text.lines();
    let header = split(lines.next().unwrap());
    lines
        .map(|l| {
            let v = split(l);
            assert_eq!(v.len(), header.len(), "{l}");
            header.iter().cloned().zip(v).collect()
        })
        .collect()
}

fn manifest_state(run: &Path) -> String {
    let text = std::fs::read_to_string(run.join(".swarmcover-manifest.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["state"].as_str().unwrap().to_string()
}

fn mtime(p: &Path) -> std::time::SystemTime {
    std::fs::metadata(p).unwrap().modified().unwrap()
}

#[test]
fn the_product_has_one_readable_id_per_combination() {
    let ids = list();
    let mut want = Vec::new();
    for c in ["fl", "bgf"] {
        for s in [3, 4] {
            for g in ["0.7_1.3", "1_1"] {
                want.push(format!("{c}-seed{s}-gains{g}"));
            }
        }
    }
    assert_eq!(ids, want);
    // A bare list for an array key is one value: 1 x 1 x 1 run.
    let one = swarmcover()
        .args([
            "sweep",
            "--preset",
            "paper",
            "--set",
            "gains=0.7,1.3",
            "--list",
        ])
        .output()
        .unwrap();
    assert_eq!(ok(&one), "bgf-seed1-gains0.7_1.3\n");
}

#[test]
fn bad_set_keys_and_values_fail_before_anything_runs() {
    let out = tmp("bad");
    for (set, names) in [
        ("agents.colour=1,2", "agents.colour"),
        ("controller.bgf.k0=1,fast", "controller.bgf.k0"),
        ("duration=2,-1", "duration"),
        ("gains=[1,2,3]", "gains"),
        ("dt.half=1", "dt.half"),
        ("agents", "KEY=V1"),
    ] {
        let o = sweep(Some(&out), &["--set", set]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{set}: {err}");
        assert!(err.contains(names), "{set}: {err}");
        assert_eq!(err.lines().count(), 1, "{set}: {err}");
        // The first value of `duration=2,-1` is fine, yet nothing ran.
        assert!(!out.exists(), "{set}: {} was created", out.display());
    }
    let o = swarmcover()
        .args(["sweep", "--preset", "paper", "--seeds", "5..2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--seeds range `5..2` is empty"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_rerun_after_an_interruption_runs_only_the_unfinished_runs() {
    let out = tmp("resume");
    let first = ok(&sweep(Some(&out), &["--jobs", "2"]));
    assert!(first.contains("ran 8, 0 already finished"), "{first}");
    let runs = out.join("runs");
    let ids = list();
    // What a kill leaves: one run whose manifest still says `running`, one never started.
    let killed = runs.join(&ids[2]);
    let text = std::fs::read_to_string(killed.join(".swarmcover-manifest.json")).unwrap();
    std::fs::write(
        killed.join(".swarmcover-manifest.json"),
        text.replace("\"complete\"", "\"running\""),
    )
    .unwrap();
    std::fs::remove_file(killed.join("summary.json")).unwrap();
    std::fs::remove_dir_all(runs.join(&ids[5])).unwrap();
    let before: BTreeMap<String, _> = ids
        .iter()
        .filter(|id| **id != ids[2] && **id != ids[5])
        .map(|id| (id.clone(), mtime(&runs.join(id).join("summary.json"))))
        .collect();
    std::thread::sleep(std::time::Duration::from_millis(20));
    let second = ok(&sweep(Some(&out), &["--jobs", "2"]));
    assert!(second.contains("ran 2, 6 already finished"), "{second}");
    for (id, t) in &before {
        assert_eq!(
            mtime(&runs.join(id).join("summary.json")),
            *t,
            "{id} ran twice"
        );
    }
    for id in &ids {
        assert_eq!(manifest_state(&runs.join(id)), "complete", "{id}");
    }
    let rows = read_csv(&out.join("results.csv"));
    assert_eq!(
        rows.iter().map(|r| &r["id"]).collect::<Vec<_>>(),
        ids.iter().collect::<Vec<_>>()
    );
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn list_only_and_index_cover_the_sweep_once_and_collect_tables_it() {
    let out = tmp("only");
    let ids = list();
    for (k, id) in ids.iter().enumerate() {
        let o = if k % 2 == 0 {
            sweep(Some(&out), &["--only", id])
        } else {
            sweep(Some(&out), &["--index", &k.to_string()])
        };
        let text = ok(&o);
        assert!(text.contains("ran 1, 0 already finished"), "{id}: {text}");
        assert!(
            !out.join("results.csv").exists(),
            "a single run wrote the table"
        );
        let mut present: Vec<String> = std::fs::read_dir(out.join("runs"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        present.sort();
        let mut want = ids[..=k].to_vec();
        want.sort();
        assert_eq!(present, want, "after run {k}");
    }
    // Each run again: nothing to do.
    let again = ok(&sweep(Some(&out), &["--only", &ids[0]]));
    assert!(again.contains("ran 0, 1 already finished"), "{again}");
    let bad = sweep(Some(&out), &["--only", "nosuch"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no run `nosuch`"));
    let collected = ok(&swarmcover()
        .arg("sweep")
        .arg("--collect")
        .arg(&out)
        .output()
        .unwrap());
    assert!(collected.contains("8 of 8 runs"), "{collected}");
    let rows = read_csv(&out.join("results.csv"));
    assert_eq!(
        rows.iter().map(|r| r["id"].clone()).collect::<Vec<_>>(),
        ids
    );
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn the_table_matches_every_runs_summary() {
    let out = tmp("table");
    ok(&sweep(Some(&out), &["--set", "agents=3,4"]));
    let rows = read_csv(&out.join("results.csv"));
    assert_eq!(rows.len(), 16);
    let num = |s: &str| s.parse::<f64>().unwrap();
    for row in &rows {
        let dir = out.join("runs").join(&row["id"]);
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        let sc = &s["scenario"];
        assert_eq!(row["controller"], s["controller"].as_str().unwrap());
        assert_eq!(
            row["controller"],
            sc["controller"]["kind"].as_str().unwrap()
        );
        assert_eq!(num(&row["seed"]), sc["seed"].as_f64().unwrap());
        assert_eq!(num(&row["agents"]), sc["agents"]["count"].as_f64().unwrap());
        let gains: Vec<f64> = sc["agents"]["gains"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| g.as_f64().unwrap())
            .collect();
        let want = if row["agents.gains"] == "[0.7, 1.3]" {
            [0.7, 1.3]
        } else {
            [1.0, 1.0]
        };
        assert_eq!(gains, want, "{}", row["agents.gains"]);
        for key in [
            "integral_e2",
            "final_max_aerr",
            "final_consensus_error",
            "final_max_e",
            "max_abs_u",
            "max_abs_w",
            "reversals",
            "steps",
            "wall_time_s",
        ] {
            assert_eq!(
                num(&row[key]),
                s[key].as_f64().unwrap(),
                "{}: {key}",
                row["id"]
            );
        }
        assert_eq!(row["adapter"], s["adapter"].as_str().unwrap());
        let windows = s["triggers"].as_array().unwrap();
        assert!(!windows.is_empty());
        for (i, w) in windows.iter().enumerate() {
            assert_eq!(
                num(&row[&format!("ise_w{i}")]),
                w["integral_e2"].as_f64().unwrap()
            );
            for (col, key) in [
                ("settling_w", "settling_time"),
                ("settling_hold_w", "settling_time_hold"),
            ] {
                let cell = &row[&format!("{col}{i}")];
                match w[key].as_f64() {
                    Some(t) => assert_eq!(num(cell), t),
                    None => assert_eq!(cell, ""),
                }
            }
        }
    }
    // Distinct parameters made distinct runs.
    let ise: std::collections::BTreeSet<String> =
        rows.iter().map(|r| r["integral_e2"].clone()).collect();
    assert!(ise.len() > 8, "{ise:?}");
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_changed_definition_is_refused_unless_forced() {
    let out = tmp("changed");
    ok(&sweep(Some(&out), &["--only", "fl-seed3-gains1_1"]));
    let run = out
        .join("runs")
        .join("fl-seed3-gains1_1")
        .join("summary.json");
    let t = mtime(&run);
    let o = sweep(Some(&out), &["--dt", "0.02", "--only", "fl-seed3-gains1_1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        err.contains("sweep.toml") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(mtime(&run), t);
    let forced = ok(&sweep(
        Some(&out),
        &["--dt", "0.02", "--only", "fl-seed3-gains1_1", "--force"],
    ));
    assert!(forced.contains("ran 1"), "{forced}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&run).unwrap()).unwrap();
    assert_eq!(s["steps"].as_u64(), Some(100));
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn no_plots_leaves_every_run_without_plots_and_the_table_unchanged() {
    let (plain, bare) = (tmp("plots"), tmp("noplots"));
    ok(&sweep(Some(&plain), &[]));
    ok(&sweep(Some(&bare), &["--no-plots"]));
    for id in list() {
        let with = plain.join("runs").join(&id);
        let without = bare.join("runs").join(&id);
        assert!(
            with.join("plots").is_dir(),
            "{id}: plots missing by default"
        );
        assert!(
            !without.join("plots").exists(),
            "{id}: --no-plots drew plots"
        );
        assert!(without.join("summary.json").is_file(), "{id}: no summary");
        assert_eq!(manifest_state(&without), "complete", "{id}");
        let listed = std::fs::read_to_string(without.join(".swarmcover-manifest.json")).unwrap();
        assert!(
            !listed.contains("plots"),
            "{id}: manifest lists plots: {listed}"
        );
    }
    // Every figure but the wall time is the same.
    let figures = |dir: &Path| {
        let mut rows = read_csv(&dir.join("results.csv"));
        rows.iter_mut().for_each(|r| {
            r.remove("wall_time_s").unwrap();
        });
        rows
    };
    assert_eq!(figures(&plain), figures(&bare));
    std::fs::remove_dir_all(&plain).unwrap();
    std::fs::remove_dir_all(&bare).unwrap();
}
