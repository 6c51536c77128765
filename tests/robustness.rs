//! `swarmcover plot DIR` on a sweep directory: the robustness heat maps and their tables.
//!
//! - A results table written here with known numbers: `robustness.csv` holds, per gain set
//!   and grid point, the median (and range) of the per-seed ratio ISE_BGF / ISE_FL computed
//!   here independently from the same rows, `fl_chatter.csv` FL's medians and chattering
//!   seeds; the PNGs decode whole at their size; a `gains` column of pairs gives the same
//!   tables as `b1`/`b2` columns; the CLI prints the same ratios as Markdown.
//! - A real (tiny) sweep through `--bgf-gains` and `--set b1= --set b2=`: the written ratio
//!   table equals the one computed from its results.csv.
//! - Sweep directories that cannot give a heat map fail with a one-line message naming the
//!   problem (no FL runs, no BGF runs, gains along one axis, no gains swept, another swept
//!   key, no results.csv yet) and write nothing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use swarmcover::plots::robustness::{plot_sweep, CHATTER_MAX_W};

fn swarmcover() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarmcover"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "swarmcover-robustness-{name}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// One row of a hand-made results table.
struct Run {
    controller: &'static str,
    set: &'static str,
    seed: u64,
    b: (f64, f64),
    ise: f64,
    max_w: f64,
    reversals: u64,
}

/// Runs over b1 in {0.5, 1.5}, b2 in {0.5, 1, 1.5}, seeds 0..3, FL and BGF under two gain
/// sets, with values from a fixed LCG; seed 2 of BGF `tuned` at b = (1.5, 1) is left out (an
/// even count there), and FL chatters at b1 = 1.5, b2 = 0.5 on seeds 0 and 1.
fn runs() -> Vec<Run> {
    let mut state = 12345u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::new();
    for (controller, set) in [("fl", ""), ("bgf", "printed"), ("bgf", "tuned")] {
        for seed in 0..3 {
            for b1 in [0.5, 1.5] {
                for b2 in [0.5, 1.0, 1.5] {
                    if set == "tuned" && seed == 2 && (b1, b2) == (1.5, 1.0) {
                        continue;
                    }
                    let chatter = controller == "fl" && (b1, b2) == (1.5, 0.5) && seed < 2;
                    out.push(Run {
                        controller,
                        set,
                        seed,
                        b: (b1, b2),
                        ise: 20.0 + 40.0 * next(),
                        max_w: if chatter { 2000.0 } else { 3.0 + 10.0 * next() },
                        reversals: (next() * 50.0) as u64,
                    });
                }
            }
        }
    }
    out
}

/// The table as `sweep` writes it, with `b1`/`b2` columns or a `gains` column of pairs.
fn results_csv(runs: &[Run], pairs: bool) -> String {
    let gains = if pairs { "gains" } else { "b1,b2" };
    let mut s = format!(
        "id,controller,bgf_gains,seed,{gains},integral_e2,ise_w0,settling_w0,\
         settling_hold_w0,final_max_aerr,final_consensus_error,final_max_e,max_abs_u,\
         max_abs_w,reversals,steps,wall_time_s,adapter\n"
    );
    for r in runs {
        let g = if pairs {
            format!("\"[{:?}, {:?}]\"", r.b.0, r.b.1)
        } else {
            format!("{},{}", r.b.0, r.b.1)
        };
        s.push_str(&format!(
            "{}-{}-seed{}-{}_{},{},{},{},{g},{},1,,,0,0,0,1,{},{},100,0.1,cpu\n",
            r.controller,
            r.set,
            r.seed,
            r.b.0,
            r.b.1,
            r.controller,
            r.set,
            r.seed,
            r.ise,
            r.max_w,
            r.reversals
        ));
    }
    s
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Key of a grid point in the tables.
type Point = (String, u64, u64);

fn point(set: &str, b: (f64, f64)) -> Point {
    (set.to_string(), b.0.to_bits(), b.1.to_bits())
}

/// The ratio table computed here from the runs: (set, b1, b2) -> (seeds, median, min, max).
fn expected_ratios(runs: &[Run]) -> BTreeMap<Point, (usize, f64, f64, f64)> {
    let mut per: BTreeMap<Point, Vec<f64>> = BTreeMap::new();
    for r in runs.iter().filter(|r| r.controller == "bgf") {
        let fl = runs
            .iter()
            .find(|f| f.controller == "fl" && f.seed == r.seed && f.b == r.b)
            .unwrap();
        per.entry(point(r.set, r.b))
            .or_default()
            .push(r.ise / fl.ise);
    }
    per.into_iter()
        .map(|(k, v)| {
            let min = v.iter().copied().fold(f64::INFINITY, f64::min);
            let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (k, (v.len(), median(v), min, max))
        })
        .collect()
}

/// `robustness.csv` as written: (set, b1, b2) -> (seeds, median, min, max).
fn written_ratios(dir: &Path) -> BTreeMap<Point, (usize, f64, f64, f64)> {
    let text = std::fs::read_to_string(dir.join("robustness.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "gain_set,b1,b2,seeds,ratio_median,ratio_min,ratio_max"
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            (
                point(f[0], (n(1), n(2))),
                (f[3].parse().unwrap(), n(4), n(5), n(6)),
            )
        })
        .collect()
}

fn assert_png(path: &Path) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        (img.width(), img.height()),
        (900, 720),
        "{}",
        path.display()
    );
}

#[test]
fn the_ratio_table_equals_the_one_computed_from_the_csv() {
    let runs = runs();
    let dir = tmp("known");
    std::fs::write(dir.join("results.csv"), results_csv(&runs, false)).unwrap();
    let done = plot_sweep(&dir).unwrap();
    let expected = expected_ratios(&runs);
    assert_eq!(expected.len(), 2 * 6);
    assert_eq!(written_ratios(&dir), expected);
    let odd = &expected[&point("tuned", (1.5, 1.0))];
    assert_eq!(odd.0, 2, "the left-out seed leaves two pairs there");
    assert_eq!(
        done.study.ratios.iter().map(|r| &r.0).collect::<Vec<_>>(),
        ["printed", "tuned"]
    );

    // FL's chatter table: medians and the seeds above the threshold.
    let text = std::fs::read_to_string(dir.join("fl_chatter.csv")).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 6);
    for row in &rows {
        let fl: Vec<&Run> = runs
            .iter()
            .filter(|r| r.controller == "fl" && r.b == (row[0], row[1]))
            .collect();
        assert_eq!(row[2], fl.len() as f64);
        assert_eq!(row[3], median(fl.iter().map(|r| r.max_w).collect()));
        assert_eq!(
            row[4],
            median(fl.iter().map(|r| r.reversals as f64).collect())
        );
        let chattering = fl.iter().filter(|r| r.max_w > CHATTER_MAX_W).count();
        assert_eq!(row[5], chattering as f64);
        assert_eq!(
            chattering,
            if (row[0], row[1]) == (1.5, 0.5) { 2 } else { 0 }
        );
    }

    for name in [
        "robustness-printed.png",
        "robustness-tuned.png",
        "robustness-fl-chatter.png",
    ] {
        assert_png(&dir.join("plots").join(name));
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir.join("plots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| !n.ends_with(".png"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");

    // A gains column of pairs reads the same.
    let pairs = tmp("pairs");
    std::fs::write(pairs.join("results.csv"), results_csv(&runs, true)).unwrap();
    assert_eq!(plot_sweep(&pairs).unwrap().study, done.study);
    assert_eq!(written_ratios(&pairs), expected);
}

#[test]
fn the_cli_prints_the_ratio_tables() {
    let runs = runs();
    let dir = tmp("cli");
    std::fs::write(dir.join("results.csv"), results_csv(&runs, false)).unwrap();
    let out = swarmcover().arg("plot").arg(&dir).output().unwrap();
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("robustness-printed.png") && text.contains("robustness-fl-chatter.png"));
    let expected = expected_ratios(&runs);
    // The b1 = 0.5 row of the printed table: | **0.5** | r(0.5) | r(1) | r(1.5) |
    let cells: Vec<String> = [0.5, 1.0, 1.5]
        .iter()
        .map(|&b2| format!("{:.2}", expected[&point("printed", (0.5, b2))].1))
        .collect();
    let row = format!("| **0.5** | {} |", cells.join(" | "));
    assert!(text.contains(&row), "{row} not in\n{text}");
    assert!(text.contains("| **1.5** | 2000 (2/3) |"), "{text}");
}

#[test]
fn a_real_sweep_gives_the_table_its_results_csv_implies() {
    let dir = tmp("sweep");
    let out = swarmcover()
        .args([
            "sweep",
            "--preset",
            "paper",
            "--grid",
            "24",
            "--duration",
            "1.5",
            "--backend",
            "cpu",
            "--no-frames",
            "--quiet",
            "--jobs",
            "1",
            "--controllers",
            "fl,bgf",
            "--bgf-gains",
            "printed,tuned",
            "--seeds",
            "0..1",
            "--set",
            "b1=0.5,1.5",
            "--set",
            "b2=0.7,1",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    plot_sweep(&dir).unwrap();
    // Read results.csv here with the csv crate and recompute the ratios.
    let mut rd = csv::Reader::from_path(dir.join("results.csv")).unwrap();
    let h = rd.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|x| x == n).unwrap();
    let (c, s, seed, b1, b2, ise) = (
        col("controller"),
        col("bgf_gains"),
        col("seed"),
        col("b1"),
        col("b2"),
        col("integral_e2"),
    );
    let rows: Vec<csv::StringRecord> = rd.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), 2 * 4 * 3);
    let num = |r: &csv::StringRecord, i: usize| r[i].parse::<f64>().unwrap();
    let mut per: BTreeMap<Point, Vec<f64>> = BTreeMap::new();
    for r in rows.iter().filter(|r| &r[c] == "bgf") {
        let fl = rows
            .iter()
            .find(|f| &f[c] == "fl" && f[seed] == r[seed] && f[b1] == r[b1] && f[b2] == r[b2])
            .unwrap();
        per.entry(point(&r[s], (num(r, b1), num(r, b2))))
            .or_default()
            .push(num(r, ise) / num(fl, ise));
    }
    let written = written_ratios(&dir);
    assert_eq!(written.len(), 8);
    for (k, v) in per {
        let got = written[&k];
        assert_eq!(got.0, 2);
        assert_eq!(got.1, median(v), "{k:?}");
        assert!(got.1.is_finite() && got.1 > 0.0);
    }
}

fn fails(dir: &Path, needle: &str) {
    let e = plot_sweep(dir).unwrap_err().to_string();
    assert!(e.contains(needle), "`{needle}` not in: {e}");
    assert!(!dir.join("robustness.csv").exists() && !dir.join("plots").exists());
    let out = swarmcover().arg("plot").arg(dir).output().unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains(needle), "{stderr}");
}

#[test]
fn sweeps_that_cannot_give_a_heat_map_are_refused_clearly() {
    let all = runs();
    let write = |name: &str, keep: &dyn Fn(&Run) -> bool| {
        let d = tmp(name);
        let kept: Vec<Run> = runs().into_iter().filter(|r| keep(r)).collect();
        std::fs::write(d.join("results.csv"), results_csv(&kept, false)).unwrap();
        d
    };
    assert!(!all.is_empty());
    fails(&write("nofl", &|r| r.controller != "fl"), "no FL runs");
    fails(&write("nobgf", &|r| r.controller == "fl"), "no BGF runs");
    fails(&write("oneaxis", &|r| r.b.0 == 0.5), "one axis only");

    let d = tmp("nogains");
    std::fs::write(
        d.join("results.csv"),
        "id,controller,seed,integral_e2,max_abs_w,reversals\nfl-seed0,fl,0,1,2,3\n",
    )
    .unwrap();
    fails(&d, "no actuator gains");

    let d = tmp("other");
    let text = results_csv(&all, false)
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let (id, rest) = l.split_once(',').unwrap();
            let extra = match i {
                0 => "agents".to_string(),
                _ => (5 + i % 2).to_string(),
            };
            format!("{id},{extra},{rest}\n")
        })
        .collect::<String>();
    std::fs::write(d.join("results.csv"), text).unwrap();
    fails(&d, "also varies `agents`");

    let d = tmp("unfinished");
    std::fs::write(d.join("sweep.toml"), "").unwrap();
    fails(&d, "no results.csv");
}
