//! Safety through the simulated lab (real sockets on 127.0.0.1): a pose dropout stops that car
//! within the pose timeout plus one control period; a killed server stops every car and the
//! bridge recovers when it returns (stop first, no stale command); the e-stop halts every car.
//! The tests share the machine's two cores, so they run one at a time.

mod bridge_common;
use bridge_common::*;
use ceim::bridge::control::StopCause;
use ceim::bridge::run::Event;
use std::sync::Mutex;
use std::time::Duration;

static SERIAL: Mutex<()> = Mutex::new(());

fn moving(r: &Running, car: usize) -> bool { r.states()[car].speed > 0.2 }

#[test]
fn pose_dropout_stops_that_car_within_timeout_plus_one_control_period() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut cfg = lab("two-vehicle.toml");
    cfg.sim.drop_probability = 0.0;
    cfg.sim.latency_s = 0.0;
    let timeout = cfg.pose_timeout_s;
    let period = 1.0 / cfg.control_rate_hz;
    let mut r = start(cfg);
    assert!(r.wait_for(Duration::from_secs(8), |r| moving(r, 0)), "east_0 never drove");
    assert!(r.sim.set_dropout("east_0", true));
    let t_last = r.sim.last_pose_published(0).expect("poses were published");
    std::thread::sleep(Duration::from_millis(700));
    let cmds: Vec<_> = r.sim.commands().into_iter().filter(|c| c.car == 0).collect();
    // The car was being driven when its poses stopped.
    assert!(cmds.iter().any(|c| c.t > t_last - 0.1 && c.t <= t_last && c.speed > 0.0), "east_0 not commanded to move before the dropout");
    // The first command after which every command is a stop.
    let k = cmds.iter().rposition(|c| c.speed != 0.0).map_or(0, |k| k + 1);
    assert!(k < cmds.len(), "east_0 never stopped: {:?}", &cmds[cmds.len().saturating_sub(5)..]);
    let latency = cmds[k].t - t_last;
    eprintln!("pose dropout: stop command {:.1} ms after the last pose (bound {:.0} ms)", latency * 1e3, (timeout + period) * 1e3);
    // End to end (sim clock: last pose published → stop received, two loopback hops
    // included): within the pose timeout + one control period.
    assert!(latency <= timeout + period, "stop {:.1} ms after the last pose", latency * 1e3);
    assert!(latency >= timeout - 0.01, "stopped before the timeout ({:.1} ms): not the watchdog", latency * 1e3);
    let ev = r.events();
    let age = ev.iter().find_map(|e| match e {
        Event::Stop { car, cause: StopCause::PoseTimeout { age }, .. } if car == "east_0" => Some(age.0),
        _ => None,
    });
    eprintln!("pose dropout: the watchdog saw a pose {:.1} ms old", age.unwrap_or(f64::NAN) * 1e3);
    // In the bridge (its clock: last pose received → stop decided and sent): strictly within
    // the pose timeout + one control period.
    let age = age.expect("no logged pose-timeout stop");
    assert!(age > timeout && age <= timeout + period, "watchdog acted on a pose {:.1} ms old", age * 1e3);
    assert!(!ev.iter().any(|e| matches!(e, Event::Stop { car, cause: StopCause::PoseTimeout { .. }, .. } if car == "north_0")), "north_0 stopped too");
    assert!(r.states()[0].speed < 0.05, "east_0 still moving: {:?}", r.states()[0]);
    // Poses back: it drives again.
    let n_ev = ev.len();
    r.sim.set_dropout("east_0", false);
    assert!(
        r.wait_for(Duration::from_secs(3), |r| r.events()[n_ev..].iter().any(|e| matches!(e, Event::Resume { car, .. } if car == "east_0"))),
        "east_0 did not resume"
    );
    r.finish();
    assert!(r.sim.collisions().is_empty());
}

#[test]
fn killed_server_stops_every_car_and_the_bridge_recovers() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut r = start(lab("two-vehicle.toml"));
    assert!(r.wait_for(Duration::from_secs(8), |r| moving(r, 0) || moving(r, 1)), "no car drove");
    r.sim.stop_server();
    let t_kill = r.sim.now();
    let lost = |r: &Running, car: &str| r.events().iter().any(|e| matches!(e, Event::Stop { car: c, cause: StopCause::LinkLost, .. } if c == car));
    assert!(r.wait_for(Duration::from_secs(2), |r| lost(r, "east_0") && lost(r, "north_0")), "no link-lost stops: {:?}", r.events());
    // Let it try (and fail) to reconnect a few times, with backoff.
    std::thread::sleep(Duration::from_millis(800));
    let failed = r.events().iter().filter(|e| matches!(e, Event::Disconnected { was_up: false, .. })).count();
    assert!(failed >= 2, "{failed} reconnect attempts in 0.8 s");
    let n_before = r.sim.commands().len();
    assert!(r.sim.commands().iter().all(|c| c.t <= t_kill + 0.01), "commands while the server was down");
    let connects_before = r.sim.connections_total();
    r.sim.start_server().expect("restart on the same port");
    let t_restart = r.sim.now();
    assert!(
        r.wait_for(Duration::from_secs(5), |r| r.events().iter().any(|e| matches!(e, Event::Connected { attempt: 2, .. }))),
        "bridge did not reconnect: {:?}",
        r.events()
    );
    assert!(r.sim.connections_total() > connects_before);
    std::thread::sleep(Duration::from_millis(300));
    let after: Vec<_> = r.sim.commands()[n_before..].to_vec();
    for car in 0..2 {
        let first = after.iter().find(|c| c.car == car).expect("commands after the restart");
        assert!(first.t >= t_restart);
        assert_eq!(first.speed, 0.0, "car {car}: first command after the reconnect is not a stop: {first:?}");
    }
    // Recovers: the cars drive on (fresh plans), without collision.
    let before = r.alongs();
    assert!(
        r.wait_for(Duration::from_secs(6), |r| r.alongs().iter().zip(&before).any(|(a, b)| a - b > 0.3)),
        "no recovery: along {:?} -> {:?}",
        before,
        r.alongs()
    );
    let s = r.finish();
    assert_eq!(s.connects, 2);
    assert!(r.sim.collisions().is_empty(), "{:?}", r.sim.collisions());
}

#[test]
fn estop_halts_every_car_until_released() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let cfg = lab("four-vehicle.toml");
    let topic = cfg.estop_topic.clone();
    let mut r = start(cfg);
    assert!(r.wait_for(Duration::from_secs(8), |r| (0..4).filter(|&i| moving(r, i)).count() >= 2), "cars did not drive");
    r.sim.publish(&topic, &serde_json::json!({ "data": true }));
    let t_e = r.sim.now();
    std::thread::sleep(Duration::from_millis(1200));
    let cmds = r.sim.commands();
    for car in 0..4 {
        let late: Vec<_> = cmds.iter().filter(|c| c.car == car && c.t > t_e + 0.05).collect();
        assert!(!late.is_empty(), "car {car}: no commands during the e-stop");
        assert!(late.iter().all(|c| c.speed == 0.0), "car {car} commanded to move during the e-stop");
    }
    assert!(r.states().iter().all(|s| s.speed.abs() < 0.02), "cars still moving: {:?}", r.states());
    let ev = r.events();
    assert!(ev.iter().any(|e| matches!(e, Event::EStop { on: true, .. })));
    for id in ["east_0", "north_0", "west_0", "south_0"] {
        assert!(ev.iter().any(|e| matches!(e, Event::Stop { car, cause: StopCause::EStop, .. } if car == id)), "{id}: no logged e-stop");
    }
    r.sim.publish(&topic, &serde_json::json!({ "data": false }));
    let before = r.alongs();
    assert!(
        r.wait_for(Duration::from_secs(6), |r| r.alongs().iter().zip(&before).any(|(a, b)| a - b > 0.3)),
        "cars did not resume after the release: {:?} -> {:?}",
        before,
        r.alongs()
    );
    assert!(r.events().iter().any(|e| matches!(e, Event::EStop { on: false, .. })));
    r.finish();
    assert!(r.sim.collisions().is_empty(), "{:?}", r.sim.collisions());
}
