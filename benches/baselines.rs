//! Criterion benchmarks of one cycle of each baseline method (`fcfs`, `ne`, `mpc`, and `ce` for
//! reference) at 2/4/8 vehicles on synthetic lab-scale crossroad snapshots (a fresh method per
//! iteration, so FCFS and NE really allocate/solve instead of driving a commitment). Prints a
//! table of medians after criterion's report. Run: `cargo bench --bench baselines`.

use ceim::core::baselines::{build, PlannerMethod};
use ceim::core::planner::{Snapshot, StageClock};
use ceim::core::settings::{CrossroadGeometry, PlannerSettings};
use ceim::core::units::Seconds;
use criterion::{BenchmarkId, Criterion};
use std::hint::black_box;
use std::time::{Duration, Instant};

struct Clock(Instant);
impl StageClock for Clock {
    fn now(&self) -> Seconds { Seconds(self.0.elapsed().as_secs_f64()) }
}

const METHODS: [(&str, PlannerMethod); 4] = [("fcfs", PlannerMethod::Fcfs), ("ne", PlannerMethod::Ne), ("mpc", PlannerMethod::Mpc), ("ce", PlannerMethod::Ce)];
const FLEETS: [usize; 3] = [2, 4, 8];

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let geom = CrossroadGeometry::default();
    let settings = PlannerSettings::default();
    let mut c = Criterion::default().configure_from_args().measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(300)).sample_size(20);
    let mut table = Vec::new();
    for (m, pm) in METHODS {
        let mut g = c.benchmark_group(format!("baseline_{m}"));
        for n in FLEETS {
            let snap = Snapshot::synthetic(&geom, &settings, n).unwrap();
            g.bench_with_input(BenchmarkId::from_parameter(n), &snap, |b, s| {
                b.iter(|| {
                    let mut meth = build(pm, settings.clone(), geom.clone(), 1).unwrap();
                    black_box(meth.step(s, &Clock(Instant::now())).unwrap())
                })
            });
            let mut xs = Vec::new();
            for _ in 0..30 {
                let mut meth = build(pm, settings.clone(), geom.clone(), 1).unwrap();
                let t = Instant::now();
                black_box(meth.step(&snap, &Clock(Instant::now())).unwrap());
                xs.push(t.elapsed().as_secs_f64());
            }
            table.push((m, n, median(xs)));
        }
        g.finish();
    }
    println!("\nmedian wall time of one cycle (fresh method, incl. construction):");
    println!("{:<6} {:>8} {:>12}", "method", "vehicles", "median_ms");
    for (m, n, t) in table {
        println!("{m:<6} {n:>8} {:>12.3}", t * 1e3);
    }
}
