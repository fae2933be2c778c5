//! The lab scenarios cross without collision, in bounded time, through the simulated lab (real
//! WebSocket on 127.0.0.1, real planner and refiner, kinematic-bicycle cars with noisy poses).
//! The lab runs in real time; the bounds are about three times an unloaded run (two-vehicle
//! ~10 s, four-vehicle ~16 s) so that a loaded 2-core CI machine passes, while a deadlock (cars
//! standing before the box for good) still fails.

mod bridge_common;
use bridge_common::*;
use ceim::bridge::run::Event;
use std::time::{Duration, Instant};

/// The crossings run one at a time (each is a real-time lab with its own planner thread; CI has
/// two cores).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn crossing(name: &str, bound_s: f64, max_tracking_m: f64) {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut r = start(lab(name));
    let t0 = Instant::now();
    let clear = r.clear_of_box();
    let crossed = r.wait_for(Duration::from_secs_f64(bound_s), |r| r.alongs().iter().zip(&clear).all(|(a, c)| a > c));
    let elapsed = t0.elapsed().as_secs_f64();
    let alongs = r.alongs();
    let collisions = r.sim.collisions();
    let summary = r.finish();
    eprintln!("{name}: crossed {crossed} in {elapsed:.2} s; {summary:?}");
    // The event log (shown on failure).
    for e in r.events() {
        eprintln!("  {e}");
    }
    assert!(crossed, "{name}: not every car cleared the box within {bound_s} s: along {alongs:?}, needed {clear:?}");
    assert!(collisions.is_empty(), "{name}: footprints overlapped: {collisions:?}");
    assert_eq!(summary.plan_failures, 0);
    // The cars stay close to their references (the bound leaves room for a loaded machine,
    // where the 50 Hz control loop runs late: unloaded, straight crossings stay within 0.11 m
    // and left turns within 0.17 m).
    assert!(summary.max_tracking_error_m < max_tracking_m, "tracking error {:.3} m", summary.max_tracking_error_m);
    assert!(summary.plans > 10 && summary.commands_sent > 100, "{summary:?}");
    // Every car got its planned path published, and every command topic was advertised.
    for (i, c) in r.cfg.cars.iter().enumerate() {
        assert!(r.sim.paths_received(i) > 0, "no nav_msgs/Path for {}", c.id);
        assert!(r.sim.advertised().contains(&c.command_topic));
    }
    // Shutdown stopped every car: the last command each car received is a stop (give the
    // server a moment to read the last frames).
    std::thread::sleep(Duration::from_millis(200));
    let cmds = r.sim.commands();
    for i in 0..r.cfg.cars.len() {
        let last = cmds.iter().rev().find(|c| c.car == i).expect("commands");
        assert_eq!(last.speed, 0.0, "car {i} last command {last:?}");
    }
    let ev = r.events();
    assert!(ev.iter().any(|e| matches!(e, Event::Stop { cause: ceim::bridge::control::StopCause::Shutdown, .. })));
}

#[test]
fn two_vehicle_lab_scenario_crosses_without_collision() { crossing("two-vehicle.toml", 40.0, 0.25); }

#[test]
fn four_vehicle_lab_scenario_crosses_without_collision() { crossing("four-vehicle.toml", 50.0, 0.25); }

/// Four left turns on the paper's 0.3 m geometry.
#[test]
fn four_vehicle_left_turn_lab_scenario_crosses_without_collision() { crossing("four-vehicle-left.toml", 50.0, 0.3); }
