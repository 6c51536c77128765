//! The measured tables in docs/ are the code's: regenerating them must change nothing.
//!
//! If this fails after a change that moves the closed loop's figures, run
//! `cargo run --release -- docs` and review the diff of docs/paper.md.

use std::path::Path;

#[test]
fn committed_tables_equal_what_the_code_produces() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let stale = swarmcover::cli::docs::stale(root).expect("regenerating the docs' tables");
    assert!(
        stale.is_empty(),
        "stale generated blocks (run `swarmcover docs`): {stale:?}"
    );
}
