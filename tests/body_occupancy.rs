//! Plan = motion, on the real SUMO (issue 13): with the last-line guard off, the CE manager's
//! vehicles execute exactly the motion the IM checked — every SUMO step, each driven vehicle's
//! body covers only cells of the footprint the IM checked for that moment
//! (`Summary::occupancy_violations`, counted by `sumo::cosim`) — and the runs are safe and live
//! by the plan alone: no SUMO collision, no body overlap, no refinement fallback, every vehicle
//! arrived. Several scenarios (straight, turning, lab and road scale) and seeds.

#[path = "closed_loop_support/mod.rs"]
mod closed_loop_support;

use ceim::sumo::run::{run, RunOptions};
use closed_loop_support::{root, tmp_dir};

fn run_unguarded(scenario: &str, seed: u64) -> ceim::report::output::Summary {
    let out = tmp_dir(&format!("occupancy-{}-{seed}", scenario.replace('/', "-")));
    let opts = RunOptions { scenario: root().join(scenario), method: "ce".parse().expect("method"), seed: Some(seed), out, gui: false, gui_delay_ms: None, interrupt: None, guard: Some(false) };
    run(&opts).unwrap_or_else(|e| panic!("{scenario} seed {seed}: {e}"))
}

#[test]
fn executed_bodies_stay_inside_the_cells_the_im_checked() {
    for scenario in ["scenarios/paper/four-vehicle-2.toml", "scenarios/paper/four-vehicle-4.toml", "scenarios/road/four-vehicle-3.toml", "scenarios/road/two-vehicle.toml"] {
        for seed in 1..=3 {
            let s = run_unguarded(scenario, seed);
            let what = format!("{scenario} seed {seed}");
            assert_eq!(s.status, ceim::report::output::RunStatus::Ok, "{what}: {:?}", s.message);
            assert!(!s.guard, "{what}: the guard must be off");
            assert!(s.occupancy_checks > 100, "{what}: {} checks", s.occupancy_checks);
            assert_eq!(s.occupancy_violations, 0, "{what}: bodies outside the checked cells");
            assert_eq!((s.collisions, s.overlaps), (0, 0), "{what}: SUMO collisions / body overlaps");
            assert_eq!(s.qp_fallbacks_controlled, 0, "{what}: refinement fallbacks");
            assert!(s.vehicles.iter().all(|v| v.arrived), "{what}: not every vehicle arrived");
        }
    }
}
