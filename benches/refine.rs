//! Refinement of one vehicle: 6 and 12 segments, fast path and Clarabel path, solver reuse on
//! and off, and a cold start (new `Refiner`, KKT factorisation included); then the stored
//! planner corridors of `tests/fixtures/refine/planner_corridors.json` (what `Planner::step`
//! refines; many infeasible) with the stage counts. Prints wall-clock medians and CPU time per
//! call (the thread's CPU clock: the machine is shared, so wall-clock includes waiting).

use ceim::core::corridor::{Corridor, GridFrame};
use ceim::core::ids::Cell;
use ceim::core::refine::{RefineOptions, RefineStatus, Refiner, StartState};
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

/// CPU time of the calling thread, seconds (`NAN` if unavailable).
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes into the timespec we own.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Mean CPU µs per call of `f`, repeated until 0.2 s of CPU time.
fn cpu_us(mut f: impl FnMut()) -> f64 {
    let c0 = thread_cpu_s();
    let mut runs = 0usize;
    loop {
        f();
        runs += 1;
        let c = thread_cpu_s() - c0;
        if c.is_nan() || c >= 0.2 || runs >= 100_000 {
            return c * 1e6 / runs as f64;
        }
    }
}

#[path = "../tests/refine_support/mod.rs"]
mod refine_support;
use refine_support::planner_corridors;

fn print_planner_corridors() {
    let (cases, limits) = planner_corridors();
    let mut r = Refiner::new(&PlannerSettings::default(), RefineOptions::default()).expect("refiner");
    for (c, s) in &cases {
        black_box(r.refine(c, s, &limits).ok());
    }
    r.reset_stats();
    let mut by: std::collections::BTreeMap<&'static str, Vec<f64>> = Default::default();
    let mut all = Vec::new();
    for _ in 0..5 {
        for (c, s) in &cases {
            let t = Instant::now();
            let res = r.refine(c, s, &limits).expect("refine");
            let us = t.elapsed().as_secs_f64() * 1e6;
            let k = match res.status {
                RefineStatus::FastPath => "fast_path",
                RefineStatus::ActiveSet { .. } => "active_set",
                RefineStatus::Optimal { .. } => "clarabel",
                RefineStatus::Fallback { .. } => "fallback",
            };
            by.entry(k).or_default().push(us);
            all.push(us);
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let cpu = cpu_us(|| {
        for (c, s) in &cases {
            black_box(r.refine(c, s, &limits).ok());
        }
    }) / cases.len() as f64;
    println!("planner corridors ({} stored, 5 passes): median {:.1} µs wall, mean {:.1} µs CPU per vehicle", cases.len(), med(&mut all), cpu);
    for (k, v) in by.iter_mut() {
        println!("  {:<12} {:>5} calls  median {:>9.1} µs wall", k, v.len(), med(v));
    }
    println!("  stats (5 passes + the CPU-time loop): {:?}", r.stats());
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
            let cpu = cpu_us(|| {
                black_box(r.refine(&c.corridor, &c.start, &c.limits).ok());
            });
            println!("  {:<16} {:<15} {:>9.1} µs  cpu {:>9.1} µs  pieces {:>2}  status {status} relaxed {:?}", c.name, vname, us, cpu, res.trajectory.pieces.len(), res.relaxed);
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
    print_planner_corridors();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
