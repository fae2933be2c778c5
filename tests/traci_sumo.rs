//! The TraCI client and launcher against the real `sumo` binary on the lab crossroad.

mod traci_support;

use ceim::traci::VehicleId;
use ceim::sumo::launch::{LaunchError, LaunchOptions, Sumo};
use ceim::traci::{TraciError, VehVar};
use std::time::{Duration, Instant};
use traci_support::*;

fn four_straight() -> Vec<Veh<'static>> {
    vec![
        Veh { id: "n0", edges: "north_in south_out", depart: 0.0 },
        Veh { id: "e0", edges: "east_in west_out", depart: 0.2 },
        Veh { id: "s0", edges: "south_in east_out", depart: 0.4 },
        Veh { id: "w0", edges: "west_in north_out", depart: 0.6 },
    ]
}

#[test]
fn version_and_stepping_until_the_scenario_ends() {
    let dir = scratch("stepping");
    let routes = lab_routes(&dir, &four_straight());
    let mut sumo = launch_lab(&dir, &routes, &[]);
    assert!(sumo.identifier.contains("1.28"), "identifier {}", sumo.identifier);
    let (api, _) = sumo.client.version().unwrap();
    assert_eq!(api, 22);
    sumo.client.set_auto_subscribe(&VehVar::ALL);
    let mut t_prev = 0.0;
    let mut departed = Vec::new();
    let mut arrived = Vec::new();
    let mut steps = 0;
    loop {
        let r = sumo.client.step(0.0).unwrap();
        steps += 1;
        assert!((r.time - t_prev - 0.05).abs() < 1e-9, "time {} after {}", r.time, t_prev);
        t_prev = r.time;
        departed.extend(r.departed.iter().cloned());
        arrived.extend(r.arrived.iter().cloned());
        // every vehicle in the network is reported, each once
        let mut ids: Vec<_> = r.vehicles.iter().map(|v| v.id.clone()).collect();
        let mut polled = sumo.client.vehicle_ids().unwrap();
        ids.sort();
        polled.sort();
        assert_eq!(ids, polled, "at t={}", r.time);
        if r.min_expected == 0 {
            break;
        }
        assert!(steps < 2000, "scenario did not end");
    }
    departed.sort();
    arrived.sort();
    let all: Vec<VehicleId> = ["e0", "n0", "s0", "w0"].iter().map(VehicleId::new).collect();
    assert_eq!(departed, all);
    assert_eq!(arrived, all);
    // stepping to a target time jumps several steps at once
    sumo.close().unwrap();
}

#[test]
fn step_to_target_time() {
    let dir = scratch("target");
    let routes = lab_routes(&dir, &four_straight());
    let mut sumo = launch_lab(&dir, &routes, &[]);
    let r = sumo.client.step(1.0).unwrap();
    assert!((r.time - 1.0).abs() < 1e-9);
    // a multi-step step reports every departure of the interval
    assert_eq!(r.departed.len(), 4, "{:?}", r.departed);
    // queued commands before a multi-step target still get their replies
    let n0 = VehicleId::new("n0");
    sumo.client.set_speed(&n0, 0.5);
    sumo.client.set_speed(&VehicleId::new("nobody"), 0.5);
    let r = sumo.client.step(1.5).unwrap();
    assert!((r.time - 1.5).abs() < 1e-9);
    assert_eq!(r.command_errors.len(), 1, "{:?}", r.command_errors);
    assert_eq!(r.command_errors[0].object, "nobody");
    assert!((sumo.client.sim_time().unwrap() - 1.5).abs() < 1e-9);
    assert!((sumo.client.delta_t().unwrap() - 0.05).abs() < 1e-12);
    sumo.close().unwrap();
}

#[test]
fn subscribed_values_equal_polled_values() {
    let dir = scratch("subscribed");
    let routes = lab_routes(&dir, &four_straight());
    let mut sumo = launch_lab(&dir, &routes, &[]);
    sumo.client.set_auto_subscribe(&VehVar::ALL);
    let mut checked = 0;
    for _ in 0..120 {
        let r = sumo.client.step(0.0).unwrap();
        for v in &r.vehicles {
            let c = &mut sumo.client;
            assert_eq!(v.position.unwrap(), c.vehicle_position(&v.id).unwrap());
            assert_eq!(v.speed.unwrap(), c.vehicle_speed(&v.id).unwrap());
            assert_eq!(v.angle.unwrap(), c.vehicle_angle(&v.id).unwrap());
            assert_eq!(v.lane_id.as_deref().unwrap(), c.vehicle_lane_id(&v.id).unwrap());
            assert_eq!(v.lane_position.unwrap(), c.vehicle_lane_position(&v.id).unwrap());
            assert_eq!(v.road_id.as_deref().unwrap(), c.vehicle_road_id(&v.id).unwrap());
            assert_eq!(v.acceleration.unwrap(), c.vehicle_acceleration(&v.id).unwrap());
            assert_eq!(v.route_index.unwrap(), c.vehicle_route_index(&v.id).unwrap());
            checked += 1;
        }
    }
    assert!(checked > 100, "only {checked} vehicle states checked");
    // the route and vehicle geometry getters
    let id = VehicleId::new("w0");
    assert_eq!(sumo.client.vehicle_route(&id).unwrap(), vec!["west_in", "north_out"]);
    assert_eq!(sumo.client.vehicle_length(&id).unwrap(), 0.3);
    assert_eq!(sumo.client.vehicle_width(&id).unwrap(), 0.15);
    sumo.close().unwrap();
}

#[test]
fn set_speed_takes_effect_next_step() {
    let dir = scratch("setspeed");
    let routes = lab_routes(&dir, &four_straight());
    let mut sumo = launch_lab(&dir, &routes, &[]);
    let n0 = VehicleId::new("n0");
    let first = sumo.client.step(0.0).unwrap();
    assert_eq!(first.departed, vec![n0.clone()]);
    sumo.client.subscribe_vehicle(&n0, &[VehVar::Speed, VehVar::Position]).unwrap();
    // speed mode 32: no acceleration limits, the set speed is reached in one step
    sumo.client.set_speed_mode(&n0, 32);
    sumo.client.set_speed(&n0, 0.37);
    assert_eq!(sumo.client.queued_len(), 2);
    let r = sumo.client.step(0.0).unwrap();
    assert!(r.command_errors.is_empty(), "{:?}", r.command_errors);
    let v = r.vehicles.iter().find(|v| v.id == n0).unwrap();
    assert!((v.speed.unwrap() - 0.37).abs() < 1e-9, "speed {:?}", v.speed);
    assert_eq!(sumo.client.vehicle_speed_mode(&n0).unwrap(), 32);
    // slowDown and a negative speed (back to SUMO's model) are accepted too
    sumo.client.slow_down(&n0, 0.1, 0.2);
    sumo.client.set_max_speed(&n0, 0.8);
    sumo.client.set_accel(&n0, 1.5);
    sumo.client.set_decel(&n0, 2.5);
    sumo.client.set_lane_change_mode(&n0, 0);
    let r = sumo.client.step(0.0).unwrap();
    assert!(r.command_errors.is_empty(), "{:?}", r.command_errors);
    assert_eq!(sumo.client.vehicle_max_speed(&n0).unwrap(), 0.8);
    sumo.close().unwrap();
}

#[test]
fn forced_collision_at_the_priority_junction_is_reported() {
    let dir = scratch("collision");
    // a minor-road (north) and a major-road (west) vehicle reach the box at the same time
    let routes = lab_routes(
        &dir,
        &[
            Veh { id: "minor", edges: "north_in south_out", depart: 0.0 },
            Veh { id: "major", edges: "west_in east_out", depart: 0.0 },
        ],
    );
    let mut sumo = launch_lab(&dir, &routes, &[]);
    sumo.client.set_auto_subscribe(&[VehVar::Speed]);
    let mut colliding = Vec::new();
    let mut collisions = Vec::new();
    for _ in 0..200 {
        let r = sumo.client.step(0.0).unwrap();
        for id in &r.departed {
            sumo.client.set_speed_mode(id, 32);
            sumo.client.set_speed(id, 1.0);
        }
        if !r.colliding.is_empty() {
            colliding = r.colliding.clone();
            let polled = sumo.client.colliding_vehicle_ids().unwrap();
            assert_eq!(polled, r.colliding);
            collisions = sumo.client.collisions().unwrap();
            break;
        }
        if r.min_expected == 0 {
            break;
        }
    }
    colliding.sort();
    assert_eq!(colliding, vec![VehicleId::new("major"), VehicleId::new("minor")]);
    assert_eq!(collisions.len(), 1, "{collisions:?}");
    let c = &collisions[0];
    assert_eq!(c.kind, "junction");
    assert!(c.lane.starts_with(":C_"), "lane {}", c.lane);
    sumo.close().unwrap();
}

#[test]
fn without_speed_mode_32_sumo_yields_and_nothing_collides() {
    let dir = scratch("nocollision");
    let routes = lab_routes(
        &dir,
        &[
            Veh { id: "minor", edges: "north_in south_out", depart: 0.0 },
            Veh { id: "major", edges: "west_in east_out", depart: 0.0 },
        ],
    );
    let mut sumo = launch_lab(&dir, &routes, &[]);
    for _ in 0..400 {
        let r = sumo.client.step(0.0).unwrap();
        assert!(r.colliding.is_empty(), "collision at t={}", r.time);
        if r.min_expected == 0 {
            break;
        }
    }
    assert_eq!(sumo.client.min_expected().unwrap(), 0);
    sumo.close().unwrap();
}

#[test]
fn a_vehicle_that_left_gives_the_recoverable_error() {
    let dir = scratch("left");
    let mut vehs = four_straight();
    // still on the net when n0 arrives (n0 leaves the box at about 4.5 s, arrives at about 8 s)
    vehs.push(Veh { id: "late", edges: "east_in west_out", depart: 6.0 });
    let routes = lab_routes(&dir, &vehs);
    let mut sumo = launch_lab(&dir, &routes, &[]);
    let n0 = VehicleId::new("n0");
    let mut gone = false;
    for _ in 0..400 {
        let r = sumo.client.step(0.0).unwrap();
        if r.arrived.contains(&n0) {
            gone = true;
            break;
        }
    }
    assert!(gone, "n0 never arrived");
    let e = sumo.client.vehicle_speed(&n0).unwrap_err();
    assert!(e.is_recoverable(), "{e}");
    assert!(matches!(&e, TraciError::VehicleNotKnown { id, .. } if *id == n0), "{e:?}");
    // a queued set command for it fails alone; the step and the others go through
    let present = sumo.client.vehicle_ids().unwrap();
    assert!(!present.is_empty() && !present.contains(&n0));
    sumo.client.set_speed(&n0, 0.5);
    sumo.client.set_speed(&present[0], 0.5);
    let r = sumo.client.step(0.0).unwrap();
    assert_eq!(r.command_errors.len(), 1, "{:?}", r.command_errors);
    assert!(r.command_errors[0].is_vehicle_not_known());
    assert_eq!(r.command_errors[0].object, "n0");
    assert!(r.command_errors[0].clone().into_error().is_recoverable());
    // the run goes on
    sumo.client.step(0.0).unwrap();
    sumo.close().unwrap();
}

#[test]
fn sumo_killed_mid_run_gives_a_clear_error_without_hanging() {
    let dir = scratch("killed");
    let routes = lab_routes(&dir, &four_straight());
    let mut sumo = launch_lab(&dir, &routes, &[]);
    for _ in 0..5 {
        sumo.client.step(0.0).unwrap();
    }
    sumo.process.kill();
    assert!(!sumo.process.is_running());
    let t0 = Instant::now();
    let e = sumo.client.step(0.0).unwrap_err();
    assert!(t0.elapsed() < Duration::from_secs(5), "took {:?}", t0.elapsed());
    assert!(matches!(e, TraciError::Closed(_) | TraciError::Io { .. }), "{e:?}");
    assert!(!e.is_recoverable());
    assert!(e.to_string().contains("SUMO"), "{e}");
}

#[test]
fn a_bad_network_gives_sumo_s_own_message() {
    let dir = scratch("badnet");
    let bad = dir.join("missing.net.xml");
    let opts = LaunchOptions::new(["-n".to_string(), bad.display().to_string()], dir.join("sumo.log"));
    let t0 = Instant::now();
    let e = Sumo::launch(&opts).unwrap_err();
    assert!(t0.elapsed() < Duration::from_secs(20));
    match &e {
        LaunchError::EarlyExit { tail, .. } => assert!(tail.contains("missing.net.xml"), "tail: {tail}"),
        other => panic!("expected EarlyExit, got {other}"),
    }
}

#[test]
fn a_missing_binary_is_a_spawn_error() {
    let dir = scratch("nobinary");
    let mut opts = LaunchOptions::new(Vec::<String>::new(), dir.join("sumo.log"));
    opts.binary = Some(dir.join("no-such-sumo"));
    let e = Sumo::launch(&opts).unwrap_err();
    assert!(matches!(e, LaunchError::Spawn { .. }), "{e}");
}

#[test]
fn lane_geometry_of_the_route() {
    let dir = scratch("geometry");
    let routes = lab_routes(&dir, &four_straight());
    let mut sumo = launch_lab(&dir, &routes, &[]);
    let c = &mut sumo.client;
    let shape = c.lane_shape("north_in_0").unwrap();
    assert_eq!(shape.len(), 2);
    assert!((shape[0].x + 0.15).abs() < 1e-9 && (shape[0].y - 3.3).abs() < 1e-9, "{shape:?}");
    assert!((shape[1].y - 0.3).abs() < 1e-9, "stop line at the box edge: {shape:?}");
    assert!((c.lane_length("north_in_0").unwrap() - 3.0).abs() < 1e-9);
    assert!((c.lane_width("north_in_0").unwrap() - 0.3).abs() < 1e-9);
    let links = c.lane_links("north_in_0").unwrap();
    let mut dirs: Vec<&str> = links.iter().map(|l| l.direction.as_str()).collect();
    dirs.sort();
    assert_eq!(dirs, vec!["l", "r", "s"], "{links:?}");
    for l in &links {
        assert!(l.via_lane.starts_with(":C_"), "{l:?}");
        assert!(!c.lane_shape(&l.via_lane).unwrap().is_empty());
    }
    let straight = links.iter().find(|l| l.direction == "s").unwrap();
    assert_eq!(straight.to_lane, "south_out_0");
    assert!(!straight.has_priority, "north-south is the minor road");
    let east = c.lane_links("east_in_0").unwrap();
    assert!(east.iter().find(|l| l.direction == "s").unwrap().has_priority, "east-west is the major road");
    sumo.close().unwrap();
}

#[test]
fn vehicles_really_cross_the_junction_box_on_internal_lanes() {
    let dir = scratch("internal");
    let routes = lab_routes(&dir, &four_straight());
    let mut sumo = launch_lab(&dir, &routes, &[]);
    sumo.client.set_auto_subscribe(&VehVar::ALL);
    let mut seen_internal = std::collections::HashSet::new();
    for _ in 0..400 {
        let r = sumo.client.step(0.0).unwrap();
        for v in &r.vehicles {
            let lane = v.lane_id.as_deref().unwrap();
            if lane.starts_with(":C_") {
                let p = v.position.unwrap();
                // the front bumper is inside the 0.6 m box (or just leaving it)
                assert!(p.x.abs() <= 0.3 + 1e-6 && p.y.abs() <= 0.3 + 1e-6, "{} at {p:?} on {lane}", v.id);
                seen_internal.insert(v.id.clone());
            }
        }
        if r.min_expected == 0 {
            break;
        }
    }
    assert_eq!(seen_internal.len(), 4, "vehicles seen on internal lanes: {seen_internal:?}");
    sumo.close().unwrap();
}

#[test]
fn the_venv_wrapper_script_resolves_to_the_real_binary() {
    let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv-sumo");
    let wrapper = venv.join("bin/sumo");
    let real = ceim::sumo::launch::resolve_wrapper(&wrapper);
    assert_ne!(real, wrapper);
    assert!(real.ends_with("site-packages/sumo/bin/sumo"), "{}", real.display());
    // the real binary is an executable, not a script
    let head = std::fs::read(&real).unwrap();
    assert_eq!(&head[..4], b"\x7fELF");
    let found = ceim::sumo::launch::find_sumo(false).unwrap();
    assert_eq!(std::fs::read(&found).unwrap()[..4], *b"\x7fELF", "{}", found.display());
}

#[test]
fn road_net_every_movement_crosses_without_collision_under_sumo_s_right_of_way() {
    every_movement(&road_net(), ROAD_CAR, "road", 0.5);
    every_movement(&road_net(), ROAD_CAR, "roaddense", 0.0);
}

#[test]
fn lab_net_every_movement_crosses_without_collision_under_sumo_s_right_of_way() {
    every_movement(&lab_net(), LAB_CAR, "labmoves", 0.5);
    every_movement(&lab_net(), LAB_CAR, "labdense", 0.0);
}

/// One vehicle per movement (12), departing `gap` s apart, default speed mode: all arrive,
/// nothing collides (junction check on), every movement's internal lane is used.
fn every_movement(net: &std::path::Path, vtype: &str, name: &str, gap: f64) {
    let dir = scratch(name);
    let sides = ["north", "east", "south", "west"];
    let mut owned = Vec::new();
    for (i, s) in sides.iter().enumerate() {
        for (j, o) in sides.iter().enumerate() {
            if i != j {
                owned.push((format!("{s}_{o}"), format!("{s}_in {o}_out"), (i * 4 + j) as f64 * gap));
            }
        }
    }
    let vehs: Vec<Veh> = owned.iter().map(|(id, e, d)| Veh { id, edges: e, depart: *d }).collect();
    let routes = routes_with(&dir, vtype, &vehs);
    let mut sumo = launch_net(net, &dir, &routes, &[]);
    sumo.client.set_auto_subscribe(&[VehVar::LaneId]);
    let mut arrived = 0;
    let mut internal = std::collections::HashSet::new();
    for _ in 0..4000 {
        let r = sumo.client.step(0.0).unwrap();
        assert!(r.colliding.is_empty(), "collision {:?} at t={}", r.colliding, r.time);
        arrived += r.arrived.len();
        for v in &r.vehicles {
            if v.lane_id.as_deref().is_some_and(|l| l.starts_with(":C_")) {
                internal.insert(v.lane_id.clone().unwrap());
            }
        }
        if r.min_expected == 0 {
            break;
        }
    }
    assert_eq!(arrived, 12);
    // all 12 movements used their internal lanes (major left turns use two pieces)
    assert!(internal.len() >= 12, "{internal:?}");
    sumo.close().unwrap();
}

#[test]
fn a_hung_sumo_times_out_instead_of_blocking() {
    let dir = scratch("hung");
    let routes = lab_routes(&dir, &four_straight());
    let mut sumo = launch_lab(&dir, &routes, &[]);
    sumo.client.step(0.0).unwrap();
    sumo.client.set_timeout(Duration::from_millis(500)).unwrap();
    let pid = sumo.process.pid().to_string();
    let stopped = std::process::Command::new("kill").args(["-STOP", &pid]).status().unwrap();
    assert!(stopped.success());
    let t0 = Instant::now();
    let e = sumo.client.step(0.0).unwrap_err();
    let waited = t0.elapsed();
    let _ = std::process::Command::new("kill").args(["-CONT", &pid]).status();
    assert!(matches!(e, TraciError::Timeout(_)), "{e:?}");
    assert!(waited >= Duration::from_millis(400) && waited < Duration::from_secs(5), "{waited:?}");
    drop(sumo); // killed on drop
}

#[test]
fn dropping_the_handle_kills_and_reaps_sumo() {
    let dir = scratch("drop");
    let routes = lab_routes(&dir, &four_straight());
    let sumo = launch_lab(&dir, &routes, &[]);
    let pid = sumo.process.pid();
    assert!(std::path::Path::new(&format!("/proc/{pid}")).exists());
    drop(sumo);
    assert!(!std::path::Path::new(&format!("/proc/{pid}")).exists(), "SUMO {pid} still exists");
}

/// Returns the gap (m) between follower `b` and leader `a` when SUMO first reports them colliding.
fn rear_end_gap(extra: &[&str], name: &str) -> f64 {
    let dir = scratch(name);
    let vt = "<vType id=\"car\" length=\"0.3\" width=\"0.15\" minGap=\"0.5\" accel=\"1.0\" decel=\"2.0\" emergencyDecel=\"4.0\" maxSpeed=\"1.0\" sigma=\"0\"/>";
    let routes = routes_with(
        &dir,
        vt,
        &[Veh { id: "a", edges: "west_in east_out", depart: 0.0 }, Veh { id: "b", edges: "west_in east_out", depart: 1.2 }],
    );
    let mut sumo = launch_net(&lab_net(), &dir, &routes, extra);
    let (a, b) = (VehicleId::new("a"), VehicleId::new("b"));
    for _ in 0..200 {
        let r = sumo.client.step(0.0).unwrap();
        if r.departed.contains(&b) {
            // the follower ignores its leader and catches up
            sumo.client.set_speed_mode(&a, 32);
            sumo.client.set_speed(&a, 0.5);
            sumo.client.set_speed_mode(&b, 32);
            sumo.client.set_speed(&b, 1.0);
        }
        if !r.colliding.is_empty() {
            let pa = sumo.client.vehicle_lane_position(&a).unwrap();
            let pb = sumo.client.vehicle_lane_position(&b).unwrap();
            return pa - 0.3 - pb;
        }
    }
    panic!("no collision reported");
}

#[test]
fn rear_end_collisions_count_from_min_gap_unless_the_factor_is_zero() {
    // SUMO's default registers a collision as soon as the gap is below the follower's minGap
    // (0.5 m here): at lab scale use a small minGap or `--collision.mingap-factor 0`
    let g = rear_end_gap(&[], "mingap1");
    assert!(g > 0.0 && g < 0.5, "gap {g}");
    let g0 = rear_end_gap(&["--collision.mingap-factor", "0"], "mingap0");
    assert!(g0 <= 0.0 && g0 > -0.1, "gap {g0}");
}
