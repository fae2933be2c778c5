//! `ceim bench [--json]`: medians and 95th percentiles of the planner's stages (library, risk map,
//! CE solve, sampling, whole cycle) on synthetic crossroad snapshots (`Snapshot::synthetic`:
//! vehicles on all four approaches) at 2, 4, 8 and 16 vehicles with 13 (m = 2, N = 6) and 89
//! (m = 2, N = 10) trajectories each, lab-scale geometry. Stage times come from the planner's
//! own per-stage timings of `Planner::step` with an `Instant` clock; `cycle` is the whole step
//! (refinement included), `core` the cycle without refinement (library + risk + CE + sampling).

use crate::plan::InstantClock;
use anyhow::Result;
use ceim::core::planner::{Plan, Planner, Snapshot};
use ceim::core::settings::{CrossroadGeometry, PlannerSettings};
use serde::Serialize;
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `ceim bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Print JSON rows `{stage, vehicles, trajectories, runs, median_ms, p95_ms}`.
    #[arg(long)]
    json: bool,
    /// Time budget per configuration, in seconds.
    #[arg(long, default_value_t = 0.5)]
    budget_s: f64,
    /// Fewest cycles per configuration (whatever the budget).
    #[arg(long, default_value_t = 5)]
    min_runs: usize,
}

#[derive(Serialize)]
struct Row {
    stage: &'static str,
    vehicles: usize,
    trajectories: usize,
    runs: usize,
    median_ms: f64,
    p95_ms: f64,
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    let k = ((v.len() - 1) as f64 * q).round() as usize;
    v[k]
}

/// Run `ceim bench`.
pub fn run(args: Args) -> Result<ExitCode> {
    let geometry = CrossroadGeometry::default();
    let mut rows = Vec::new();
    for &(horizon, k) in &[(6u32, 13usize), (10, 89)] {
        for &n in &[2usize, 4, 8, 16] {
            let settings = PlannerSettings { m: 2, horizon_steps: horizon, ..PlannerSettings::default() };
            let snap = Snapshot::synthetic(&geometry, &settings, n)?;
            let mut planner = Planner::new(settings, geometry.clone())?.with_seed(1);
            let clock = InstantClock::new();
            planner.step(&snap, &clock)?;
            let mut plans: Vec<Plan> = Vec::new();
            let start = Instant::now();
            // At least `min_runs`, then until the time budget is spent.
            while plans.len() < args.min_runs || (start.elapsed().as_secs_f64() < args.budget_s && plans.len() < 5000) {
                plans.push(planner.step(&snap, &clock)?);
            }
            let stages: [(&'static str, fn(&Plan) -> f64); 7] = [
                ("library", |p| p.timings.library.0),
                ("risk", |p| p.timings.risk.0),
                ("ce", |p| p.timings.ce.0),
                ("sample", |p| p.timings.sample.0),
                ("refine", |p| p.timings.refine.0),
                ("core", |p| p.timings.cycle.0 - p.timings.refine.0),
                ("cycle", |p| p.timings.cycle.0),
            ];
            for (stage, f) in stages {
                let mut v: Vec<f64> = plans.iter().map(|p| f(p) * 1e3).collect();
                let median_ms = quantile(&mut v, 0.5);
                let p95_ms = quantile(&mut v, 0.95);
                rows.push(Row { stage, vehicles: n, trajectories: k, runs: plans.len(), median_ms, p95_ms });
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        println!("{:<8} {:>8} {:>12} {:>6} {:>11} {:>10}", "stage", "vehicles", "trajectories", "runs", "median_ms", "p95_ms");
        for r in &rows {
            println!("{:<8} {:>8} {:>12} {:>6} {:>11.4} {:>10.4}", r.stage, r.vehicles, r.trajectories, r.runs, r.median_ms, r.p95_ms);
        }
    }
    Ok(ExitCode::SUCCESS)
}
