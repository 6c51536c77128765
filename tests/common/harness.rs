//! A test harness (libtest-mimic) for test files with GPU tests: a test that finds no adapter
//! reports itself as `ignored`, not as passed, while `SWARMCOVER_REQUIRE_GPU=1` (CI) makes a
//! missing adapter a failure.
//!
//! A test file opts in with `harness = false` in Cargo.toml and ends in
//! `harness_main!(test_a, test_b, ...)` listing its test functions (plain `fn()`s, no
//! `#[test]`). Inside a test, [`skip_no_adapter`] marks the test as skipped; the harness
//! reports it as ignored when the function returns.

use std::cell::Cell;

thread_local! {
    static SKIPPED: Cell<bool> = const { Cell::new(false) };
}

/// Marks the running test as skipped for want of a GPU adapter (or panics when
/// `SWARMCOVER_REQUIRE_GPU` is set: there a missing adapter is a failure).
pub fn skip_no_adapter(what: &str) {
    if std::env::var_os("SWARMCOVER_REQUIRE_GPU").is_some() {
        panic!("{what}: no GPU adapter, and SWARMCOVER_REQUIRE_GPU is set");
    }
    SKIPPED.with(|s| s.set(true));
}

/// Runs the listed tests under libtest's command line and output format, and returns the
/// exit code from `main`, so that the process ends through a normal return (destructors of
/// `main`'s values run) rather than `process::exit` in the middle of it.
pub fn run(tests: &[(&'static str, fn())]) -> std::process::ExitCode {
    let args = libtest_mimic::Arguments::from_args();
    let trials = tests
        .iter()
        .map(|&(name, f)| {
            libtest_mimic::Trial::ignorable_test(name, move || {
                SKIPPED.with(|s| s.set(false));
                f();
                if SKIPPED.with(|s| s.replace(false)) {
                    Ok(libtest_mimic::Completion::ignored_with("no GPU adapter"))
                } else {
                    Ok(libtest_mimic::Completion::Completed)
                }
            })
        })
        .collect();
    libtest_mimic::run(&args, trials).exit_code()
}

/// `fn main` for a `harness = false` test file: every listed function is one test.
#[macro_export]
macro_rules! harness_main {
    ($($test:ident),+ $(,)?) => {
        fn main() -> std::process::ExitCode {
            common::harness::run(&[$((stringify!($test), $test as fn())),+])
        }
    };
}
