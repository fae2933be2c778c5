//! The SUMO loop's last-line safety guard and deadlock breaker (beyond the paper; both switched
//! by `[controller] guard` / `--no-guard`), over the supervisor's vehicles.

use super::body::{overlap_in_step, Body};
use super::motion::drive_on;
use super::{stall_due, Phase, Supervised};
use crate::core::priority::{has_priority, right_of_way, PriorityKey};
use crate::core::units::{Meters, Seconds};

/// The safety guard's body margin on every side, as a fraction of the vehicle's length.
pub const GUARD_MARGIN: f64 = 0.1;
/// The safety guard's prediction horizon beyond the largest stopping time, in seconds.
pub const GUARD_EXTRA_S: f64 = 0.5;
/// Largest number of steps a prediction covers.
const MAX_STEPS: usize = 400;

/// The guard's priority key of a vehicle: how far its front is past its box entry
/// ([`crate::core::priority`]).
fn key(v: &Supervised) -> PriorityKey<'_> { PriorityKey::new(&v.id, v.along, v.limits.length_m, v.box_in_out.0) }

/// The last-line safety guard: which controlled vehicles must stop now.
///
/// Every step each present vehicle's motion over a short horizon (the largest stopping time
/// `v_max / b` plus [`GUARD_EXTRA_S`]) is predicted step by step as the simulator will execute it
/// ([`predict`]). When two vehicles of different approaches would overlap, the one of lower
/// priority is commanded to stop (at its maximal deceleration), unless stopping it cannot clear
/// the conflict while stopping the other can (then the other stops); the prediction is
/// repeated, and if a conflict remains, the other one stops too. Priority is the total order of
/// [`crate::core::priority`] (front in the box first, then further past its box entry, then the
/// smaller id). A vehicle the supervisor does not control cannot be stopped.
///
/// Two vehicles driving body plans of the same cycle (`motion = "body"`), both on their plan
/// (within `tol` of their target, no cell outside their checked footprint, not stopped or
/// released), are not checked: the IM checked their bodies against each other and they execute
/// exactly that; the guard is for plans that were not checked or are not followed.
///
/// Two more pairs are left alone, because what the guard would predict for them does not happen:
/// * **A vehicle that has cleared the box, ahead on the exit lane of another** (their routes end
///   at the same point; the other has not cleared the box, [`ahead_on_the_exit_lane`]): SUMO's
///   car following (speed mode bit 0) keeps the follower behind it, as on a shared approach
///   lane. Predicted at constant speed, a handed-back leader that SUMO accelerates was taken to
///   block its follower.
/// * **A vehicle entering the control zone, not yet taken over** ([`Phase::Free`], in the zone
///   since the last planning cycle, so the next one takes it over, [`TakeOver`]):
///   it cannot be stopped now, but it can be from its take-over on. When it can stop clear of
///   the other vehicle from then, and the other can stop clear of it from then should the
///   take-over not come ([`waits_for_take_over`]), the other vehicle is not stopped now; after
///   the take-over the guard judges the pair as any other. Before, a planned vehicle of
///   priority was stopped for a free car predicted at SUMO's lane speed into the box.
pub fn guard(vehicles: &[Supervised], now: Seconds, step: Seconds, tol: Meters, takeover: Option<TakeOver>) -> Vec<bool> {
    let n = vehicles.len();
    let mut stop = vec![false; n];
    let dt = step.0.max(1e-3);
    let horizon = vehicles
        .iter()
        .filter(|v| v.phase.present())
        .map(|v| v.limits.max_speed_mps.0 / v.limits.max_decel_mps2.0.max(1e-6))
        .fold(0.0, f64::max)
        + GUARD_EXTRA_S;
    let steps = ((horizon / dt).ceil() as usize).clamp(1, MAX_STEPS);
    let at_target = |v: &Supervised| v.profile.as_ref().and_then(|p| p.target(now)).is_some_and(|x| (x.0 - v.along.0).abs() <= tol.0);
    for _ in 0..=n {
        let bodies: Vec<Option<Vec<Body>>> = vehicles.iter().zip(&stop).map(|(v, &s)| v.phase.present().then(|| predict(v, now, dt, steps, s))).collect();
        let mut changed = false;
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (&vehicles[i], &vehicles[j]);
                // Same approach: car following (SUMO's, speed mode bit 0) keeps them apart on a
                // shared lane; only where their routes part inside the box (different turns, one
                // of them in it) is the pair checked.
                if a.approach == b.approach && (a.turn == b.turn || !(key(a).in_box() || key(b).in_box())) {
                    continue;
                }
                if ahead_on_the_exit_lane(a, b) {
                    continue;
                }
                let on_plan = |v: &Supervised, k: usize| v.phase == Phase::Planned && !stop[k] && !v.off_plan && v.plan_clean && v.checked.is_some() && at_target(v);
                if on_plan(a, i) && on_plan(b, j) && a.checked.as_ref().map(|c| c.0) == b.checked.as_ref().map(|c| c.0) {
                    continue;
                }
                let (Some(pa), Some(pb)) = (&bodies[i], &bodies[j]) else { continue };
                if !overlap_in_step(pa, pb) {
                    continue;
                }
                let (hi, lo) = if has_priority(&key(a), &key(b)) { (i, j) } else { (j, i) };
                let can = |k: usize| vehicles[k].phase.controlled() && !stop[k];
                // Whether stopping `k` alone clears this pair.
                let clears = |k: usize| {
                    let other = if k == i { pb } else { pa };
                    !overlap_in_step(&predict(&vehicles[k], now, dt, steps, true), other)
                };
                // The lower-priority vehicle stops; if that cannot clear the conflict but
                // stopping the other can (it is the one in the way), the other stops. A
                // lower-priority vehicle not taken over yet that will be in time to stop: nobody
                // stops now.
                let pick = if can(lo) && (clears(lo) || !can(hi) || !clears(hi)) {
                    Some(lo)
                } else if !can(lo) && can(hi) && takeover.is_some_and(|w| waits_for_take_over(&vehicles[lo], &vehicles[hi], now, dt, steps, w)) {
                    None
                } else if can(hi) {
                    Some(hi)
                } else {
                    None
                };
                if let Some(k) = pick {
                    stop[k] = true;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    stop
}

/// The deadlock breaker. The receding horizon can re-sample "wait first" for every vehicle cycle
/// after cycle (or the guard can hold the vehicles the plan lets go): when every controlled
/// vehicle has stood still ([`Supervised::standing`]) for [`super::STALL_PERIODS`] planning
/// periods (`stall` accumulates the standing time, one `step` per call), the vehicle first in
/// the guard's priority order whose drive along its route at `v_max` the guard finds free of
/// conflicts with the others (standing as they are) is released ([`Phase::Forced`]): it drives
/// on and no longer follows the plan until it is handed back; the guard still stops it if a
/// conflict appears. Vehicles already released count as standing when they stand (the guard
/// stopped them). If no vehicle's drive is free with the guard's margin, a second pass tries
/// each (released ones too) with its real body: one that passes is released *tight* and the
/// guard predicts its body without margin (the others keep theirs). Returns whether it released
/// a vehicle.
pub fn break_deadlock(vehicles: &mut [Supervised], stall: &mut Seconds, now: Seconds, step: Seconds, period: Seconds) -> bool {
    let ctl: Vec<usize> = (0..vehicles.len()).filter(|&i| vehicles[i].phase.controlled()).collect();
    let still = !ctl.is_empty() && ctl.iter().all(|&i| vehicles[i].standing());
    if !still {
        *stall = Seconds::ZERO;
        return false;
    }
    *stall += step;
    if !stall_due(*stall, period) {
        return false;
    }
    *stall = Seconds::ZERO;
    let mut order = ctl.clone();
    order.sort_by(|&a, &b| right_of_way(&key(&vehicles[a]), &key(&vehicles[b])));
    let dt = step.0.max(1e-3);
    // First pass with the guard's margin; if no vehicle can go, a second pass with the released
    // vehicle's real body (a vehicle standing at the box edge can intrude on the enlarged body
    // of one crossing diagonally in front of it while the real bodies are clear; each then waits
    // for the other forever). Already released vehicles that stand again (the guard stopped
    // them) are candidates again in the second pass.
    for tight in [false, true] {
        for &i in &order {
            let forced = vehicles[i].phase == Phase::Forced;
            if forced && (!tight || vehicles[i].tight) {
                continue;
            }
            let v = &mut vehicles[i];
            let saved = (v.profile.take(), v.phase, v.tight);
            let steps = ((((v.limits.max_speed_mps.0 / v.limits.max_accel_mps2.0.max(1e-6)) + 2.0 * GUARD_EXTRA_S + 1.0) / dt).ceil() as usize).clamp(1, MAX_STEPS);
            v.profile = Some(drive_on(v.along, v.route.length(), now, step, v.limits.max_speed_mps));
            v.phase = Phase::Forced;
            v.tight = tight;
            let v = &vehicles[i];
            let mine = predict(v, now, dt, steps, false);
            let free = ctl.iter().filter(|&&j| j != i && vehicles[j].approach != v.approach).all(|&j| !overlap_in_step(&mine, &predict(&vehicles[j], now, dt, steps, true)));
            if free {
                return true;
            }
            let v = &mut vehicles[i];
            (v.profile, v.phase, v.tight) = saved;
        }
    }
    false
}

/// Whether exactly one of `a`, `b` has cleared the box and both routes end on the same exit
/// lane (at the same point): the one that cleared it is ahead on that lane, and SUMO's car
/// following keeps the other behind it (speed mode bit 0, kept under the IM:
/// `crate::sumo::cosim::SPEED_MODE_IM`).
fn ahead_on_the_exit_lane(a: &Supervised, b: &Supervised) -> bool {
    let end = |v: &Supervised| v.route.point_at(v.route.length());
    let tol = 0.25 * a.limits.width_m.0.min(b.limits.width_m.0);
    a.cleared_box() != b.cleared_box() && end(a).dist(end(b)).0 <= tol
}

/// When a vehicle that enters the control zone is taken over: at the first planning cycle after
/// it entered (the supervisor's [`Supervisor`](super::Supervisor) knows when the last one was).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TakeOver {
    /// The last planning cycle: a vehicle in the zone since then or before was not taken over
    /// by it, and need not be by the next.
    pub since: Seconds,
    /// The latest time the next cycle takes a vehicle over (its time, one planning period after
    /// the last, and one simulator step for cycles that fall between the simulator's steps).
    pub by: Seconds,
}

/// Whether the guard may wait for `lo`'s take-over instead of stopping `hi` now: `lo` is free
/// (not taken over yet) and entered the zone after the last planning cycle, so the next one,
/// by `w.by`, takes it over (then it is controlled and the guard can stop it), and from then
/// both ways out clear the pair over the horizon extended by the wait:
/// * taken over then, `lo` stopping from then clears `hi` driving on;
/// * not taken over then (the next cycle does not plan it), `hi` stopping from then clears
///   `lo` driving on.
///
/// Until its take-over `lo` is predicted speeding up at its maximal acceleration (SUMO drives it
/// towards the lane speed), at least to its top speed.
fn waits_for_take_over(lo: &Supervised, hi: &Supervised, now: Seconds, dt: f64, steps: usize, w: TakeOver) -> bool {
    let Some(entry) = lo.zone_entry else { return false };
    if !(lo.phase == Phase::Free && lo.in_zone && entry.0 > w.since.0 + 1e-9 && now.0 <= w.by.0 + 1e-9) {
        return false;
    }
    let from = w.by;
    let steps = (steps + ((from.0 - now.0).max(0.0) / dt).ceil() as usize).min(MAX_STEPS);
    let (lo_stops, lo_on) = (predict_free(lo, now, dt, steps, from, true), predict_free(lo, now, dt, steps, from, false));
    let (hi_on, hi_stops) = (predict(hi, now, dt, steps, false), predict_with(hi, now, dt, steps, Some(from)));
    !overlap_in_step(&lo_stops, &hi_on) && !overlap_in_step(&lo_on, &hi_stops)
}

/// The predicted bodies of a free vehicle: speeding up at its maximal acceleration until
/// `until` (to at most its top speed, or the speed it has if higher), then stopping at its
/// maximal deceleration if `stop`, else keeping its speed.
fn predict_free(v: &Supervised, now: Seconds, dt: f64, steps: usize, until: Seconds, stop: bool) -> Vec<Body> {
    let l = &v.limits;
    let top = l.max_speed_mps.0.max(v.speed.0);
    let (mut s, mut speed) = (v.along.0, v.speed.0);
    let alongs = (0..steps).map(|k| {
        let t = now.0 + dt * k as f64;
        speed = if t + 1e-9 < until.0 {
            (speed + l.max_accel_mps2.0 * dt).min(top)
        } else if stop {
            (speed - l.max_decel_mps2.0 * dt).max(0.0)
        } else {
            speed
        };
        s += speed * dt;
        s
    });
    bodies_at(v, alongs)
}

/// The predicted bodies of `v` at steps 1..=steps of `dt` from `now`, as the simulator will
/// execute its commands: a controlled vehicle tracks its profile (speed clipped to
/// `[0, v_max]` and to the acceleration limits; 0 if `stop`), an uncontrolled one keeps its
/// speed. The body (length × width enlarged by [`GUARD_MARGIN`] of its length on every side,
/// unless released tight) is placed on its route polyline at the predicted distance.
pub fn predict(v: &Supervised, now: Seconds, dt: f64, steps: usize, stop: bool) -> Vec<Body> { predict_with(v, now, dt, steps, stop.then_some(now)) }

/// [`predict`], commanded to stop from the time `stop_from` on (a controlled vehicle).
fn predict_with(v: &Supervised, now: Seconds, dt: f64, steps: usize, stop_from: Option<Seconds>) -> Vec<Body> {
    let l = &v.limits;
    let (mut s, mut speed) = (v.along.0, v.speed.0);
    let controlled = v.phase.controlled();
    let alongs = (0..steps).map(|k| {
        let t = now.0 + dt * k as f64;
        let cmd = if stop_from.is_some_and(|f| t + 1e-9 >= f.0) {
            0.0
        } else if !controlled {
            speed
        } else {
            match v.profile.as_ref().and_then(|p| p.target(Seconds(t + dt))) {
                Some(target) => ((target.0 - s) / dt).clamp(0.0, l.max_speed_mps.0),
                None => speed,
            }
        };
        speed = cmd.clamp((speed - l.max_decel_mps2.0 * dt).max(0.0), speed + l.max_accel_mps2.0 * dt);
        s += speed * dt;
        s
    });
    bodies_at(v, alongs)
}

/// `v`'s bodies (enlarged by [`GUARD_MARGIN`] of its length on every side unless released
/// tight) on its route at the given along-route distances.
fn bodies_at(v: &Supervised, alongs: impl Iterator<Item = f64>) -> Vec<Body> {
    let l = &v.limits;
    let margin = if v.tight { 0.0 } else { GUARD_MARGIN * l.length_m.0 };
    alongs
        .map(|s| {
            let along = Meters(s.min(v.route.length().0));
            Body { centre: v.route.point_at(along), heading: v.route.heading_at(along).0, length: l.length_m.0 + 2.0 * margin, width: l.width_m.0 + 2.0 * margin }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::geometry::crossroad_route;
    use crate::core::ids::VehicleId;
    use crate::core::settings::{Approach, CrossroadGeometry, Turn, VehicleLimits};
    use crate::core::units::MetersPerSecond;
    use crate::supervise::motion::Profile;
    use std::sync::Arc;

    /// A controlled vehicle of the default lab geometry `along` its straight route from
    /// `approach`, driving at `speed` and told to keep it.
    fn vehicle(id: &str, approach: Approach, along: f64, speed: f64) -> Supervised { vehicle_on(id, approach, Turn::Straight, along, speed) }

    /// [`vehicle`] on the route of `turn`.
    fn vehicle_on(id: &str, approach: Approach, turn: Turn, along: f64, speed: f64) -> Supervised {
        let geom = CrossroadGeometry::default();
        let route = Arc::new(crossroad_route(&geom, approach, turn, 0).unwrap());
        let entry = crate::core::geometry::box_entry_along(&geom);
        let exit = route.length() - geom.arm_length_m;
        let mut v = Supervised::new(VehicleId::new(id), approach, turn, VehicleLimits::default(), route, (entry, exit));
        v.phase = Phase::Planned;
        v.along = Meters(along);
        v.speed = MetersPerSecond(speed);
        v.profile = Some(drive_on(v.along, v.route.length(), Seconds::ZERO, Seconds(0.05), MetersPerSecond(speed)));
        v
    }

    #[test]
    fn the_lower_priority_vehicle_stops_and_uncontrolled_ones_cannot() {
        let geom = CrossroadGeometry::default();
        let entry = crate::core::geometry::box_entry_along(&geom).0;
        // Both heading for the box at the same speed; the westbound one is closer to it.
        let mut vs = vec![vehicle("a", Approach::West, entry - 0.2, 0.5), vehicle("b", Approach::South, entry - 0.3, 0.5)];
        let stop = guard(&vs, Seconds::ZERO, Seconds(0.05), Meters(0.01), None);
        assert_eq!(stop, vec![false, true]);
        // Far apart: nobody stops.
        vs[1].along = Meters(0.0);
        vs[1].profile = Some(Profile { t0: Seconds::ZERO, dt: Seconds(0.05), along: vec![Meters(0.0)] });
        vs[1].speed = MetersPerSecond(0.0);
        assert_eq!(guard(&vs, Seconds::ZERO, Seconds(0.05), Meters(0.01), None), vec![false, false]);
        // The lower-priority one is not controlled: the other stops if that clears the pair.
        let mut vs = vec![vehicle("a", Approach::West, entry - 0.2, 0.5), vehicle("b", Approach::South, entry - 0.3, 0.5)];
        vs[1].phase = Phase::Free;
        let stop = guard(&vs, Seconds::ZERO, Seconds(0.05), Meters(0.01), None);
        assert!(!stop[1]);
    }

    #[test]
    fn a_follower_behind_a_car_that_cleared_the_box_is_left_to_car_following() {
        // a turned right from the south into the east exit and is slow there; b comes straight
        // from the west into the same exit lane, fast, 0.3 m behind a's body.
        let (step, tol, takeover) = (Seconds(0.05), Meters(0.01), None);
        let a = vehicle_on("a", Approach::South, Turn::Right, 0.0, 0.1);
        let b = vehicle_on("b", Approach::West, Turn::Straight, 0.0, 0.8);
        let scene = |past_exit: f64| {
            let (mut a, mut b) = (a.clone(), b.clone());
            a.along = Meters(a.box_in_out.1 .0 + past_exit);
            a.profile = Some(drive_on(a.along, a.route.length(), Seconds::ZERO, step, MetersPerSecond(0.1)));
            b.along = Meters(b.box_in_out.1 .0 + past_exit - 0.6);
            b.profile = Some(drive_on(b.along, b.route.length(), Seconds::ZERO, step, MetersPerSecond(0.8)));
            vec![a, b]
        };
        // Its body has cleared the box (rear 0.02 m past the exit) and SUMO drives it: b is not
        // stopped, SUMO's car following keeps it behind.
        let mut vs = scene(0.17);
        vs[0].phase = Phase::HandedBack;
        assert_eq!(guard(&vs, Seconds::ZERO, step, tol, takeover), vec![false, false]);
        // Its rear still in the box: the pair is checked and b, of lower priority, stops.
        let vs = scene(0.13);
        assert_eq!(guard(&vs, Seconds::ZERO, step, tol, takeover), vec![false, true]);
        // The rule itself: one of them cleared, both routes ending on that exit lane.
        let vs = scene(0.17);
        assert!(ahead_on_the_exit_lane(&vs[0], &vs[1]) && ahead_on_the_exit_lane(&vs[1], &vs[0]));
        let mut left = vehicle_on("c", Approach::West, Turn::Left, 0.0, 0.8);
        left.along = vs[1].along;
        assert!(!ahead_on_the_exit_lane(&vs[0], &left), "another exit lane");
        assert!(!ahead_on_the_exit_lane(&scene(0.13)[0], &vs[1]), "neither cleared the box");
        let mut both = scene(0.17);
        both[1].along = Meters(both[1].box_in_out.1 .0 + 0.2);
        assert!(!ahead_on_the_exit_lane(&both[0], &both[1]), "both cleared it");
    }

    #[test]
    fn a_car_entering_the_zone_is_stopped_after_its_take_over_not_the_one_in_front_of_it() {
        let geom = CrossroadGeometry::default();
        let entry = crate::core::geometry::box_entry_along(&geom).0;
        let (step, tol) = (Seconds(0.05), Meters(0.01));
        // The last planning cycle was at -0.1 s; the next takes a newcomer over by 0.2 s.
        let takeover = Some(TakeOver { since: Seconds(-0.1), by: Seconds(0.2) });
        // a, planned, is entering the box; b comes from the south at SUMO's speed, 1.8 m before
        // the box, just inside the zone and not taken over yet: kept at 2 m/s it meets a.
        let scene = |a_along: f64, entered: f64| {
            let mut vs = vec![vehicle("a", Approach::West, a_along, 0.5), vehicle("b", Approach::South, entry - 1.8, 2.0)];
            vs[1].phase = Phase::Free;
            vs[1].profile = None;
            vs[1].in_zone = true;
            vs[1].zone_entry = Some(Seconds(entered));
            vs
        };
        // b entered the zone 0.05 s ago, after the last cycle: taken over by 0.2 s, it can still
        // stop before the box, and a could still stop short of b's path then. Nobody stops now.
        assert_eq!(guard(&scene(entry - 0.05, -0.05), Seconds::ZERO, step, tol, takeover), vec![false, false]);
        // b was in the zone before the last cycle (which did not take it over): a, the one that
        // can stop, stops. So it does before the first cycle.
        assert_eq!(guard(&scene(entry - 0.05, -0.5), Seconds::ZERO, step, tol, takeover), vec![true, false]);
        assert_eq!(guard(&scene(entry - 0.05, -0.05), Seconds::ZERO, step, tol, None), vec![true, false]);
        // Taken over only by 0.45 s, b could not stop before the box: a stops.
        let late = Some(TakeOver { since: Seconds(-0.1), by: Seconds(0.45) });
        assert_eq!(guard(&scene(entry - 0.05, -0.05), Seconds::ZERO, step, tol, late), vec![true, false]);
        // b not in the zone (no take-over coming): a stops.
        let mut vs = scene(entry - 0.05, -0.05);
        vs[1].in_zone = false;
        assert_eq!(guard(&vs, Seconds::ZERO, step, tol, takeover), vec![true, false]);
        // b below its top speed speeds up until its take-over (SUMO drives it): 0.39 m before
        // the box at 0.6 m/s it could stop short of a's path at that speed, not from the speed
        // it will have. a stops.
        let mut vs = scene(entry - 0.05, -0.05);
        (vs[1].along, vs[1].speed) = (Meters(entry - 0.39), MetersPerSecond(0.6));
        assert_eq!(guard(&vs, Seconds::ZERO, step, tol, takeover), vec![true, false]);
        // a already 0.1 m into the box: stopping now still keeps it out of b's path, stopping
        // only at b's take-over would not, should the take-over not come. a stops now.
        assert_eq!(guard(&scene(entry + 0.1, -0.05), Seconds::ZERO, step, tol, takeover), vec![true, false]);
    }

    #[test]
    fn the_breaker_waits_for_the_stall_then_releases_the_first_free_vehicle() {
        let geom = CrossroadGeometry::default();
        let entry = crate::core::geometry::box_entry_along(&geom).0;
        let mut vs = vec![vehicle("a", Approach::West, entry - 0.2, 0.0), vehicle("b", Approach::South, entry - 0.3, 0.0)];
        let (step, period) = (Seconds(0.05), Seconds(0.2));
        let mut stall = Seconds::ZERO;
        let calls = (super::super::STALL_PERIODS * period.0 / step.0).round() as usize;
        for _ in 1..calls {
            assert!(!break_deadlock(&mut vs, &mut stall, Seconds::ZERO, step, period));
        }
        assert!(break_deadlock(&mut vs, &mut stall, Seconds::ZERO, step, period));
        // The one first in the right-of-way order (closer to its box entry) goes.
        assert_eq!(vs[0].phase, Phase::Forced);
        assert_eq!(vs[1].phase, Phase::Planned);
        // A moving vehicle resets the stall.
        vs[1].speed = MetersPerSecond(0.5);
        let mut stall = Seconds(10.0);
        assert!(!break_deadlock(&mut vs, &mut stall, Seconds::ZERO, step, period));
        assert_eq!(stall, Seconds::ZERO);
    }
}
