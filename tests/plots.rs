//! Plots from a tiny synthetic metrics.csv in the `swarmcover run` layout.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use swarmcover::plots::{self, metrics::AGENT_QUANTITIES, Metrics, PLOT_SIZE};

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarmcover-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Three agents, 60 s at 0.5 s, errors decaying after each trigger (0 and 30 s); `skew`
/// makes a second "controller" slower.
fn synthetic_csv(skew: f64) -> String {
    let mut s = String::from("t,J,mass_total,consensus_error");
    for k in 0..3 {
        for q in AGENT_QUANTITIES {
            write!(s, ",{q}_{k}").unwrap();
        }
    }
    s.push('\n');
    for r in 0..=120 {
        let t = r as f64 * 0.5;
        let since = if t >= 30.0 { t - 30.0 } else { t };
        let decay = (-since / (3.0 * skew)).exp();
        write!(s, "{t},{},{},{}", 2.0 * decay + 0.1, 1.0, 0.3 * decay).unwrap();
        for k in 0..3 {
            let kf = k as f64;
            let e = (1.0 + kf) * decay;
            let psi = 0.8 * decay * (t + kf).cos();
            let aerr = 0.5 * (-t / (10.0 + kf)).exp();
            write!(
                s,
                ",{e},{psi},{},{},{},{},{aerr},{},{},{}",
                e * 0.5,
                psi,
                1.0 - aerr,
                1.0 + aerr,
                5.0 + kf,
                5.0,
                0.1 * t
            )
            .unwrap();
        }
        s.push('\n');
    }
    s
}

fn assert_png(path: &Path) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), PLOT_SIZE, "{}", path.display());
    // Not blank: a good share of pixels are not white (axes, lines, text).
    let inked = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(
        inked > 5000,
        "{} looks empty ({inked} inked pixels)",
        path.display()
    );
}

#[test]
fn plot_dir_draws_every_figure_from_a_tiny_run() {
    let dir = temp_dir("plots");
    std::fs::write(dir.join("metrics.csv"), synthetic_csv(1.0)).unwrap();
    let report = plots::plot_dir(&dir, &[0.0, 30.0]).unwrap();
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    let names: Vec<String> = report
        .written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "distance_errors.png",
            "angular_errors.png",
            "estimation_errors.png",
            "coverage_cost.png"
        ]
    );
    for p in &report.written {
        assert_eq!(p.parent().unwrap(), dir.join("plots"));
        assert_png(p);
    }
    // No temporary files are left behind.
    let leftovers: Vec<_> = std::fs::read_dir(dir.join("plots"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");

    // Trigger lines are drawn: the dashed grey line at t = 30 s shows in the plot area
    // as a column of grey pixels in the middle of the figure.
    let img = image::open(dir.join("plots/coverage_cost.png"))
        .unwrap()
        .to_rgb8();
    let grey_columns = (300..700)
        .filter(|&x| {
            (150..450)
                .filter(|&y| img.get_pixel(x, y).0 == [90, 90, 90])
                .count()
                > 100
        })
        .count();
    assert!(grey_columns >= 1, "no trigger line found");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn overlay_compares_runs_on_one_figure() {
    let dir = temp_dir("overlay");
    for (name, skew) in [("fl", 2.0), ("bgf", 1.0)] {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("metrics.csv"), synthetic_csv(skew)).unwrap();
    }
    // The figure's folder is created if needed.
    let out = dir.join("plots/compare_distance_errors.png");
    plots::plot_compare(
        &[("fl", &dir.join("fl")), ("bgf", &dir.join("bgf"))],
        &[0.0, 30.0],
        &out,
    )
    .unwrap();
    assert_png(&out);
    let m = Metrics::read(&dir.join("bgf/metrics.csv")).unwrap();
    assert_eq!(m.agents(), ["0", "1", "2"]);
    assert_eq!(m.max_over_agents("e")[0], 3.0);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn missing_inputs_are_clear_errors() {
    let dir = temp_dir("plots-missing");
    let e = plots::plot_dir(&dir.join("nope"), &[])
        .unwrap_err()
        .to_string();
    assert!(e.contains("no such directory"), "{e}");
    let e = plots::plot_dir(&dir, &[]).unwrap_err().to_string();
    assert!(e.contains("no metrics.csv"), "{e}");
    // A file with only some columns draws what it can and says what it skipped.
    std::fs::write(dir.join("metrics.csv"), "t,J\n0,1\n1,0.5\n").unwrap();
    let r = plots::plot_dir(&dir, &[]).unwrap();
    assert_eq!(r.written.len(), 1);
    assert_eq!(r.skipped.len(), 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn triggers_are_read_from_summary_json() {
    let dir = temp_dir("plots-triggers");
    std::fs::write(
        dir.join("summary.json"),
        r#"{"triggers":[{"t":0.0,"settling_time":3.2},{"t":30.0,"settling_time":null}]}"#,
    )
    .unwrap();
    assert_eq!(plots::read_triggers(&dir).unwrap(), vec![0.0, 30.0]);
    std::fs::write(
        dir.join("summary.json"),
        r#"{"scenario":{"triggers":[0,30,60]}}"#,
    )
    .unwrap();
    assert_eq!(plots::read_triggers(&dir).unwrap(), vec![0.0, 30.0, 60.0]);
    // Corrupt or unfit summaries are errors naming the file, for the caller to warn about.
    for bad in ["{\"triggers\": [0, 3", "{}", r#"{"triggers":[{"x":1}]}"#] {
        std::fs::write(dir.join("summary.json"), bad).unwrap();
        let e = plots::read_triggers(&dir).unwrap_err().to_string();
        assert!(e.contains("summary.json"), "{bad}: {e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(plots::read_triggers(&dir).unwrap().is_empty());
}

#[test]
fn plot_warns_about_a_corrupt_summary_and_draws_anyway() {
    let dir = temp_dir("plots-corrupt-summary");
    std::fs::write(dir.join("metrics.csv"), synthetic_csv(1.0)).unwrap();
    std::fs::write(dir.join("summary.json"), "{\"triggers\": [0, 3").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .arg("plot")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("warning") && err.contains("summary.json") && err.contains("not valid JSON"),
        "{err}"
    );
    let printed = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        printed.lines().filter(|l| l.starts_with("wrote ")).count(),
        4
    );
    assert_png(&dir.join("plots/distance_errors.png"));
    // A good summary gives no warning.
    std::fs::write(dir.join("summary.json"), r#"{"triggers":[{"at":0.0}]}"#).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_swarmcover"))
        .arg("plot")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success() && out.stderr.is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}
