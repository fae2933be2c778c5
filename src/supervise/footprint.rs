//! The lab's last-line footprint guard and the deadlock breaker's free-drive test, in the
//! right-of-way order shared with the SUMO loop's guard ([`crate::core::priority`]).
//!
//! Unlike [`super::guard`] (which predicts how the simulator executes each vehicle's profile),
//! this one predicts each car driving along its route at its about-to-be-commanded speed: lab
//! cars track a 2-D reference by pure pursuit with a speed lag and noisy poses, so the commanded
//! speed is the best prediction there is.

use super::body::{overlap_anywhere, overlap_in_step, Body};
use crate::core::geometry::RoutePolyline;
use crate::core::ids::VehicleId;
use crate::core::priority::{has_priority, priority_order, PriorityKey};
use crate::core::units::{Meters, MetersPerSecond, Point2, Radians, Seconds};

/// A car's observed state (crossroad frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    /// Centre position.
    pub pos: Point2,
    /// Heading.
    pub heading: Radians,
    /// Speed estimate.
    pub speed: MetersPerSecond,
    /// Projection of the centre onto the route.
    pub along: Meters,
}

/// One car as the footprint guard sees it.
#[derive(Debug, Clone, Copy)]
pub struct GuardCar<'a> {
    /// Its id (the last tie-break of the right-of-way order).
    pub id: &'a VehicleId,
    /// Observed state.
    pub obs: Observed,
    /// The speed it is about to be commanded.
    pub speed: MetersPerSecond,
    /// Its route.
    pub route: &'a RoutePolyline,
    /// Length and width.
    pub size: (Meters, Meters),
    /// Distance along its route at which it enters the junction box.
    pub box_entry: Meters,
    /// Distance along its route at which it leaves the junction box.
    pub box_exit: Meters,
}

/// Number of instants (after `t = 0`) at which the guard predicts the footprints.
const GUARD_STEPS: usize = 12;
/// Spacing of the footprints of the box-entry check's swept path, metres.
const SWEEP_STEP_M: f64 = 0.04;

impl GuardCar<'_> {
    fn key(&self) -> PriorityKey<'_> { PriorityKey::new(self.id, self.obs.along, self.size.0, self.box_entry) }

    /// Footprints (inflated by `margin`) at `t = 0` (the observed pose) and at
    /// `horizon·k/GUARD_STEPS` driving along the route at `speed`, or standing if `stopped`.
    fn bodies(&self, horizon: Seconds, margin: Meters, stopped: bool, speed: MetersPerSecond) -> Vec<Body> {
        let (l, w) = (self.size.0 .0 + 2.0 * margin.0, self.size.1 .0 + 2.0 * margin.0);
        (0..=GUARD_STEPS)
            .map(|k| {
                let tau = horizon.0 * k as f64 / GUARD_STEPS as f64;
                if k == 0 || stopped {
                    Body { centre: self.obs.pos, heading: self.obs.heading.0, length: l, width: w }
                } else {
                    let s = self.obs.along + speed * Seconds(tau);
                    Body { centre: self.route.point_at(s), heading: self.route.heading_at(s).0, length: l, width: w }
                }
            })
            .collect()
    }
}

impl GuardCar<'_> {
    /// Footprints (inflated by `margin`) along its route from where it is until its rear has
    /// left the junction box, every [`SWEEP_STEP_M`].
    fn swept_through_box(&self, margin: Meters) -> Vec<Body> {
        let (l, w) = (self.size.0 .0 + 2.0 * margin.0, self.size.1 .0 + 2.0 * margin.0);
        let end = (self.box_exit.0 + 0.5 * self.size.0 .0).min(self.route.length().0);
        let n = (((end - self.obs.along.0) / SWEEP_STEP_M).ceil().max(0.0) as usize).min(1000);
        (0..=n)
            .map(|k| {
                let s = Meters((self.obs.along.0 + SWEEP_STEP_M * k as f64).min(end));
                Body { centre: self.route.point_at(s), heading: self.route.heading_at(s).0, length: l, width: w }
            })
            .collect()
    }
}

/// The last-line footprint guard. First, don't block the box: a car whose front is before its
/// box entry and would pass it within `horizon` stops if its path through the box (its
/// footprints along its route until its rear has left the box) meets the present footprint
/// of a car whose front is in the box (those have priority anyway; this keeps a car out until
/// its way through is clear, so that cars cannot lock each other inside the box). Then each
/// car's footprint (inflated by `margin` on every side) is
/// predicted along its route at its about-to-be-commanded speed over `[0, horizon]`. For every
/// pair that would overlap, in the right-of-way order shared with the SUMO controller
/// ([`crate::core::priority`]: front in the box, then further past its box entry, then the
/// smaller id): the lower-priority car stops if that clears the pair; else the higher-priority
/// one stops if that clears it (the other is the one driving out of the way); else, if they
/// overlap even both standing (already touching), the lower-priority one stops and the other
/// drives out; else both stop. Stopped cars are predicted standing and the pairs are checked
/// again until nothing changes. The order is total, so two cars never yield to each other for
/// a conflict that one of them stopping clears. Returns, per car, the index of the car it
/// yields to.
pub fn footprint_guard(cars: &[GuardCar<'_>], horizon: Seconds, margin: Meters) -> Vec<Option<usize>> {
    let n = cars.len();
    let mut out: Vec<Option<usize>> = vec![None; n];
    let standing: Vec<_> = cars.iter().map(|c| c.bodies(horizon, margin, true, MetersPerSecond::ZERO)).collect();
    let keys: Vec<PriorityKey<'_>> = cars.iter().map(GuardCar::key).collect();
    for (c, car) in cars.iter().enumerate() {
        let k = &keys[c];
        if k.in_box() || car.speed.0 <= 0.0 || (k.front_past_entry + car.speed * horizon + margin).0 <= 0.0 {
            continue;
        }
        let mut path: Option<Vec<Body>> = None;
        for o in (0..n).filter(|&o| o != c && keys[o].in_box()) {
            let path = path.get_or_insert_with(|| car.swept_through_box(margin));
            if overlap_anywhere(path, &standing[o][..1]) {
                out[c] = Some(o);
                break;
            }
        }
    }
    for _ in 0..=n {
        let bodies: Vec<_> = cars.iter().enumerate().map(|(k, c)| if out[k].is_some() { standing[k].clone() } else { c.bodies(horizon, margin, false, c.speed) }).collect();
        let mut changed = false;
        for a in 0..n {
            for b in a + 1..n {
                if !overlap_in_step(&bodies[a], &bodies[b]) {
                    continue;
                }
                let (hi, lo) = if has_priority(&keys[a], &keys[b]) { (a, b) } else { (b, a) };
                // Whether car k standing clears the pair (the other as predicted now).
                let clears = |k: usize| !overlap_in_step(&standing[k], &bodies[if k == lo { hi } else { lo }]);
                let touching = overlap_in_step(&standing[a], &standing[b]);
                let picks: &[usize] = if clears(lo) || touching {
                    &[lo]
                } else if clears(hi) {
                    &[hi]
                } else {
                    &[lo, hi]
                };
                for &k in picks {
                    if out[k].is_none() {
                        out[k] = Some(if k == lo { hi } else { lo });
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            break;
        }
    }
    out
}

/// Whether car `i` driving along its route at `speed` over `[0, horizon]` stays clear
/// (footprints inflated by `margin`) of every other car, each standing if `standing[k]`, else
/// driving on at its own `speed` (the deadlock breaker's test before it releases a car).
pub fn drive_is_free(cars: &[GuardCar<'_>], standing: &[bool], i: usize, speed: MetersPerSecond, horizon: Seconds, margin: Meters) -> bool {
    let mine = cars[i].bodies(horizon, margin, false, speed);
    cars.iter().enumerate().filter(|&(k, _)| k != i).all(|(k, c)| {
        let stopped = standing.get(k).copied().unwrap_or(true);
        !overlap_in_step(&mine, &c.bodies(horizon, margin, stopped, c.speed))
    })
}


/// The lab's deadlock breaker's choice, once every car that follows a plan has stood still for
/// [`super::STALL_PERIODS`] planning periods ([`super::stall_due`]): the first of the `standing`
/// cars in the shared right-of-way order whose drive at `speed` over `horizon` is free
/// ([`drive_is_free`]), if any.
pub fn release_first(cars: &[GuardCar<'_>], standing: &[bool], speed: MetersPerSecond, horizon: Seconds, margin: Meters) -> Option<usize> {
    let keys: Vec<PriorityKey<'_>> = cars.iter().map(GuardCar::key).collect();
    priority_order(&keys).into_iter().filter(|&k| standing[k]).find(|&k| drive_is_free(cars, standing, k, speed, horizon, margin))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::geometry::crossroad_route;
    use crate::core::settings::{Approach, CrossroadGeometry, Turn};

    /// A 0.3 m × 0.15 m car `along` its straight route from `approach` (default 0.3 m geometry,
    /// box entry at 3 m) about to drive at `speed`.
    fn guard_car<'a>(id: &'a VehicleId, route: &'a RoutePolyline, along: f64, speed: f64) -> GuardCar<'a> {
        let s = Meters(along);
        GuardCar {
            id,
            obs: Observed { pos: route.point_at(s), heading: route.heading_at(s), speed: MetersPerSecond(speed), along: s },
            speed: MetersPerSecond(speed),
            route,
            size: (Meters(0.3), Meters(0.15)),
            box_entry: Meters(3.0),
            box_exit: Meters(3.6),
        }
    }

    #[test]
    fn guard_yields_in_the_shared_order_whichever_car_comes_first() {
        let geom = CrossroadGeometry::default();
        let (w, n) = (crossroad_route(&geom, Approach::West, Turn::Straight, 0).unwrap(), crossroad_route(&geom, Approach::South, Turn::Straight, 0).unwrap());
        let (a, b) = (VehicleId::new("a_west"), VehicleId::new("b_south"));
        let h = Seconds(2.0);
        // Both before the box, the westbound one 5 cm closer to its entry: the other yields.
        let cars = [guard_car(&a, &w, 2.6, 0.5), guard_car(&b, &n, 2.55, 0.5)];
        assert_eq!(footprint_guard(&cars, h, Meters(0.02)), vec![None, Some(0)]);
        let swapped = [cars[1], cars[0]];
        assert_eq!(footprint_guard(&swapped, h, Meters(0.02)), vec![Some(1), None]);
        // Level: the smaller id goes first, in either order.
        let level = [guard_car(&b, &n, 2.6, 0.5), guard_car(&a, &w, 2.6, 0.5)];
        assert_eq!(footprint_guard(&level, h, Meters(0.02)), vec![Some(1), None]);
        // Already touching in the box: only the lower-priority one stops, the other drives out.
        let touching = [guard_car(&a, &w, 3.45, 0.5), guard_car(&b, &n, 3.3, 0.5)];
        assert_eq!(footprint_guard(&touching, h, Meters(0.02)), vec![None, Some(0)]);
        // A standing car in the box blocks the crossing one, which yields; out of reach, nobody does.
        let blocked = [guard_car(&a, &w, 3.3, 0.0), guard_car(&b, &n, 2.55, 0.5)];
        assert_eq!(footprint_guard(&blocked, h, Meters(0.02)), vec![None, Some(0)]);
        assert!(!drive_is_free(&blocked, &[true, true], 1, MetersPerSecond(0.5), h, Meters(0.02)));
        let far = [guard_car(&a, &w, 1.0, 0.0), guard_car(&b, &n, 2.55, 0.5)];
        assert_eq!(footprint_guard(&far, h, Meters(0.02)), vec![None, None]);
        assert!(drive_is_free(&far, &[true, true], 1, MetersPerSecond(0.5), h, Meters(0.02)));
        // Don't block the box: about to enter (slowly: the pairwise prediction sees nothing
        // within the horizon) while a car in the box stands on its way through: it waits; a car
        // in the box on the opposite lane is no reason to wait.
        let slow = [guard_car(&a, &w, 3.3, 0.0), guard_car(&b, &n, 2.8, 0.1)];
        assert_eq!(footprint_guard(&slow, Seconds(0.6), Meters(0.02)), vec![None, Some(0)]);
        let s_route = crossroad_route(&geom, Approach::North, Turn::Straight, 0).unwrap();
        let opposite = [guard_car(&a, &s_route, 3.3, 0.0), guard_car(&b, &n, 2.8, 0.1)];
        assert_eq!(footprint_guard(&opposite, Seconds(0.6), Meters(0.02)), vec![None, None]);
        // ... unless that car drives on too.
        assert!(!drive_is_free(&[guard_car(&a, &w, 2.6, 0.5), far[1]], &[false, true], 1, MetersPerSecond(0.5), h, Meters(0.02)));
    }

}
