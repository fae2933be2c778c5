//! `ceim compare SCENARIO... [--methods M1,M2,...] [--seeds K] [--out DIR] [--jobs J] [--no-guard]`: every
//! method on every scenario and seed, each a full co-simulation with its own SUMO; writes
//! `DIR/compare.csv`, `DIR/table.md`, `DIR/weights.svg`, `DIR/metrics.svg`,
//! `DIR/space_time/<scenario>-<method>.svg` and every run's folder under `DIR/runs/`.

use anyhow::Context;
use ceim::experiments::compare::runner::{compare, CompareOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;

/// Arguments of `ceim compare`.
#[derive(clap::Args)]
pub struct Args {
    /// Scenario files (TOML).
    #[arg(required = true)]
    scenarios: Vec<PathBuf>,
    /// Comma-separated methods (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    methods: Vec<crate::Method>,
    /// Seeds per scenario and method: the scenario's seed, seed + 1, ...
    #[arg(long, default_value_t = 1)]
    seeds: u32,
    /// Output folder.
    #[arg(long, default_value = "results/compare")]
    out: PathBuf,
    /// Switch the controller's safety guard and deadlock breaker off (every method executes its
    /// own plan as is, so its own safety is measured; default: the scenario's `[controller] guard`).
    #[arg(long)]
    no_guard: bool,
    /// Worker threads, each with its own SUMO.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
}

/// Run the subcommand.
pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let mut methods: Vec<crate::Method> = Vec::new();
    for &m in if a.methods.is_empty() { &crate::Method::ALL[..] } else { &a.methods[..] } {
        if !methods.contains(&m) {
            methods.push(m);
        }
    }
    if a.seeds == 0 {
        anyhow::bail!("--seeds must be >= 1");
    }
    if a.jobs == 0 {
        anyhow::bail!("--jobs must be >= 1");
    }
    let interrupt = ceim::sumo::launch::interrupt_flag(None)?;
    let command = std::iter::once("ceim".to_string()).chain(std::env::args().skip(1)).collect::<Vec<_>>().join(" ");
    let opts = CompareOptions { scenarios: a.scenarios, methods, seeds: a.seeds, out: a.out.clone(), jobs: a.jobs, command, interrupt: Some(interrupt.clone()), guard: a.no_guard.then_some(false) };
    let rows = compare(&opts).with_context(|| format!("comparison into {}", a.out.display()))?;
    let bad = rows.iter().filter(|r| r.status != "ok").count();
    println!("{} runs ({} not ok) -> {}", rows.len(), bad, a.out.join("table.md").display());
    if interrupt.load(Ordering::SeqCst) {
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}
