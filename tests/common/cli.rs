//! Helpers for the tests that drive the `swarmcover` binary or whole runs: a command for the
//! binary, one call with piped stdin, a fresh temporary directory and the small `paper` run.
//!
//! Not part of `common/mod.rs`: `CARGO_BIN_EXE_swarmcover` exists only for tests built with
//! the `cli` feature (`required-features = ["cli"]` in Cargo.toml), so only those include this
//! file, as `#[path = "common/cli.rs"] mod cli;`.
#![allow(dead_code)]

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use swarmcover::scenario::{presets, Overrides};
use swarmcover::Scenario;

/// A command for the binary under test.
pub fn swarmcover() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarmcover"))
}

/// Runs the binary with `args`, `stdin` piped in and `env` added; its whole output.
pub fn run_with_stdin(args: &[&str], stdin: &str, env: &[(&str, &str)]) -> Output {
    let mut child = swarmcover()
        .args(args)
        .envs(env.iter().copied())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The command may exit with its error before reading all of stdin: ignore a broken pipe.
    let _ = child.stdin.take().unwrap().write_all(stdin.as_bytes());
    child.wait_with_output().unwrap()
}

/// An empty directory of its own for one test (`prefix` names the test file, `name` the test;
/// the process id keeps concurrent test runs apart).
pub fn tempdir(prefix: &str, name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("swarmcover-{prefix}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The paper's scenario on a 32 x 32 grid for `duration` s (steps of 0.01 s), recording every
/// `record_every`-th step when given.
pub fn small_paper(duration: f64, record_every: Option<u64>) -> Scenario {
    let mut s = presets::preset("paper").unwrap();
    s.apply(&Overrides {
        grid: Some(32),
        duration: Some(duration),
        record_every,
        ..Default::default()
    })
    .unwrap();
    s
}
