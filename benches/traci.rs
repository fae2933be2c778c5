//! Per-step cost of the closed loop over TraCI: N vehicles subscribed (9 variables each), a
//! setSpeed for every vehicle each step, one simulation step — ceim's Rust client next to SUMO's
//! own Python client (`scripts/bench-traci-python`) on the same scenario, in the same run.
//!
//!     cargo bench --bench traci
//!
//! Prints criterion's estimate and, per N, the median of 1000 individually timed steps for each
//! client and their ratio.

use ceim::sumo::launch::{find_sumo, LaunchOptions, Sumo};
use ceim::traci::{VehVar, VehicleId};
use criterion::Criterion;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const STEP_LENGTH: &str = "0.1";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// N vehicles standing on the four approaches of the road crossroad (N/4 per arm, 6 m apart).
fn write_routes(dir: &Path, n: usize) -> PathBuf {
    let mut s = String::from(
        "<routes>\n  <vType id=\"car\" length=\"4\" width=\"1.8\" minGap=\"1\" accel=\"2.6\" decel=\"4.5\" maxSpeed=\"13.89\" sigma=\"0\"/>\n",
    );
    let arms = [("north_in", "south_out"), ("east_in", "west_out"), ("south_in", "north_out"), ("west_in", "east_out")];
    for k in 0..n {
        let (from, to) = arms[k % 4];
        let pos = 5.0 + 6.0 * (k / 4) as f64;
        s.push_str(&format!(
            "  <vehicle id=\"v{k}\" type=\"car\" depart=\"0\" departPos=\"{pos}\" departSpeed=\"0\" departLane=\"0\"><route edges=\"{from} {to}\"/></vehicle>\n"
        ));
    }
    s.push_str("</routes>\n");
    let p = dir.join(format!("bench{n}.rou.xml"));
    std::fs::write(&p, s).expect("write routes");
    p
}

struct Loop {
    sumo: Sumo,
    ids: Vec<VehicleId>,
    n: usize,
}

impl Loop {
    fn start(net: &Path, routes: &Path, log: PathBuf, n: usize) -> Loop {
        let args = vec![
            "-n".to_string(),
            net.display().to_string(),
            "-r".to_string(),
            routes.display().to_string(),
            "--step-length".to_string(),
            STEP_LENGTH.to_string(),
            "--no-step-log".to_string(),
            "--seed".to_string(),
            "1".to_string(),
            // the vehicles stand still: never teleport them away
            "--time-to-teleport".to_string(),
            "-1".to_string(),
        ];
        let mut sumo = Sumo::launch(&LaunchOptions::new(args, log)).unwrap_or_else(|e| panic!("{e}"));
        sumo.client.set_auto_subscribe(&VehVar::ALL);
        let mut l = Loop { sumo, ids: Vec::new(), n };
        for _ in 0..20 {
            l.step();
        }
        assert_eq!(l.ids.len(), n, "not every vehicle departed");
        l
    }

    #[inline]
    fn step(&mut self) {
        for id in &self.ids {
            self.sumo.client.set_speed(id, 0.0);
        }
        let r = self.sumo.client.step(0.0).unwrap_or_else(|e| panic!("{e}"));
        for id in &r.departed {
            self.sumo.client.set_speed_mode(id, 32);
            self.ids.push(id.clone());
        }
        assert!(r.command_errors.is_empty(), "{:?}", r.command_errors);
        assert_eq!(r.vehicles.len(), self.ids.len(), "t={} departed={:?} arrived={:?} min_expected={}", r.time, r.departed, r.arrived, r.min_expected);
        std::hint::black_box(&r);
    }
}

fn median_us(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn python_median(sumo: &Path, net: &Path, routes: &Path, steps: usize) -> Option<f64> {
    let py = root().join(".venv-sumo/bin/python");
    let out = Command::new(&py)
        .arg(root().join("scripts/bench-traci-python"))
        .args(["--sumo", &sumo.display().to_string()])
        .args(["--net", &net.display().to_string()])
        .args(["--routes", &routes.display().to_string()])
        .args(["--steps", &steps.to_string(), "--step-length", STEP_LENGTH])
        .output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            eprintln!("python bench failed: {}", String::from_utf8_lossy(&o.stderr));
            return None;
        }
        Err(e) => {
            eprintln!("cannot run {}: {e}", py.display());
            return None;
        }
    };
    // traci.start may print "Retrying in 1 seconds" on stdout: the result is the last line
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().rev().find(|l| l.starts_with('{'))?;
    let v: serde_json::Value = serde_json::from_str(line).ok()?;
    v.get("median_us")?.as_f64()
}

fn main() {
    // `cargo bench` passes --bench; under `cargo test --all-targets` run a quick smoke version
    let full = std::env::args().any(|a| a == "--bench");
    let steps = if full { 1000 } else { 20 };
    let mut c = Criterion::default()
        .configure_from_args()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    // the pure decoder on a real SUMO 1.28 step reply (fixture with a long-form subscription)
    let fixture = std::fs::read(root().join("tests/fixtures/traci/step_long_form.bin")).expect("fixture");
    c.bench_function("proto_decode_step_reply_fixture", |b| {
        b.iter(|| {
            let (body, _) = ceim::traci::proto::split_message(&fixture).unwrap().unwrap();
            std::hint::black_box(ceim::traci::proto::decode_reply(body, &[ceim::traci::proto::Expect::Step]).unwrap())
        })
    });
    let dir = std::env::temp_dir().join(format!("ceim-bench-traci-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("bench dir");
    let net = root().join("sumo-nets/road/crossroad.net.xml");
    let sumo_bin = find_sumo(false).unwrap_or_else(|e| panic!("{e}"));
    let mut summary = Vec::new();
    for n in [4usize, 16, 64] {
        let routes = write_routes(&dir, n);
        let mut l = Loop::start(&net, &routes, dir.join(format!("sumo{n}.log")), n);
        c.bench_function(&format!("traci_step_{n}_vehicles"), |b| {
            b.iter_custom(|iters| {
                let t0 = Instant::now();
                for _ in 0..iters {
                    l.step();
                }
                t0.elapsed()
            })
        });
        let mut samples = Vec::with_capacity(steps);
        for _ in 0..steps {
            let t0 = Instant::now();
            l.step();
            samples.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        assert_eq!(l.n, l.ids.len());
        let _ = l.sumo.close();
        let rust = median_us(samples);
        let py = python_median(&sumo_bin, &net, &routes, steps);
        summary.push((n, rust, py));
    }
    c.final_summary();
    println!("\nTraCI closed-loop step (median of {steps} steps; setSpeed for every vehicle + step + 9 subscribed variables each):");
    for (n, rust, py) in summary {
        match py {
            Some(p) => println!("  {n:>3} vehicles: rust {rust:8.1} us   python-traci {p:8.1} us   python/rust {:.2}x", p / rust),
            None => println!("  {n:>3} vehicles: rust {rust:8.1} us   python-traci (failed)"),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
