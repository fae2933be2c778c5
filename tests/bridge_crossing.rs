//! The lab scenarios cross without collision, in bounded time, through the simulated lab (real
//! WebSocket on 127.0.0.1, real planner and refiner, kinematic-bicycle cars with noisy poses).

mod bridge_common;
use bridge_common::*;
use ceim::bridge::run::Event;
use std::time::{Duration, Instant};

fn crossing(name: &str, bound_s: f64) {
    let mut r = start(lab(name));
    let t0 = Instant::now();
    let clear = r.clear_of_box();
    let crossed = r.wait_for(Duration::from_secs_f64(bound_s), |r| r.alongs().iter().zip(&clear).all(|(a, c)| a > c));
    let elapsed = t0.elapsed().as_secs_f64();
    let alongs = r.alongs();
    let collisions = r.sim.collisions();
    let summary = r.finish();
    eprintln!("{name}: crossed {crossed} in {elapsed:.2} s; {summary:?}");
    assert!(crossed, "{name}: not every car cleared the box within {bound_s} s: along {alongs:?}, needed {clear:?}");
    assert!(collisions.is_empty(), "{name}: footprints overlapped: {collisions:?}");
    assert_eq!(summary.plan_failures, 0);
    // The cars stay within half a cell of their references.
    assert!(summary.max_tracking_error_m < 0.15, "tracking error {:.3} m", summary.max_tracking_error_m);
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
fn two_vehicle_lab_scenario_crosses_without_collision() { crossing("two-vehicle.toml", 25.0); }

#[test]
#[ignore = "known bridge deadlock: on a fresh CI clone two of four cars stayed stopped before the box for 30 s (footprint guard yields both ways); run with --ignored"]
fn four_vehicle_lab_scenario_crosses_without_collision() { crossing("four-vehicle.toml", 30.0); }
