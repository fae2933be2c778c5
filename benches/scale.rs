//! Planning cycle vs concurrent vehicles at road scale (issue 9): `Planner::step` on 4, 8, 16 and
//! 32 vehicles queued on the four approaches of the road crossroad (settings of
//! `scenarios/road/flow-600.toml`: 5 m cells, N = 6, 13 trajectories per vehicle; the table also
//! with N = 10, 89 trajectories), 7 m apart from
//! the box edge outwards, driving at 5 m/s, turns cycling straight/left/right. After criterion's
//! report a table of medians per stage (from the cycle's own stage timings; wall clock, so inflated
//! on a loaded machine) is printed. Run: `cargo bench --bench scale`.

use ceim::config::Scenario;
use ceim::core::ids::VehicleId;
use ceim::core::planner::{Planner, Snapshot, StageClock, VehicleState};
use ceim::core::settings::{Approach, Preference, Turn};
use ceim::core::units::{Meters, MetersPerSecond, Seconds};
use criterion::{BenchmarkId, Criterion};
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

struct Clock(Instant);
impl StageClock for Clock {
    fn now(&self) -> Seconds { Seconds(self.0.elapsed().as_secs_f64()) }
}

const FLEETS: [usize; 4] = [4, 8, 16, 32];

fn snapshot(sc: &Scenario, n: usize) -> Snapshot {
    let turns = [Turn::Straight, Turn::Left, Turn::Right];
    let vehicles = (0..n)
        .map(|k| {
            let (a, r) = (k % 4, k / 4);
            VehicleState::on_crossroad_route(
                VehicleId::new(format!("{}{r}", &Approach::ALL[a].name()[..1])),
                &sc.geometry,
                Approach::ALL[a],
                turns[(a + r) % 3],
                0,
                Meters(5.0 + 7.0 * r as f64),
                MetersPerSecond(5.0),
                Preference::default(),
                sc.vtypes["car"],
            )
            .unwrap()
        })
        .collect();
    Snapshot { time: Seconds::ZERO, vehicles }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let sc = Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/road/flow-600.toml")).unwrap();
    let mut c = Criterion::default().configure_from_args().sample_size(10).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_millis(500));
    let mut g = c.benchmark_group("scale_cycle");
    for n in FLEETS {
        let snap = snapshot(&sc, n);
        let mut p = Planner::new(sc.planner.clone(), sc.geometry.clone()).unwrap().with_seed(1);
        let clock = Clock(Instant::now());
        g.bench_function(BenchmarkId::from_parameter(format!("{n}veh")), |b| b.iter(|| black_box(p.step(black_box(&snap), &clock).unwrap())));
    }
    g.finish();
    c.final_summary();
    println!("\nroad-scale planning cycle, medians over 15 cycles (ms); growth = cycle / cycle of the previous fleet size:");
    println!("{:>4} {:>5} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7}", "veh", "traj", "planned", "library", "risk", "ce", "sample", "refine", "cycle", "growth");
    // N = 6 (13 trajectories, the flow scenarios' setting) and N = 10 (89 trajectories).
    for horizon in [6u32, 10] {
        let mut settings = sc.planner.clone();
        settings.horizon_steps = horizon;
        let mut prev: Option<f64> = None;
        for n in FLEETS {
            let snap = snapshot(&sc, n);
            let mut p = Planner::new(settings.clone(), sc.geometry.clone()).unwrap().with_seed(1);
            let clock = Clock(Instant::now());
            let mut t: [Vec<f64>; 6] = Default::default();
            let (mut planned, mut traj) = (0, 0);
            for _ in 0..15 {
                let plan = p.step(&snap, &clock).unwrap();
                planned = plan.vehicles.iter().filter(|v| v.library_size > 0).count();
                traj = plan.vehicles.iter().map(|v| v.library_size).max().unwrap_or(0);
                let s = plan.timings;
                for (k, d) in [s.library, s.risk, s.ce, s.sample, s.refine, s.cycle].into_iter().enumerate() {
                    t[k].push(d.0 * 1e3);
                }
            }
            let m: Vec<f64> = t.into_iter().map(median).collect();
            let growth = prev.map_or("–".to_string(), |q| format!("{:.1}x", m[5] / q));
            prev = Some(m[5]);
            println!("{n:>4} {traj:>5} {planned:>8} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {growth:>7}", m[0], m[1], m[2], m[3], m[4], m[5]);
        }
    }
}
