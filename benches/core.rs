//! Criterion benchmarks of the planner's hot paths: trajectory library (Alg. 1 + preferences),
//! risk map (+ CE instance), and the whole `Planner::step` cycle, at 2/4/8/16 vehicles with 13
//! (m = 2, N = 6) and 89 (m = 2, N = 10) trajectories, on synthetic lab-scale crossroad snapshots.
//! After criterion's own report a table of medians (from `Planner::step`'s stage timings) is
//! printed (`core` = the cycle without refinement), and the cost of the kinematic feasibility
//! filter (`core::feasibility`, `planner.kinematic_filter`) per library. Run:
//! `cargo bench --bench core`.

use ceim::core::feasibility::{filter_library, AlongState, Kinematics};
use ceim::core::grid::{Grid, GridPath, Projection};
use ceim::core::library::{preferences, TrajectoryLibrary};
use ceim::core::planner::{Planner, Snapshot, StageClock};
use ceim::core::risk::{LibraryCells, RiskMap};
use ceim::core::settings::{CrossroadGeometry, PlannerSettings, RiskForm};
use ceim::core::ce::CeVehicle;
use ceim::core::settings::VehicleLimits;
use ceim::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Seconds};
use criterion::{BenchmarkId, Criterion};
use std::hint::black_box;
use std::time::{Duration, Instant};

struct Clock(Instant);
impl StageClock for Clock {
    fn now(&self) -> Seconds { Seconds(self.0.elapsed().as_secs_f64()) }
}

const CONFIGS: [(u32, usize); 2] = [(6, 13), (10, 89)];
const FLEETS: [usize; 4] = [2, 4, 8, 16];

fn settings(horizon: u32) -> PlannerSettings { PlannerSettings { m: 2, horizon_steps: horizon, ..Default::default() } }

/// Paths and start indices of a synthetic snapshot.
fn paths(geom: &CrossroadGeometry, s: &PlannerSettings, n: usize) -> Vec<(Vec<ceim::core::ids::Cell>, usize)> {
    let grid = Grid::new(geom, s).unwrap();
    let snap = Snapshot::synthetic(geom, s, n).unwrap();
    snap.vehicles
        .iter()
        .map(|v| {
            let p = grid.path_along(&v.route).unwrap();
            let Projection::At(l) = p.project(v.along) else { panic!("vehicle outside the grid") };
            (p.cells().to_vec(), l)
        })
        .collect()
}

/// A lab-scale straight path with a vehicle at the centre of its fourth cell at half its top
/// speed (some trajectories of the library are dropped, most kept).
fn filter_input(geom: &CrossroadGeometry, s: &PlannerSettings) -> (GridPath, usize, AlongState) {
    let grid = Grid::new(geom, s).unwrap();
    let snap = Snapshot::synthetic(geom, s, 1).unwrap();
    let path = grid.path_along(&snap.vehicles[0].route).unwrap();
    let l = 3;
    let (a, b) = path.exact_range(l);
    let start = AlongState { along: Meters(0.5 * (a.0 + b.0)), speed: MetersPerSecond(0.5), accel: MetersPerSecond2::ZERO };
    (path, l, start)
}

fn bench(c: &mut Criterion) {
    let geom = CrossroadGeometry::default();
    let mut g = c.benchmark_group("library");
    for (horizon, k) in CONFIGS {
        let s = settings(horizon);
        g.bench_function(BenchmarkId::from_parameter(format!("1veh_{k}traj")), |b| {
            let mut lib = TrajectoryLibrary::default();
            b.iter(|| {
                lib.regenerate(black_box(3), 30, 2, horizon).unwrap();
                black_box(preferences(&lib, Default::default(), s.efficiency_unit, s.cell_size_m, s.epsilon).unwrap());
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("feasibility");
    for (horizon, k) in CONFIGS {
        let s = settings(horizon);
        let (path, l, start) = filter_input(&geom, &s);
        let kin = Kinematics::of_refiner(&VehicleLimits::default(), s.bezier_degree);
        g.bench_function(BenchmarkId::from_parameter(format!("1veh_{k}traj")), |b| {
            let mut lib = TrajectoryLibrary::default();
            b.iter(|| {
                lib.regenerate(l, path.len() - 1, 2, horizon).unwrap();
                black_box(filter_library(&mut lib, &path, start, &kin, s.step_s, s.cell_size_m, s.kinematic_slack_m));
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("risk");
    for (horizon, k) in CONFIGS {
        for n in [4usize, 16] {
            let s = settings(horizon);
            let ps = paths(&geom, &s, n);
            let libs: Vec<TrajectoryLibrary> =
                ps.iter().map(|(p, l)| TrajectoryLibrary::generate(*l, p.len() - 1, 2, horizon).unwrap()).collect();
            let ce: Vec<CeVehicle> = libs
                .iter()
                .map(|l| CeVehicle { id: "v".into(), p0: vec![1.0 / l.len() as f64; l.len()], s: vec![0.0; l.len()] })
                .collect();
            g.bench_function(BenchmarkId::from_parameter(format!("{n}veh_{k}traj")), |b| {
                let mut map = RiskMap::default();
                b.iter(|| {
                    let inputs: Vec<LibraryCells<'_>> = ps
                        .iter()
                        .zip(&libs)
                        .map(|((p, l), lib)| LibraryCells { path: p, l: *l, indices: lib.flat(), horizon: lib.horizon() })
                        .collect();
                    map.rebuild(&inputs);
                    black_box(map.to_ce_instance(ce.clone(), 1e-4, 2, RiskForm::Product));
                })
            });
        }
    }
    g.finish();

    let mut g = c.benchmark_group("cycle");
    for (horizon, k) in CONFIGS {
        for n in FLEETS {
            let s = settings(horizon);
            let snap = Snapshot::synthetic(&geom, &s, n).unwrap();
            let mut planner = Planner::new(s, geom.clone()).unwrap().with_seed(1);
            let clock = Clock(Instant::now());
            g.bench_function(BenchmarkId::from_parameter(format!("{n}veh_{k}traj")), |b| {
                b.iter(|| black_box(planner.step(&snap, &clock).unwrap()))
            });
        }
    }
    g.finish();
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median wall time of regenerating a library and filtering it, and of regenerating alone.
fn print_filter_cost() {
    let geom = CrossroadGeometry::default();
    println!("\nkinematic filter (core::feasibility), one library, median of 15 batches of 2000 (µs)");
    println!("{:>6} {:>11} {:>15} {:>8} {:>7}", "traj", "regenerate", "+ filter", "filter", "kept");
    for (horizon, k) in CONFIGS {
        let s = settings(horizon);
        let (path, l, start) = filter_input(&geom, &s);
        let kin = Kinematics::of_refiner(&VehicleLimits::default(), s.bezier_degree);
        let mut lib = TrajectoryLibrary::default();
        let batch = |filter: bool, lib: &mut TrajectoryLibrary| {
            let t = Instant::now();
            for _ in 0..2000 {
                lib.regenerate(l, path.len() - 1, 2, horizon).unwrap();
                if filter {
                    black_box(filter_library(lib, &path, start, &kin, s.step_s, s.cell_size_m, s.kinematic_slack_m));
                }
                black_box(&*lib);
            }
            t.elapsed().as_secs_f64() / 2000.0 * 1e6
        };
        let gen = median((0..15).map(|_| batch(false, &mut lib)).collect());
        let both = median((0..15).map(|_| batch(true, &mut lib)).collect());
        println!("{k:>6} {gen:>11.3} {both:>15.3} {:>8.3} {:>7}", both - gen, lib.len());
    }
}

fn print_medians() {
    let geom = CrossroadGeometry::default();
    println!("\nmedian stage times of Planner::step (ms), 20 cycles each");
    println!(
        "{:>8} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "vehicles", "traj", "library", "risk", "ce", "sample", "refine", "core", "cycle"
    );
    for (horizon, k) in CONFIGS {
        for n in FLEETS {
            let s = settings(horizon);
            let snap = Snapshot::synthetic(&geom, &s, n).unwrap();
            let mut planner = Planner::new(s, geom.clone()).unwrap().with_seed(1);
            let clock = Clock(Instant::now());
            let plans: Vec<_> = (0..20).map(|_| planner.step(&snap, &clock).unwrap()).collect();
            let m = |f: fn(&ceim::core::planner::Plan) -> f64| median(plans.iter().map(|p| f(p) * 1e3).collect());
            println!(
                "{n:>8} {k:>6} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
                m(|p| p.timings.library.0),
                m(|p| p.timings.risk.0),
                m(|p| p.timings.ce.0),
                m(|p| p.timings.sample.0),
                m(|p| p.timings.refine.0),
                m(|p| p.timings.cycle.0 - p.timings.refine.0),
                m(|p| p.timings.cycle.0)
            );
        }
    }
}

fn main() {
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_millis(800))
        .sample_size(10)
        .configure_from_args();
    bench(&mut c);
    c.final_summary();
    print_medians();
    print_filter_cost();
}
