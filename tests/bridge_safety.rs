//! Safety through the simulated lab (real sockets on 127.0.0.1): a pose dropout stops that car
//! within the pose timeout plus one control period, and its commanded speed never rises
//! meanwhile; implausible poses (absurd values, another frame, a jump) count as no pose; a
//! killed server stops every car and the bridge recovers when it returns (stop first, then
//! motion only on a plan from poses received after the reconnect); the e-stop halts every car.
//! The tests share the machine's two cores, so they run one at a time.

mod bridge_common;
use bridge_common::*;
use ceim::bridge::control::StopCause;
use ceim::bridge::labsim::{CommandRecord, PoseFault};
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
    // While no pose comes, the commanded speed never rises (from the first command that cannot
    // have seen the last pose on).
    let during: Vec<_> = cmds.iter().filter(|c| c.t > t_last + period).copied().collect();
    assert!(during.len() >= 5, "{during:?}");
    if let Err(e) = never_rises(&during) {
        panic!("during the dropout: {e}");
    }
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
fn killed_server_stops_every_car_and_the_bridge_recovers_on_fresh_poses_and_plans_only() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut r = start(lab("two-vehicle.toml"));
    assert!(r.wait_for(Duration::from_secs(8), |r| moving(r, 0) || moving(r, 1)), "no car drove");
    r.sim.stop_server();
    let t_kill = r.sim.now();
    let lost = |r: &Running, car: &str| r.events().iter().any(|e| matches!(e, Event::Stop { car: c, cause: StopCause::LinkLost, .. } if c == car));
    assert!(r.wait_for(Duration::from_secs(2), |r| lost(r, "east_0") && lost(r, "north_0")), "no link-lost stops: {:?}", r.events());
    // One car's mocap goes dark from now until 0.4 s after the reconnect: until it is back, no
    // car may move and no plan may be made (a plan from its pose before the outage would be
    // stale). The slower car now is the one more likely to be waiting anyway, so the other is
    // the one a stale plan could move.
    let dark = if r.states()[0].speed.abs() <= r.states()[1].speed.abs() { 0 } else { 1 };
    let dark_id = r.cfg.cars[dark].id.clone();
    r.sim.set_pose_fault(&dark_id, PoseFault::Drop);
    // A 1.5 s outage: the cars' own watchdogs brake them, so they stand somewhere else than
    // their last poses before the outage said. Meanwhile the bridge retries with backoff.
    std::thread::sleep(Duration::from_millis(1500));
    let failed = r.events().iter().filter(|e| matches!(e, Event::Disconnected { was_up: false, .. })).count();
    assert!(failed >= 2, "{failed} reconnect attempts in 1.5 s");
    let n_before = r.sim.commands().len();
    let paths_before = r.sim.paths().len();
    assert!(r.sim.commands().iter().all(|c| c.t <= t_kill + 0.01), "commands while the server was down");
    let connects_before = r.sim.connections_total();
    let standing = r.states();
    assert!(standing.iter().all(|s| s.speed.abs() < 0.01), "cars still moving after the outage: {standing:?}");
    r.sim.start_server().expect("restart on the same port");
    let t_restart = r.sim.now();
    assert!(
        r.wait_for(Duration::from_secs(5), |r| r.events().iter().any(|e| matches!(e, Event::Connected { attempt: 2, .. }))),
        "bridge did not reconnect: {:?}",
        r.events()
    );
    assert!(r.sim.connections_total() > connects_before);
    std::thread::sleep(Duration::from_millis(400));
    let t_back = r.sim.now();
    r.sim.set_pose_fault(&dark_id, PoseFault::None);
    // Wait until both cars drive again.
    let back = |r: &Running| (0..2).all(|car| r.sim.commands()[n_before..].iter().any(|c| c.car == car && c.speed > 0.0));
    assert!(r.wait_for(Duration::from_secs(6), back), "cars not commanded to drive after the reconnect");
    let after: Vec<_> = r.sim.commands()[n_before..].to_vec();
    let paths: Vec<_> = r.sim.paths()[paths_before..].to_vec();
    assert!(after.iter().filter(|c| c.t < t_back).count() >= 20, "the bridge sent (stop) commands while {dark_id} was dark");
    let early: Vec<_> = after.iter().filter(|c| c.t < t_back && c.speed != 0.0).collect();
    assert!(early.is_empty(), "motion commanded while {dark_id} had no pose since the reconnect: {early:?}");
    let early_plans: Vec<_> = paths.iter().filter(|p| p.t < t_back).collect();
    if !early_plans.is_empty() {
        for e in r.events() {
            eprintln!("  {e}");
        }
    }
    assert!(early_plans.is_empty(), "plans published while {dark_id} had no pose since the reconnect (restart {t_restart:.3} s, back {t_back:.3} s): {early_plans:?}");
    for car in 0..2 {
        let first = after.iter().find(|c| c.car == car).expect("commands after the restart");
        assert!(first.t >= t_restart);
        assert_eq!(first.speed, 0.0, "car {car}: first command after the reconnect is not a stop: {first:?}");
        // The first motion command after the reconnect follows a plan published after the
        // reconnect, and that plan starts where the car stands (fresh poses), not where it was
        // before the outage.
        let go = after.iter().find(|c| c.car == car && c.speed > 0.0).expect("a motion command");
        let plan = paths.iter().find(|p| p.car == car).expect("a plan after the reconnect");
        assert!(plan.t <= go.t, "car {car}: commanded {:.2} m/s at {:.3} s before any plan after the reconnect (first at {:.3} s)", go.speed, go.t, plan.t);
        let (x, y) = plan.first.expect("plan has points");
        let d = ((x - standing[car].pos.x.0).powi(2) + (y - standing[car].pos.y.0).powi(2)).sqrt();
        eprintln!(
            "car {car}: first plan after the reconnect starts {:.1} mm from where the car stands, {:.0} ms after the dark car's poses came back; first motion command {:.0} ms after that",
            d * 1e3,
            (plan.t - t_back) * 1e3,
            (go.t - t_back) * 1e3
        );
        assert!(d < 0.03, "car {car}: first plan after the reconnect starts {d:.3} m from the car ({x:.3}, {y:.3}) vs {:?}", standing[car].pos);
    }
    // Recovers: the cars drive on, without collision.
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

/// Commands of `car` received in `(t0, t1]` (sim time).
fn commands_between(r: &Running, car: usize, t0: f64, t1: f64) -> Vec<CommandRecord> {
    r.sim.commands().into_iter().filter(|c| c.car == car && c.t > t0 && c.t <= t1).collect()
}

/// No command rises: each is at most the one before it.
fn never_rises(cmds: &[CommandRecord]) -> Result<(), String> {
    match cmds.windows(2).find(|w| w[1].speed > w[0].speed + 1e-6) {
        Some(w) => Err(format!("speed rose from {:.3} to {:.3} m/s at {:.3} s", w[0].speed, w[1].speed, w[1].t)),
        None => Ok(()),
    }
}

#[test]
fn implausible_poses_are_no_poses_logged_once_per_episode_and_counted() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut cfg = lab("two-vehicle.toml");
    cfg.sim.drop_probability = 0.0;
    let timeout = cfg.pose_timeout_s;
    let period = 1.0 / cfg.control_rate_hz;
    let latency = cfg.sim.latency_s;
    let mut r = start(cfg);
    assert!(r.wait_for(Duration::from_secs(8), |r| moving(r, 0)), "east_0 never drove");
    let faults = [
        (PoseFault::Absurd(1e300), "outside the lab"),
        (PoseFault::Frame("map".into()), "frame_id \"map\""),
        (PoseFault::Shift(1.0, 0.0), "jump of"),
    ];
    let mut rejected_total = 0;
    for (fault, text) in faults {
        // Each episode starts while east_0 is commanded to drive (or as soon as it is again).
        assert!(r.wait_for(Duration::from_secs(5), |r| r.sim.commands().iter().rev().find(|c| c.car == 0).is_some_and(|c| c.speed > 0.1)), "east_0 not driving before {fault:?}");
        let n_ev = r.events().len();
        let t_f = r.sim.now();
        assert!(r.sim.set_pose_fault("east_0", fault.clone()));
        std::thread::sleep(Duration::from_millis(500));
        r.sim.set_pose_fault("east_0", PoseFault::None);
        let t_end = t_f + 0.5;
        // From the first bad pose on (it arrives after the latency), no command rises; from
        // the pose timeout on, east_0 is stopped.
        let during = commands_between(&r, 0, t_f + latency + period, t_end);
        never_rises(&during).unwrap_or_else(|e| panic!("{fault:?}: {e}"));
        let stopped = commands_between(&r, 0, t_f + latency + timeout + 2.0 * period, t_end);
        assert!(!stopped.is_empty() && stopped.iter().all(|c| c.speed == 0.0), "{fault:?}: east_0 not stopped: {stopped:?}");
        // Logged once for the episode, with the reason; the poses pass again afterwards.
        assert!(r.wait_for(Duration::from_secs(2), |r| r.events()[n_ev..].iter().any(|e| matches!(e, Event::PosesAccepted { car, .. } if car == "east_0"))), "{fault:?}: poses never passed again");
        let ev = r.events()[n_ev..].to_vec();
        let rejections: Vec<_> = ev.iter().filter(|e| matches!(e, Event::PoseRejected { .. })).collect();
        assert_eq!(rejections.len(), 1, "{fault:?}: {rejections:?}");
        let Event::PoseRejected { car, reason, .. } = rejections[0] else { unreachable!() };
        assert_eq!(car, "east_0");
        assert!(reason.to_string().contains(text), "{fault:?}: {reason}");
        let Some(Event::PosesAccepted { rejected, .. }) = ev.iter().find(|e| matches!(e, Event::PosesAccepted { .. })) else { unreachable!() };
        eprintln!("{fault:?}: {rejected} poses rejected, logged as: {}", rejections[0]);
        assert!(*rejected >= 30, "{fault:?}: only {rejected} poses rejected in 0.5 s at 100 Hz");
        rejected_total += rejected;
        assert!(ev.iter().any(|e| matches!(e, Event::Stop { car, cause: StopCause::PoseTimeout { .. }, .. } if car == "east_0")), "{fault:?}: no pose-timeout stop");
        assert!(!ev.iter().any(|e| matches!(e, Event::Stop { car, cause: StopCause::PoseTimeout { .. }, .. } if car == "north_0")), "{fault:?}: north_0 stopped too");
    }
    let s = r.finish();
    assert_eq!(s.poses_rejected, rejected_total);
    assert_eq!(s.pose_reject_episodes, 3);
    assert!(s.max_tracking_error_m < 0.3, "tracking error {:.3e} m", s.max_tracking_error_m);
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
