//! Refinement of one vehicle: 6 and 12 segments, fast path and Clarabel path, solver reuse on
//! and off, and a cold start (new `Refiner`, KKT factorisation included). Prints medians.

use ceim::core::corridor::{Corridor, GridFrame};
use ceim::core::ids::Cell;
use ceim::core::refine::{RefineOptions, Refiner, StartState};
use ceim::core::settings::{PlannerSettings, VehicleLimits};
use ceim::core::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use criterion::{criterion_group, Criterion};
use std::hint::black_box;
use std::time::Instant;

struct Case {
    name: &'static str,
    settings: PlannerSettings,
    limits: VehicleLimits,
    corridor: Corridor,
    start: StartState,
}

fn case(name: &'static str, cell: f64, step: f64, limits: VehicleLimits, cells: &[(i32, i32)], speed: f64) -> Case {
    let settings = PlannerSettings { cell_size_m: Meters(cell), step_s: Seconds(step), ..PlannerSettings::default() };
    let frame = GridFrame::new(Point2::new(-40.0, -40.0), Meters(cell)).expect("frame");
    let cs: Vec<Cell> = cells.iter().map(|&(x, y)| Cell::new(x, y)).collect();
    let start = StartState::from_speed_heading(frame.centre(cs[0]), MetersPerSecond(speed), Radians(0.0), MetersPerSecond2(0.0));
    let corridor = Corridor::build(&cs, &frame, Seconds(step), start.pos).expect("corridor");
    Case { name, settings, limits, corridor, start }
}

fn cases() -> Vec<Case> {
    let road = VehicleLimits {
        length_m: Meters(4.5),
        width_m: Meters(1.8),
        max_speed_mps: MetersPerSecond(13.9),
        max_accel_mps2: MetersPerSecond2(2.6),
        max_decel_mps2: MetersPerSecond2(4.5),
    };
    vec![
        // lab, 6 segments, straight at the grid's speed: the fast path's home ground
        case("lab6_straight", 0.3, 0.6, VehicleLimits::default(), &[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0)], 0.45),
        // lab, 6 segments, L-shaped turn: bounds become active
        case("lab6_turn", 0.3, 0.6, VehicleLimits::default(), &[(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (2, 3), (2, 4)], 0.5),
        // lab, 6 segments, from rest at a cell centre: the configured problem is infeasible,
        // solved after the relaxation ladder (time stretch) — the worst case of the chain
        case("lab6_from_rest", 0.3, 0.6, VehicleLimits::default(), &[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0)], 0.0),
        // road, 12 segments, straight
        case(
            "road12_straight",
            5.0,
            0.5,
            road,
            &[(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0), (6, 0), (7, 0), (8, 0), (9, 0), (10, 0), (11, 0), (12, 0)],
            9.5,
        ),
        // road, 12 segments (12 pieces; waits split moves), turn at 5 m/s plan
        case(
            "road12_turn",
            5.0,
            0.5,
            road,
            &[(0, 0), (0, 0), (1, 0), (1, 0), (2, 0), (2, 0), (2, 1), (2, 1), (2, 2), (2, 2), (2, 3), (2, 3), (2, 4)],
            4.0,
        ),
    ]
}

fn variants() -> [(&'static str, RefineOptions); 3] {
    let d = RefineOptions::default();
    [
        ("fast_path", d),
        ("clarabel_reuse", RefineOptions { fast_path: false, ..d }),
        ("clarabel_fresh", RefineOptions { fast_path: false, reuse_solver: false, ..d }),
    ]
}

fn median_us(mut f: impl FnMut(), iters: usize) -> f64 {
    for _ in 0..iters / 10 + 1 {
        f();
    }
    let mut t: Vec<f64> = (0..iters)
        .map(|_| {
            let a = Instant::now();
            f();
            a.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(|a, b| a.total_cmp(b));
    t[t.len() / 2]
}

fn print_medians() {
    println!("refine medians (µs), one vehicle:");
    for c in cases() {
        for (vname, opts) in variants() {
            let mut r = Refiner::new(&c.settings, opts).expect("refiner");
            let res = r.refine(&c.corridor, &c.start, &c.limits).expect("refine");
            let status = format!("{:?}", res.status);
            let us = median_us(|| {
                black_box(r.refine(&c.corridor, &c.start, &c.limits).ok());
            }, 300);
            println!("  {:<16} {:<15} {:>9.1} µs  pieces {:>2}  status {status} relaxed {:?}", c.name, vname, us, res.trajectory.pieces.len(), res.relaxed);
        }
        let us = median_us(|| {
            let mut r = Refiner::new(&c.settings, RefineOptions::default()).expect("refiner");
            black_box(r.refine(&c.corridor, &c.start, &c.limits).ok());
        }, 100);
        println!("  {:<16} {:<15} {:>9.1} µs  (new Refiner: KKT factorisation + solve)", c.name, "cold", us);
    }
}

fn bench(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("refine");
    g.sample_size(30);
    for c in cases() {
        for (vname, opts) in variants() {
            let mut r = Refiner::new(&c.settings, opts).expect("refiner");
            g.bench_function(format!("{}/{}", c.name, vname), |b| {
                b.iter(|| black_box(r.refine(&c.corridor, &c.start, &c.limits).ok()))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    print_medians();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
