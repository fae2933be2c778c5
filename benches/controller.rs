//! Controller overhead per SUMO step: everything the closed loop does between two SUMO steps
//! except SUMO's own step (observe, plan when due, refine, speed commands, log rows), measured
//! on [`Controller::on_step`] fed with a recorded-like step sequence: the four vehicles of
//! `scenarios/paper/four-vehicle-1.toml` driving their SUMO routes at 0.5 m/s (20 steps of
//! 0.05 s per second, a planning cycle every 4 steps). The TraCI round trip is measured by the
//! `traci` bench; a whole run's real-time factor by `ceim run` (summary.json).
//!
//! After criterion's report, a table of per-step medians (all steps, steps with and without a
//! planning cycle). Run: `cargo bench --bench controller`.

#[path = "../tests/support/mod.rs"]
mod support;

use ceim::config::Scenario;
use ceim::sumo::net::Network;
use ceim::sumo::cosim::{Controller, StepOutput};
use ceim::sumo::run::WallClock;
use criterion::Criterion;
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(&root.join("scenarios/paper/four-vehicle-1.toml")).unwrap();
    let net = Network::load(&scenario.sumo.net).unwrap();
    let seq = support::replayed_steps(&scenario, &net, 120, |v| v.start_offset_m.0);
    let clock = WallClock::new();

    let mut c = Criterion::default()
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2))
        .sample_size(20)
        .configure_from_args();
    c.bench_function("controller/lab4_120_steps", |b| {
        b.iter_batched(
            || Controller::new(&scenario, &net, 1).unwrap(),
            |mut ctl| {
                let mut out = StepOutput::default();
                for r in &seq {
                    ctl.on_step(black_box(r), &clock, &mut out).unwrap();
                }
                black_box(out.commands.len())
            },
            criterion::BatchSize::LargeInput,
        )
    });
    c.final_summary();

    // Per-step medians.
    let (mut all, mut planning, mut plain) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..10 {
        let mut ctl = Controller::new(&scenario, &net, 1).unwrap();
        let mut out = StepOutput::default();
        for r in &seq {
            let t0 = Instant::now();
            ctl.on_step(r, &clock, &mut out).unwrap();
            let d = t0.elapsed().as_secs_f64();
            all.push(d);
            if out.plan.is_some() { planning.push(d) } else { plain.push(d) }
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        if v.is_empty() { 0.0 } else { v[v.len() / 2] * 1e6 }
    };
    println!("\ncontroller overhead per SUMO step (lab, 4 vehicles), medians:");
    println!("  all steps              {:>10.1} us", med(&mut all));
    println!("  steps with a cycle     {:>10.1} us", med(&mut planning));
    println!("  steps without a cycle  {:>10.1} us", med(&mut plain));
}
