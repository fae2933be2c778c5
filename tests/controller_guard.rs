//! The controller's last-line safety guard, without SUMO: the two vehicles of the lab
//! two-vehicle scenario (crossing straight), both 0.6 m before the box, are replayed driving
//! their routes at a constant 0.5 m/s whatever they are told (vehicles that ignore the plan), so
//! their bodies meet at the centre. The guard must act, and before the two bodies first overlap
//! one of them must have been commanded to stop; the commands are deterministic.

mod support;

use ceim::config::Scenario;
use ceim::sumo::net::Network;
use ceim::sumo::cosim::{Command, Controller, StepOutput};
use ceim::sumo::run::WallClock;
use std::path::Path;

/// Runs the replay; returns (per step: vehicles commanded to stop), the first overlap, interventions.
fn replay() -> (Vec<Vec<String>>, Option<(usize, String, String)>, u64) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(&root.join("scenarios/paper/two-vehicle.toml")).unwrap();
    let net = Network::load(&scenario.sumo.net).unwrap();
    let seq = support::replayed_steps(&scenario, &net, 160, |_| 0.6);
    let mut ctl = Controller::new(&scenario, &net, 1).unwrap();
    let mut out = StepOutput::default();
    let mut stops = Vec::new();
    let mut first = None;
    for (k, r) in seq.iter().enumerate() {
        ctl.on_step(r, &WallClock::new(), &mut out).unwrap();
        let zero: Vec<String> = out
            .commands
            .iter()
            .filter_map(|c| match c {
                Command::Speed(id, v) if v.0 == 0.0 => Some(id.to_string()),
                _ => None,
            })
            .collect();
        stops.push(zero);
        if first.is_none() {
            if let Some(e) = ctl.stats.overlaps.events.first() {
                first = Some((k, e.a.clone(), e.b.clone()));
            }
        }
    }
    (stops, first, ctl.supervisor_stats().guard_interventions)
}

#[test]
fn guard_stops_one_of_a_pair_before_their_bodies_meet() {
    let (stops, first, interventions) = replay();
    assert!(interventions > 0, "the two meet at the centre whatever they are told: the guard must act");
    let (k, a, b) = first.expect("vehicles that ignore commands do overlap in this replay");
    assert_ne!(a, b);
    // In some step before the overlap, one of the two was told to stop.
    assert!(
        stops[..k].iter().any(|s| s.contains(&a) || s.contains(&b)),
        "no stop command for {a} or {b} before their overlap at step {k}"
    );
}

#[test]
fn guard_is_deterministic() {
    let (s1, f1, i1) = replay();
    let (s2, f2, i2) = replay();
    assert_eq!((s1, f1, i1), (s2, f2, i2));
}
