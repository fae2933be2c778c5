//! `planner.commit_box` (committed cells across cycles): a vehicle inside the junction box keeps
//! its previous plan, shifted to now, as its only trajectory, and the crossing vehicle's library
//! holds no trajectory meeting its cells. Off (the default), the same snapshots give the full
//! library.

use ceim::config::Scenario;
use ceim::core::ids::VehicleId;
use ceim::core::planner::{Planner, Snapshot, StageClock, VehicleState};
use ceim::core::settings::{Approach, Preference, Turn};
use ceim::core::units::{Meters, MetersPerSecond, Seconds};
use std::path::Path;

struct Zero;
impl StageClock for Zero {
    fn now(&self) -> Seconds { Seconds(0.0) }
}

fn vehicle(sc: &Scenario, id: &str, approach: Approach, offset: f64, speed: f64) -> VehicleState {
    let limits = sc.vtypes["car"];
    VehicleState::on_crossroad_route(VehicleId::new(id), &sc.geometry, approach, Turn::Straight, 0, Meters(offset), MetersPerSecond(speed), Preference::default(), limits).unwrap()
}

/// Two cycles one grid step apart: `w` starts inside the box (2.5 m past its edge), `n` three cells
/// before the box; at the second cycle `w` is where its first plan put it.
fn two_cycles(commit: bool) -> (ceim::core::planner::Plan, ceim::core::planner::Plan, Vec<VehicleId>) {
    let mut sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/road/flow-600.toml")).unwrap();
    sc.planner.commit_box = commit;
    let mut p = Planner::new(sc.planner.clone(), sc.geometry.clone()).unwrap().with_seed(3);
    let w = vehicle(&sc, "w", Approach::West, -2.5, 5.0);
    let n = vehicle(&sc, "n", Approach::North, 12.5, 5.0);
    let first = p.step(&Snapshot { time: Seconds(0.0), vehicles: vec![w.clone(), n.clone()] }, &Zero).unwrap();
    let wp = &first.vehicles[0];
    let path = wp.path.as_ref().unwrap();
    let (a, b) = path.along_range(wp.path_indices[1] as usize);
    let mut w2 = w.clone();
    w2.along = Meters(0.5 * (a.0 + b.0));
    w2.position = w2.route.point_at(w2.along);
    let np = &first.vehicles[1];
    let (a, b) = np.path.as_ref().unwrap().along_range(np.path_indices[1] as usize);
    let mut n2 = n.clone();
    n2.along = Meters(0.5 * (a.0 + b.0)).max(n.along);
    n2.position = n2.route.point_at(n2.along);
    let second = p.step(&Snapshot { time: Seconds(sc.planner.step_s.0), vehicles: vec![w2, n2] }, &Zero).unwrap();
    (first, second, p.last_committed().to_vec())
}

#[test]
fn vehicle_in_box_keeps_its_plan_and_others_avoid_it() {
    let (first, second, committed) = two_cycles(true);
    assert_eq!(committed, vec![VehicleId::new("w")]);
    let (w1, w2) = (&first.vehicles[0], &second.vehicles[0]);
    assert_eq!(w2.library_size, 1, "committed: one trajectory");
    // Shifted by one step (re-anchored where it is), the last step advancing one cell.
    let off = i64::from(w2.path_indices[0]) - i64::from(w1.path_indices[1]);
    for k in 0..w1.path_indices.len() - 1 {
        assert_eq!(i64::from(w2.path_indices[k]), i64::from(w1.path_indices[k + 1]) + off, "{:?} vs {:?}", w1.path_indices, w2.path_indices);
    }
    // The crossing vehicle's chosen trajectory never meets w's cells (same cell and step, or swept).
    let (wc, nc) = (&w2.trajectory, &second.vehicles[1].trajectory);
    for k in 1..wc.len() {
        assert!(nc[k] != wc[k] && nc[k - 1] != wc[k] && nc[k] != wc[k - 1], "step {k}: w {wc:?} n {nc:?}");
    }
    assert_eq!(second.safety.final_conflicts, 0);

    // Without commit_box the same situation keeps the full libraries.
    let (_, second_off, none) = two_cycles(false);
    assert!(none.is_empty());
    assert!(second_off.vehicles[0].library_size > 1);
}
