//! Shared helpers of the closed-loop tests: run a scenario with the real `sumo` into a fresh
//! temporary folder.
#![allow(dead_code)]

use ceim::report::output::Summary;
use ceim::sumo::run::{run, RunOptions};
use std::path::Path;

#[path = "../support/mod.rs"]
mod support;
/// The repository root; a fresh, empty temporary folder for one test.
pub use support::{fresh_dir as tmp_dir, root};

/// Run `scenario` (path relative to the crate root) with CE into `out`.
pub fn run_scenario(scenario: &str, out: &Path, seed: Option<u64>) -> Summary { run_scenario_with(scenario, out, seed, "ce") }

/// [`run_scenario`] with another method (`--method`).
pub fn run_scenario_with(scenario: &str, out: &Path, seed: Option<u64>, method: &str) -> Summary {
    let opts = RunOptions {
        scenario: root().join(scenario),
        method: method.parse().expect("method"),
        seed,
        out: out.to_path_buf(),
        gui: false,
        gui_delay_ms: None,
        interrupt: None,
        guard: None,
    };
    run(&opts).unwrap_or_else(|e| panic!("{scenario}: {e}"))
}
