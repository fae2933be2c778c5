//! Sampling, the safety layer, `Planner::step` and `ceim plan`.

use ceim::core::geometry::crossroad_route;
use ceim::core::grid::Grid;
use ceim::core::ids::{Cell, VehicleId};
use ceim::core::library::TrajectoryLibrary;
use ceim::core::planner::{Plan, Planner, PlannerError, Snapshot, StageClock, VehicleState, VehicleStatus};
use ceim::core::sample::{cycle_rng, find_conflicts, sample_profile, Choice, SampleKind, SampleVehicle};
use ceim::core::settings::{Approach, CrossroadGeometry, MotionModel, PlannerSettings, Preference, Turn, VehicleLimits};
use ceim::core::units::{Meters, MetersPerSecond, Point2, Seconds};
use rand::RngExt;
use std::cell::Cell as StdCell;
use std::sync::Arc;

/// A fake clock: every reading advances by 1 ms.
struct FakeClock(StdCell<f64>);
impl FakeClock {
    fn new() -> Self { FakeClock(StdCell::new(0.0)) }
}
impl StageClock for FakeClock {
    fn now(&self) -> Seconds {
        let t = self.0.get() + 1e-3;
        self.0.set(t);
        Seconds(t)
    }
}

/// Independent conflict check of a plan's sampled trajectories (the safety layer's rule).
fn count_conflicts(plan: &Plan, snap: &Snapshot) -> u32 {
    let mut n = 0;
    let vs: Vec<(Approach, &[Cell])> = plan
        .vehicles
        .iter()
        .zip(&snap.vehicles)
        .filter(|(p, _)| p.status == VehicleStatus::Planned)
        .map(|(p, s)| (s.approach, p.trajectory.as_slice()))
        .collect();
    for i in 0..vs.len() {
        for j in i + 1..vs.len() {
            let (a, b) = (vs[i].1, vs[j].1);
            let cross = vs[i].0 != vs[j].0;
            let hit = (1..a.len()).any(|t| a[t] == b[t] || (cross && (a[t - 1] == b[t] || a[t] == b[t - 1])));
            n += hit as u32;
        }
    }
    n
}

fn state(id: &str, approach: Approach, turn: Turn, offset: f64) -> VehicleState {
    VehicleState::on_crossroad_route(
        VehicleId::new(id),
        &CrossroadGeometry::default(),
        approach,
        turn,
        0,
        Meters(offset),
        MetersPerSecond(0.5),
        Preference::default(),
        VehicleLimits::default(),
    )
    .unwrap()
}

/// Library cells and offsets of a vehicle for the sampler.
struct Lib {
    approach: Approach,
    cells: Vec<Cell>,
    offsets: Vec<u32>,
    p: Vec<f64>,
    n: usize,
}

fn lib_for(approach: Approach, offset_cells: f64, m: u32, n: u32) -> Lib {
    let geom = CrossroadGeometry::default();
    let g = Grid::new(&geom, &PlannerSettings::default()).unwrap();
    let route = crossroad_route(&geom, approach, Turn::Straight, 0).unwrap();
    let path = g.path_along(&route).unwrap();
    let along = geom.arm_length_m - Meters(0.3 * offset_cells);
    let l = match path.project(along) {
        ceim::core::grid::Projection::At(l) => l,
        p => panic!("{p:?}"),
    };
    let lib = TrajectoryLibrary::generate(l, path.len() - 1, m, n).unwrap();
    let cells = lib.flat().iter().map(|&i| path.cells()[i as usize]).collect();
    let offsets = lib.flat().iter().map(|&i| i - l as u32).collect();
    let k = lib.len();
    // Almost all mass on the fastest trajectory.
    let eps = 1e-4;
    let mut p = vec![eps; k];
    p[0] = 1.0 - eps * (k - 1) as f64;
    Lib { approach, cells, offsets, p, n: n as usize }
}

fn views(libs: &[Lib]) -> Vec<SampleVehicle<'_>> {
    libs.iter()
        .enumerate()
        .map(|(k, l)| SampleVehicle { approach: l.approach, p: &l.p, cells: &l.cells, offsets: &l.offsets, horizon: l.n, rank: k as u32, foot: None, prefer: None, queue: None })
        .collect()
}

#[test]
fn safety_layer_resolves_a_constructed_crossing_conflict() {
    // Both 3.5 cells before the box (cell centres): fastest trajectories meet at t = 3.
    let libs = [lib_for(Approach::West, 1.5, 2, 6), lib_for(Approach::South, 2.5, 2, 6)];
    let vs = views(&libs);
    let mut hits = 0;
    for cycle in 0..50 {
        let off = sample_profile(&vs, &mut cycle_rng(9, cycle), false);
        let on = sample_profile(&vs, &mut cycle_rng(9, cycle), true);
        // Same first draw: safety off keeps it.
        assert_eq!(off.safety.initial_conflicts, on.safety.initial_conflicts);
        if off.safety.initial_conflicts > 0 {
            hits += 1;
            assert!(off.safety.final_conflicts > 0);
            assert!(on.safety.intervened(), "cycle {cycle}");
        }
        assert_eq!(on.safety.final_conflicts, 0);
        assert!(find_conflicts(&vs, &on.choices).is_empty());
        // A library trajectory is kept whenever one is conflict-free.
        assert!(on.choices.iter().all(|c| c.trajectory.is_some()));
    }
    assert!(hits > 40, "the constructed case should conflict almost always ({hits})");
}

#[test]
fn safety_layer_holds_the_lower_ranked_vehicle_when_the_library_cannot_avoid() {
    // m = 1: one trajectory each (constant speed). East is 4 cells from the crossing cell, north
    // 3: north is in it at t = 3, east at t = 4 — a swept conflict no library trajectory avoids.
    let libs = [lib_for(Approach::West, 2.5, 1, 6), lib_for(Approach::South, 2.5, 1, 6)];
    let mut vs = views(&libs);
    // North (closer) goes first, as the planner's right-of-way order has it.
    vs[0].rank = 1;
    vs[1].rank = 0;
    let out = sample_profile(&vs, &mut cycle_rng(1, 0), true);
    assert!(out.safety.initial_conflicts > 0);
    assert_eq!(out.safety.final_conflicts, 0);
    assert_eq!(out.safety.holds, 1);
    // East is ranked second: it holds.
    assert_eq!(out.choices[0].kind, SampleKind::Hold);
    assert_eq!(out.choices[0].trajectory, None);
    assert_eq!(out.choices[1].trajectory, Some(0));
    // The other order: north holds, east keeps its only trajectory.
    vs[0].rank = 0;
    vs[1].rank = 1;
    let out = sample_profile(&vs, &mut cycle_rng(1, 0), true);
    assert_eq!(out.safety.final_conflicts, 0);
    assert_eq!((out.choices[0].trajectory, out.choices[1].kind), (Some(0), SampleKind::Hold));
}

/// Sampler inputs for the vehicles of a synthetic snapshot, with random distributions
/// (`concentration` small = nearly pure, as CE recommendations typically are).
fn synthetic_libs(n: usize, horizon: u32, rng: &mut rand_chacha::ChaCha8Rng, concentration: f64) -> Vec<Lib> {
    let geom = CrossroadGeometry::default();
    let settings = PlannerSettings { horizon_steps: horizon, ..Default::default() };
    let g = Grid::new(&geom, &settings).unwrap();
    let snap = Snapshot::synthetic(&geom, &settings, n).unwrap();
    snap.vehicles
        .iter()
        .map(|v| {
            let path = g.path_along(&v.route).unwrap();
            let ceim::core::grid::Projection::At(l) = path.project(v.along) else { panic!() };
            let lib = TrajectoryLibrary::generate(l, path.len() - 1, 2, horizon).unwrap();
            let w: Vec<f64> = (0..lib.len()).map(|_| rng.random::<f64>().powf(1.0 / concentration)).collect();
            let z: f64 = w.iter().sum();
            Lib {
                approach: v.approach,
                cells: lib.flat().iter().map(|&i| path.cells()[i as usize]).collect(),
                offsets: lib.flat().iter().map(|&i| i - l as u32).collect(),
                p: w.iter().map(|x| x / z).collect(),
                n: horizon as usize,
            }
        })
        .collect()
}

#[test]
fn safety_layer_removes_all_conflicts_on_random_fleets() {
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(11);
    let (mut conflicted, mut interventions, mut holds) = (0, 0, 0);
    for (n, horizon) in [(4usize, 6u32), (8, 6), (16, 6), (8, 10), (16, 10)] {
        for round in 0..30u64 {
            let libs = synthetic_libs(n, horizon, &mut rng, if round % 2 == 0 { 1.0 } else { 0.05 });
            let vs = views(&libs);
            let off = sample_profile(&vs, &mut cycle_rng(round, 0), false);
            let on = sample_profile(&vs, &mut cycle_rng(round, 0), true);
            assert_eq!(off.safety.final_conflicts as usize, find_conflicts(&vs, &off.choices).len());
            conflicted += (off.safety.final_conflicts > 0) as u32;
            assert_eq!(on.safety.final_conflicts, 0, "{n} vehicles, round {round}");
            assert!(find_conflicts(&vs, &on.choices).is_empty());
            if off.safety.final_conflicts > 0 {
                assert!(on.safety.intervened());
            }
            interventions += on.safety.changed_vehicles;
            holds += on.safety.holds;
            for (c, l) in on.choices.iter().zip(&libs) {
                if c.kind == SampleKind::Hold {
                    assert_eq!(c.trajectory, None);
                    assert!(l.cells.len() >= l.n);
                }
            }
        }
    }
    assert!(conflicted > 20 && interventions > 20, "conflicted {conflicted}, interventions {interventions}, holds {holds}");
}

#[test]
fn safety_off_reproduces_independent_sampling() {
    let settings = PlannerSettings { safety_layer: false, motion: MotionModel::Paper, ..Default::default() };
    let geom = CrossroadGeometry::default();
    let snap = Snapshot::synthetic(&geom, &settings, 4).unwrap();
    let mut planner = Planner::new(settings, geom).unwrap().with_seed(77);
    let clock = FakeClock::new();
    for cycle in 0..3 {
        let plan = planner.step(&snap, &clock).unwrap();
        let mut rng = cycle_rng(77, cycle);
        for v in plan.vehicles.iter().filter(|v| v.status == VehicleStatus::Planned) {
            let u: f64 = rng.random();
            let mut acc = 0.0;
            let mut k = v.p.len() - 1;
            for (i, &x) in v.p.iter().enumerate() {
                acc += x;
                if u * v.p.iter().sum::<f64>() < acc {
                    k = i;
                    break;
                }
            }
            assert_eq!(v.chosen, Some(k), "cycle {cycle} vehicle {}", v.id);
            assert_eq!(v.sample_kind, Some(SampleKind::Sampled));
        }
        assert_eq!(count_conflicts(&plan, &snap), plan.safety.final_conflicts);
    }
}

#[test]
fn safety_on_leaves_no_conflicts_in_planner_cycles() {
    // The paper reading's cell conflicts (`count_conflicts`); the body model's are checked by
    // `body_plans_leave_no_footprint_conflicts`.
    let geom = CrossroadGeometry::default();
    let settings = PlannerSettings { motion: MotionModel::Paper, ..Default::default() };
    let snap = Snapshot::synthetic(&geom, &settings, 4).unwrap();
    let mut planner = Planner::new(settings, geom).unwrap().with_seed(5);
    let clock = FakeClock::new();
    for _ in 0..3 {
        let plan = planner.step(&snap, &clock).unwrap();
        assert_eq!(count_conflicts(&plan, &snap), 0, "cycle {}", plan.cycle);
        assert_eq!(plan.safety.final_conflicts, 0);
        for v in &plan.vehicles {
            if v.sample_kind == Some(SampleKind::Hold) {
                assert!(v.trajectory.iter().all(|&c| c == v.trajectory[0]));
            }
            assert!(v.refinement.is_some() || v.refine_error.is_some());
        }
    }
}

#[test]
fn planner_is_deterministic_for_a_seed_and_caches_paths() {
    let geom = CrossroadGeometry::default();
    let settings = PlannerSettings::default();
    let snap = Snapshot::synthetic(&geom, &settings, 4).unwrap();
    let mut a = Planner::new(settings.clone(), geom.clone()).unwrap().with_seed(3);
    let mut b = Planner::new(settings, geom).unwrap().with_seed(3);
    let (ca, cb) = (FakeClock::new(), FakeClock::new());
    let mut prev: Option<Plan> = None;
    for _ in 0..3 {
        let pa = a.step(&snap, &ca).unwrap();
        let pb = b.step(&snap, &cb).unwrap();
        assert_eq!(pa, pb);
        if let Some(p) = &prev {
            for (x, y) in p.vehicles.iter().zip(&pa.vehicles) {
                assert!(Arc::ptr_eq(x.path.as_ref().unwrap(), y.path.as_ref().unwrap()), "path recomputed");
            }
        }
        // Fake clock: 1 ms per reading, 7 readings per step.
        let t = pa.timings;
        assert!((t.library.0 - 1e-3).abs() < 1e-9 && (t.ce.0 - 1e-3).abs() < 1e-9);
        assert!((t.cycle.0 - 6e-3).abs() < 1e-9, "{t:?}");
        prev = Some(pa);
    }
    // Another seed samples differently in some cycle (sampler level: cheap and certain).
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(2);
    let libs = synthetic_libs(8, 6, &mut rng, 1.0);
    let vs = views(&libs);
    let same = (0..20u64).all(|c| sample_profile(&vs, &mut cycle_rng(3, c), true) == sample_profile(&vs, &mut cycle_rng(3, c), true));
    let differs = (0..20u64).any(|c| sample_profile(&vs, &mut cycle_rng(3, c), true).choices != sample_profile(&vs, &mut cycle_rng(4, c), true).choices);
    assert!(same && differs);
}

#[test]
fn vehicles_outside_the_grid_are_reported_not_planned() {
    let geom = CrossroadGeometry::default();
    let mut far = state("far", Approach::North, Turn::Straight, 0.0);
    far.along = Meters(0.1); // 0.6 m of the arm lie outside the 2.4 m control zone
    let mut gone = state("gone", Approach::East, Turn::Left, 0.0);
    gone.along = gone.route.length();
    let snap = Snapshot { time: Seconds(1.0), vehicles: vec![far, state("in", Approach::West, Turn::Right, 0.45), gone] };
    let mut p = Planner::new(PlannerSettings { motion: MotionModel::Paper, ..Default::default() }, geom).unwrap();
    let plan = p.step(&snap, &FakeClock::new()).unwrap();
    assert_eq!(plan.vehicles[0].status, VehicleStatus::NotYetInGrid);
    assert_eq!(plan.vehicles[1].status, VehicleStatus::Planned);
    assert_eq!(plan.vehicles[2].status, VehicleStatus::LeftGrid);
    assert_eq!(p.last_instance().unwrap().vehicles.len(), 1);
    assert_eq!(plan.vehicles[1].library_size, 13);
    assert_eq!(plan.risk_points, 0);
}

#[test]
fn bad_snapshots_and_settings_are_errors_naming_the_cause() {
    let geom = CrossroadGeometry::default();
    let mut p = Planner::new(PlannerSettings::default(), geom.clone()).unwrap();
    let mut v = state("nan_car", Approach::West, Turn::Straight, 0.5);
    v.position = Point2::new(f64::NAN, 0.0);
    let e = p.step(&Snapshot { time: Seconds(0.0), vehicles: vec![v] }, &FakeClock::new()).unwrap_err();
    assert!(e.to_string().contains("nan_car"), "{e}");
    let v = state("twin", Approach::West, Turn::Straight, 0.5);
    let e = p.step(&Snapshot { time: Seconds(0.0), vehicles: vec![v.clone(), v] }, &FakeClock::new()).unwrap_err();
    assert!(matches!(e, PlannerError::BadVehicle { .. }) && e.to_string().contains("duplicate"), "{e}");
    let s = PlannerSettings { m: 8, horizon_steps: 24, ..Default::default() };
    let e = Planner::new(s, geom.clone()).err().unwrap();
    assert!(e.to_string().contains("planner.horizon_steps"), "{e}");
    let s = PlannerSettings { m: 2, horizon_steps: 12, epsilon: 0.005, ..Default::default() };
    let e = Planner::new(s, geom).err().unwrap();
    assert!(e.to_string().contains("planner.epsilon"), "{e}");
}

fn run_plan(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_ceim")).arg("plan").args(args).output().unwrap()
}

#[test]
fn ceim_plan_two_vehicle_matches_the_paper_qualitatively() {
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/scenarios/two-vehicle-paper-motion.toml");
    let out = run_plan(&[file, "--json", "--seed", "3"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let plan = &j["plan"];
    let vs = plan["vehicles"].as_array().unwrap();
    assert_eq!(vs.len(), 2);
    for v in vs {
        assert_eq!(v["status"]["kind"], "planned");
        assert_eq!(v["library_size"], 13);
        let p0: Vec<f64> = serde_json::from_value(v["p0"].clone()).unwrap();
        assert!((p0.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        assert_eq!(v["trajectory"].as_array().unwrap().len(), 6);
    }
    assert!(plan["risk_points"].as_u64().unwrap() > 0);
    // The CE recommendation lowers the collision objective: one vehicle yields.
    let (before, after) = (plan["ce"]["objective_at_p0"].as_f64().unwrap(), plan["ce"]["objective"].as_f64().unwrap());
    assert!(after < 0.5 * before, "objective {before} -> {after} (status {})", plan["ce"]["status"]);
    // Yield: the probability of being in the crossing cell at the earliest step (t = 3) —
    // the fastest trajectories — is high for one vehicle and low for the other.
    let inst = &j["ce_instance"];
    let first = inst["risk_points"].as_array().unwrap().iter().find(|r| r["cell"][2] == 3).expect("risk point at t = 3");
    let mass: Vec<f64> = first["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            let p: Vec<f64> = serde_json::from_value(vs[m["vehicle"].as_u64().unwrap() as usize]["p"].clone()).unwrap();
            m["trajectories"].as_array().unwrap().iter().map(|k| p[k.as_u64().unwrap() as usize]).sum()
        })
        .collect();
    assert_eq!(mass.len(), 2);
    let (lo, hi) = (mass[0].min(mass[1]), mass[0].max(mass[1]));
    assert!(lo < 0.1 && hi > 2.0 * lo, "first-come masses {mass:?}");
    // Text output and a bad path.
    let out = run_plan(&[file]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("risk points") && text.contains("CE:") && text.contains("time (ms)"));
    let out = run_plan(&["/nonexistent/x.toml"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/x.toml") && err.lines().count() == 1, "{err}");
}

#[test]
fn body_plans_leave_no_footprint_conflicts() {
    // The default model: every planned vehicle gets a motion and its footprint, and no two
    // vehicles' chosen footprints share a cell at any step t >= 1 (vehicles of one approach may keep
    // sharing a cell they share now).
    let geom = CrossroadGeometry::default();
    let settings = PlannerSettings::default();
    let snap = Snapshot::synthetic(&geom, &settings, 4).unwrap();
    let mut planner = Planner::new(settings, geom).unwrap().with_seed(5);
    let clock = FakeClock::new();
    for _ in 0..3 {
        let plan = planner.step(&snap, &clock).unwrap();
        assert_eq!(plan.safety.final_conflicts, 0);
        let planned: Vec<_> = plan.vehicles.iter().filter(|v| v.status == VehicleStatus::Planned).collect();
        for v in &planned {
            assert!(v.motion.is_some() && !v.footprint.is_empty(), "{}", v.id);
        }
        for (a, va) in planned.iter().enumerate() {
            for vb in &planned[a + 1..] {
                for t in 1..va.footprint.len().min(vb.footprint.len()) {
                    let shared: Vec<_> = va.footprint[t].iter().filter(|c| vb.footprint[t].contains(c)).collect();
                    assert!(shared.is_empty(), "{} and {} share {shared:?} at step {t}", va.id, vb.id);
                }
            }
        }
    }
}

#[test]
fn the_safety_layer_overrides_to_the_most_preferred_free_trajectory() {
    // The crossing of the first test, each recommendation on its fastest trajectory alone (as
    // the planner draws with `floor_draws = false`): the redraws cannot resolve the conflict,
    // the second vehicle is settled onto a free trajectory. Among those (all at p = 0) it takes
    // the one its `prefer` ranks highest; without `prefer`, the first in library order.
    let mut libs = [lib_for(Approach::West, 1.5, 2, 6), lib_for(Approach::South, 2.5, 2, 6)];
    for l in libs.iter_mut() {
        l.p.iter_mut().for_each(|x| *x = 0.0);
        l.p[0] = 1.0;
    }
    let k = libs[1].p.len();
    let free: Vec<usize> = {
        let vs = views(&libs);
        (0..k)
            .filter(|&t| {
                let c = [Choice { trajectory: Some(0), kind: SampleKind::Sampled }, Choice { trajectory: Some(t), kind: SampleKind::Sampled }];
                find_conflicts(&vs, &c).is_empty()
            })
            .collect()
    };
    assert!(free.len() >= 2, "the constructed case needs several free trajectories ({free:?})");
    assert!(!free.contains(&0), "the fastest trajectories must conflict");
    let prefer: Vec<f64> = (0..k).map(|t| t as f64).collect();
    let mut vs = views(&libs);
    let plain = sample_profile(&vs, &mut cycle_rng(1, 0), true);
    assert_eq!(plain.choices[1].trajectory, Some(free[0]));
    vs[1].prefer = Some(&prefer);
    let out = sample_profile(&vs, &mut cycle_rng(1, 0), true);
    assert_eq!(out.choices[0].trajectory, Some(0));
    assert_eq!((out.choices[1].trajectory, out.choices[1].kind), (Some(*free.last().unwrap()), SampleKind::Override));
    assert_eq!(out.safety.final_conflicts, 0);
}
