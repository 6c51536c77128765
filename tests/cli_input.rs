//! Unusual command-line input, through the binary: negative numbers after a space, CSV
//! agent files with quotes, headers and byte-order marks, and commands too big for memory.
//! Each is answered or refused with one line on stderr, never mistaken for something else.

#[path = "common/cli.rs"]
mod cli;

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn swarmcover(args: &[&str], stdin: &str, env: &[(&str, &str)]) -> Output {
    cli::run_with_stdin(args, stdin, env)
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The agent rows of `cells` output as numbers (agent, mass, cx, cy, cost, cells).
fn rows(out: &Output) -> Vec<Vec<f64>> {
    text(&out.stdout)
        .lines()
        .skip(1)
        .take_while(|l| !l.starts_with("k,l"))
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect()
}

#[test]
fn negative_numbers_after_a_space_are_values() {
    // A world around the origin and a ring centred in its negative quadrant.
    let out = swarmcover(
        &[
            "cells",
            "--backend",
            "cpu",
            "--world",
            "-5,-5,5,5",
            "--grid",
            "40",
            "--time",
            "-1e3",
            "--density",
            "uniform",
        ],
        "-2.5,0\n2.5,0\n",
        &[],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let r = rows(&out);
    assert_eq!(r.len(), 2);
    assert!(
        (r[0][1] - 50.0).abs() < 1e-9 && (r[0][2] + 2.5).abs() < 1e-9,
        "{r:?}"
    );

    // The flag's own parser judges the value: a message about it, not "unexpected argument".
    let refused: [(&[&str], &str); 6] = [
        (&["cells", "--time", "-inf"], "not finite"),
        (&["cells", "--grid", "-16"], "invalid grid"),
        (&["cells", "--world", "-5,-5,-6,5"], "x0 < x1"),
        (
            &["run", "--seed", "-1", "--no-frames"],
            "invalid value '-1' for '--seed",
        ),
        (
            &["run", "--dt", "-0.01", "--no-frames", "--quiet"],
            "scenario: `dt`",
        ),
        (
            &["plot", "/nonexistent/run", "--triggers", "-1,2"],
            "/nonexistent/run",
        ),
    ];
    for (args, needle) in refused {
        let out = swarmcover(args, "1,1\n", &[]);
        let err = text(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(!err.contains("unexpected argument"), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{err}` lacks `{needle}`");
    }
}

#[test]
fn negative_gains_and_worlds_reach_the_scenario_and_bench() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("run");
    let out = swarmcover(
        &[
            "run",
            "--gains",
            "-0.7,1.3",
            "--duration",
            "0.02",
            "--no-frames",
            "--quiet",
            "--backend",
            "cpu",
            "--out",
            out_dir.to_str().unwrap(),
        ],
        "",
        &[],
    );
    let err = text(&out.stderr);
    assert!(!err.contains("unexpected argument"), "{err}");
    assert!(out.status.success() || err.contains("gains"), "{err}");

    let out = swarmcover(
        &[
            "bench",
            "--backend",
            "cpu",
            "--world",
            "-5,-5,5,5",
            "--grid",
            "16",
            "--agents",
            "3",
            "--repeats",
            "1",
            "--budget",
            "2",
        ],
        "",
        &[],
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
}

#[test]
fn csv_rows_are_read_or_refused_by_line() {
    let cells = |stdin: &str| {
        swarmcover(
            &[
                "cells",
                "--backend",
                "cpu",
                "--grid",
                "20",
                "--density",
                "uniform",
            ],
            stdin,
            &[],
        )
    };
    // A quoted first row is data, not a header: two agents, not one.
    let out = cells("\"2\",\"5\"\n7,6\n");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(rows(&out).len(), 2);
    let out = cells("\u{feff}x,y\n\"2\",\"5\"\n7,6\n");
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(rows(&out).len(), 2);

    for (stdin, needle) in [
        ("x,y\nname,value\n1,2\n", "stdin:2: expected two numbers"),
        ("1,2\n\u{feff}3,4\n", "stdin:2: a byte-order mark (U+FEFF)"),
        ("1,2\n3,4\n\"5,6\"\n", "stdin:3: expected two numbers"),
    ] {
        let out = cells(stdin);
        let err = text(&out.stderr);
        assert!(!out.status.success(), "{stdin:?}");
        assert!(out.stdout.is_empty(), "{stdin:?}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(needle), "{stdin:?}: `{err}` lacks `{needle}`");
    }
}

#[test]
fn a_grid_too_big_for_memory_is_refused_up_front() {
    let limit = [("SWARMCOVER_MEMORY_LIMIT", "3G")];
    let dir = tempfile::tempdir().unwrap();
    let run_dir = dir.path().join("run");
    let run_dir = run_dir.to_str().unwrap();
    let common = ["--grid", "16384", "--backend", "cpu"];
    let run = ["--no-frames", "--quiet", "--out", run_dir];
    for cmd in ["cells", "run"] {
        let args = [&[cmd][..], &common, if cmd == "run" { &run } else { &[] }].concat();
        let out = swarmcover(&args, "2,2\n", &limit);
        let err = text(&out.stderr);
        assert!(!out.status.success(), "{cmd}");
        assert!(out.stdout.is_empty() || cmd == "run", "{cmd}");
        assert_eq!(err.trim().lines().count(), 1, "{cmd}: {err}");
        assert!(
            err.contains("a 16384x16384 grid on the CPU backend needs about 14400 MiB")
                && err.contains("only 3072 MiB are available (SWARMCOVER_MEMORY_LIMIT=3G)"),
            "{cmd}: {err}"
        );
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{err}"
        );
    }
    // Under the same limit a small grid is answered.
    let out = swarmcover(
        &["cells", "--grid", "64", "--backend", "cpu"],
        "2,2\n",
        &limit,
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
}

#[test]
fn an_allocator_refusal_is_a_clear_error_not_an_abort() {
    // The up-front estimate passes (the machine has the memory), but the process may not
    // map it (`ulimit -v`): the grid's buffers are reserved fallibly, so the refusal is one
    // line naming the buffer, not an abort with a backtrace.
    let script = "ulimit -v 1500000 && exec \"$0\" \"$@\"";
    let mut child = Command::new("sh")
        .args(["-c", script, env!("CARGO_BIN_EXE_swarmcover")])
        .args(["cells", "--grid", "8192", "--backend", "cpu"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _ = child.stdin.take().unwrap().write_all(b"2,2\n");
    let out = child.wait_with_output().unwrap();
    let err = text(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("and the allocator refused it"), "{err}");
    assert!(err.contains("the density"), "{err}");
    assert!(
        !err.contains("panicked") && !err.contains("memory allocation of"),
        "{err}"
    );
}
