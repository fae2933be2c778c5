//! Shared helpers of the TraCI integration tests: scenario files on the lab net and a launcher
//! with test defaults. Every test runs the real `sumo` binary (see `scripts/setup-sumo`).
#![allow(dead_code)]

use ceim::sumo::launch::{LaunchOptions, Sumo};
use std::path::PathBuf;
use std::time::Duration;

/// The lab crossroad network of the checkout.
pub fn lab_net() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("sumo-nets/lab/crossroad.net.xml")
}

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ceim-traci-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}

/// A vehicle of a test scenario: id, route edges, depart time (s).
pub struct Veh<'a> {
    pub id: &'a str,
    pub edges: &'a str,
    pub depart: f64,
}

/// The lab car type: 0.3 m long, 0.15 m wide.
pub const LAB_CAR: &str = "<vType id=\"car\" length=\"0.3\" width=\"0.15\" minGap=\"0.05\" accel=\"1.0\" decel=\"2.0\" emergencyDecel=\"4.0\" maxSpeed=\"1.0\" sigma=\"0\"/>";
/// A road car type: 5 m long, 1.8 m wide.
pub const ROAD_CAR: &str = "<vType id=\"car\" length=\"5\" width=\"1.8\" minGap=\"2.5\" accel=\"2.6\" decel=\"4.5\" emergencyDecel=\"9\" maxSpeed=\"13.89\" sigma=\"0\"/>";

/// Writes a route file with the lab car type and `vehs`.
pub fn lab_routes(dir: &std::path::Path, vehs: &[Veh<'_>]) -> PathBuf {
    routes_with(dir, LAB_CAR, vehs)
}

/// Writes a route file with vehicle type `vtype` (id "car") and `vehs`.
pub fn routes_with(dir: &std::path::Path, vtype: &str, vehs: &[Veh<'_>]) -> PathBuf {
    let mut s = format!("<routes>\n  {vtype}\n");
    let mut vs: Vec<&Veh> = vehs.iter().collect();
    vs.sort_by(|a, b| a.depart.total_cmp(&b.depart));
    for v in vs {
        s.push_str(&format!(
            "  <vehicle id=\"{}\" type=\"car\" depart=\"{}\" departSpeed=\"max\"><route edges=\"{}\"/></vehicle>\n",
            v.id, v.depart, v.edges
        ));
    }
    s.push_str("</routes>\n");
    let p = dir.join("test.rou.xml");
    std::fs::write(&p, s).expect("write routes");
    p
}

/// Launches SUMO on the lab net with `routes`, step length 0.05 s, junction collision check,
/// collisions only warned (vehicles stay), plus `extra` arguments.
pub fn launch_lab(dir: &std::path::Path, routes: &std::path::Path, extra: &[&str]) -> Sumo {
    launch_net(&lab_net(), dir, routes, extra)
}

/// The road crossroad network of the checkout.
pub fn road_net() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("sumo-nets/road/crossroad.net.xml")
}

/// Like [`launch_lab`] on any network.
pub fn launch_net(net: &std::path::Path, dir: &std::path::Path, routes: &std::path::Path, extra: &[&str]) -> Sumo {
    let mut args: Vec<String> = vec![
        "-n".into(),
        net.display().to_string(),
        "-r".into(),
        routes.display().to_string(),
        "--step-length".into(),
        "0.05".into(),
        "--seed".into(),
        "1".into(),
        "--no-step-log".into(),
        "--collision.check-junctions".into(),
        "--collision.action".into(),
        "warn".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let mut opts = LaunchOptions::new(args, dir.join("sumo.log"));
    opts.io_timeout = Duration::from_secs(10);
    match Sumo::launch(&opts) {
        Ok(s) => s,
        Err(e) => panic!("launching SUMO failed: {e}"),
    }
}
