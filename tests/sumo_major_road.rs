//! `[sumo] major_road` against the real SUMO binary of the project venv: a north and an east
//! car going straight reach the lab box together; under `sumo-priority` the car on the major
//! road drives through without slowing down and leaves first, the other one slows down for it
//! (yields), with either road major. The run uses the matching net variant, and nobody collides.

mod support;
use support::{root};
use ceim::report::output::{RunStatus, Summary};
use ceim::sumo::run::{run, RunOptions};
use std::collections::HashMap;

fn scenario(major: &str) -> String {
    let net = root().join("sumo-nets/lab/crossroad.net.xml");
    let car = |id: &str, approach: &str| {
        format!(
            "[[vehicles]]\nid = \"{id}\"\napproach = \"{approach}\"\nturn = \"straight\"\nstart_offset_m = 1.2\ndepart_s = 0.0\ndepart_speed_mps = 0.5\nalpha = 0.0\nbeta = 1.0\n\n"
        )
    };
    format!(
        "name = \"major-{major}\"\nseed = 1\n\n[geometry]\nlane_width_m = 0.3\nlanes_per_direction = 1\narm_length_m = 3.0\ncontrol_zone_m = 2.4\n\n\
         [sumo]\nnet = \"{}\"\nstep_length_s = 0.05\nmax_sim_time_s = 30.0\nmajor_road = \"{major}\"\n\n\
         [vtypes.car]\nlength_m = 0.3\nwidth_m = 0.15\nmax_speed_mps = 1.0\nmax_accel_mps2 = 1.0\nmax_decel_mps2 = 2.0\n\n{}{}",
        net.display(),
        car("n", "north"),
        car("e", "east")
    )
}

/// The run's summary, the net it used (`method.json`) and each car's lowest speed (m/s) before
/// it left the box (`vehicles.csv`).
fn run_major(major: &str) -> (Summary, String, HashMap<String, f64>) {
    let dir = std::env::temp_dir().join(format!("ceim-major-{major}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("scenario.toml");
    std::fs::write(&file, scenario(major)).unwrap();
    let opts = RunOptions {
        scenario: file,
        method: "sumo-priority".parse().expect("method"),
        seed: None,
        out: dir.join("out"),
        gui: false,
        gui_delay_ms: None,
        interrupt: None,
        guard: None,
    };
    let s = run(&opts).unwrap_or_else(|e| panic!("{major}: {e}"));
    let method: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("out/method.json")).unwrap()).unwrap();
    let csv = std::fs::read_to_string(dir.join("out/vehicles.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap_or_else(|| panic!("vehicles.csv: no {n}"));
    let (id, along, speed) = (col("id"), col("along_m"), col("speed_mps"));
    let mut min_speed: HashMap<String, f64> = HashMap::new();
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let box_out = s.vehicles.iter().find(|v| v.id == f[id]).map_or(f64::INFINITY, |v| v.box_out_m);
        if f[along].parse::<f64>().unwrap() <= box_out {
            let e = min_speed.entry(f[id].to_string()).or_insert(f64::INFINITY);
            *e = e.min(f[speed].parse::<f64>().unwrap());
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    (s, method["net"].as_str().unwrap_or_default().to_string(), min_speed)
}

#[test]
fn the_major_road_does_not_yield_under_sumo_priority() {
    for (major, net, first, second) in [("north-south", "crossroad-major_ns.net.xml", "n", "e"), ("east-west", "crossroad.net.xml", "e", "n")] {
        let (s, used, min_speed) = run_major(major);
        let show = format!("{major}: lowest speeds {min_speed:?}, {}", serde_json::to_string(&s.vehicles).unwrap());
        assert_eq!(s.status, RunStatus::Ok, "{show}");
        assert!(used.ends_with(net), "{major}: ran on {used}");
        assert_eq!((s.collisions, s.overlaps), (0, 0), "{show}");
        let v = |id: &str| s.vehicles.iter().find(|v| v.id == id).unwrap_or_else(|| panic!("{id}: {show}"));
        let (a, b) = (v(first), v(second));
        // depart speed 0.5 m/s: the major-road car never slows below it, the other one yields
        assert!(a.brakes == 0 && min_speed[first] >= 0.5 - 1e-9, "the major-road car {first} must not yield: {show}");
        assert!(min_speed[second] < 0.4, "the minor-road car {second} must yield: {show}");
        assert!(a.zone_exit_s.unwrap() < b.zone_exit_s.unwrap(), "{first} leaves first: {show}");
    }
}
