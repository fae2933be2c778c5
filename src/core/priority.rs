//! The right-of-way order of the last-line safety guards (beyond the paper), shared by the
//! SUMO controller (`sumo::cosim`) and the lab bridge (`bridge::control`), so that both resolve
//! a predicted conflict, and pick whom their deadlock breaker releases, the same way.
//!
//! The order is total and strict: a vehicle whose front is past its junction-box entry comes
//! before one whose front is not; then the one whose front is further past (or closer to) its
//! box entry; then the smaller id. Since every pair is ordered the same way whichever of the two
//! asks, two vehicles never yield to each other.

use super::ids::VehicleId;
use super::units::Meters;
use std::cmp::Ordering;

/// A vehicle's place in the right-of-way order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PriorityKey<'a> {
    /// The vehicle (last tie-break: the smaller id goes first).
    pub id: &'a VehicleId,
    /// How far its front is past its route's junction-box entry (negative before it), metres.
    pub front_past_entry: Meters,
}

impl<'a> PriorityKey<'a> {
    /// The key of a vehicle whose centre is `along` its route, `length` long, on a route that
    /// enters the junction box at `box_entry` (distances along the route).
    pub fn new(id: &'a VehicleId, along: Meters, length: Meters, box_entry: Meters) -> PriorityKey<'a> {
        PriorityKey { id, front_past_entry: along + Meters(0.5 * length.0) - box_entry }
    }

    /// Whether its front is past the box entry.
    pub fn in_box(&self) -> bool { self.front_past_entry.0 > 0.0 }
}

/// The right-of-way order: `Less` if `a` goes before `b` (`b` yields), `Greater` if `b` goes
/// first; `Equal` only for the same id at the same place. A total order (distances compare by
/// `f64::total_cmp`, so even a NaN has a fixed place).
pub fn right_of_way(a: &PriorityKey<'_>, b: &PriorityKey<'_>) -> Ordering {
    b.in_box()
        .cmp(&a.in_box())
        .then_with(|| b.front_past_entry.0.total_cmp(&a.front_past_entry.0))
        .then_with(|| a.id.as_str().cmp(b.id.as_str()))
}

/// Whether `a` goes before `b`.
pub fn has_priority(a: &PriorityKey<'_>, b: &PriorityKey<'_>) -> bool { right_of_way(a, b) == Ordering::Less }

/// Indices of `keys` in right-of-way order (first = highest priority).
pub fn priority_order(keys: &[PriorityKey<'_>]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..keys.len()).collect();
    order.sort_by(|&i, &j| right_of_way(&keys[i], &keys[j]));
    order
}

/// The least time for a vehicle at `v0` (m/s) to cover `d` metres at acceleration `a` up to
/// `v_max` (no braking): the earliest it can be there. 0 for `d <= 0`; infinite for a vehicle
/// that cannot move (`a <= 0` and `v0 <= 0`, or `v_max <= 0`).
pub fn earliest_arrival(d: f64, v0: f64, a: f64, v_max: f64) -> f64 {
    if d <= 0.0 {
        return 0.0;
    }
    let v0 = v0.clamp(0.0, v_max.max(0.0));
    if v_max <= 0.0 || (a <= 0.0 && v0 <= 0.0) {
        return f64::INFINITY;
    }
    if a <= 0.0 {
        return d / v0;
    }
    let t1 = (v_max - v0) / a;
    let d1 = v0 * t1 + 0.5 * a * t1 * t1;
    if d <= d1 { (-v0 + (v0 * v0 + 2.0 * a * d).sqrt()) / a } else { t1 + (d - d1) / v_max }
}

/// The conflict-arrival service order ([`crate::core::settings::ServiceOrder::ConflictArrival`]):
/// indices `0..n` such that, where possible, `a` comes before `b` whenever `first(a, b)` is
/// `Some(true)` (the two conflict and `a` is first there; `first(b, a)` must then be
/// `Some(false)`); `None` means no conflict. Greedy: the next vehicle is the first in `nearest`
/// (a permutation of `0..n`, e.g. [`priority_order`]) that no remaining vehicle goes before; if
/// every remaining vehicle has such a predecessor (a cycle), the first remaining in `nearest`.
pub fn precedence_order(nearest: &[usize], first: impl Fn(usize, usize) -> Option<bool>) -> Vec<usize> {
    let n = nearest.len();
    let mut done = vec![false; n];
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let free = |a: usize| (0..n).all(|b| b == a || done[b] || first(b, a) != Some(true));
        let pick = nearest.iter().copied().find(|&a| !done[a] && free(a)).or_else(|| nearest.iter().copied().find(|&a| !done[a]));
        let Some(pick) = pick else { break };
        done[pick] = true;
        out.push(pick);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn id(s: &str) -> VehicleId { VehicleId::new(s) }

    #[test]
    fn in_box_then_advance_then_id() {
        let (a, b, c) = (id("a"), id("b"), id("c"));
        let entry = Meters(3.0);
        // b's front is in the box; a is further along its route but before its box entry.
        let ka = PriorityKey::new(&a, Meters(2.5), Meters(0.3), Meters(3.5));
        let kb = PriorityKey::new(&b, Meters(2.9), Meters(0.3), entry);
        assert!(kb.in_box() && !ka.in_box());
        assert!(has_priority(&kb, &ka) && !has_priority(&ka, &kb));
        // Both before the box: the one closer to its entry goes first.
        let kc = PriorityKey::new(&c, Meters(2.0), Meters(0.3), entry);
        assert!(has_priority(&ka, &kc));
        // Exactly level: the smaller id goes first, whichever asks.
        let ka2 = PriorityKey::new(&a, Meters(2.0), Meters(0.3), entry);
        assert!(has_priority(&ka2, &kc) && !has_priority(&kc, &ka2));
        assert_eq!(priority_order(&[kc, ka, kb]), vec![2, 1, 0]);
    }

    #[test]
    fn earliest_arrival_accelerates_then_cruises() {
        assert_eq!(earliest_arrival(-1.0, 0.5, 1.0, 1.0), 0.0);
        // From rest at 1 m/s² to 1 m/s: 0.5 m in 1 s, then 1 m/s.
        assert!((earliest_arrival(0.5, 0.0, 1.0, 1.0) - 1.0).abs() < 1e-12);
        assert!((earliest_arrival(2.5, 0.0, 1.0, 1.0) - 3.0).abs() < 1e-12);
        // Within the acceleration phase: 0.5 a t² + v0 t = d.
        assert!((earliest_arrival(0.3, 0.5, 1.0, 1.0) - (-0.5 + (0.25f64 + 0.6).sqrt())).abs() < 1e-12);
        assert_eq!(earliest_arrival(1.0, 0.0, 0.0, 1.0), f64::INFINITY);
        assert!((earliest_arrival(1.0, 2.0, 0.0, 2.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn precedence_order_serves_the_first_at_each_conflict() {
        // Nearest order 0, 1, 2, 3; vehicle 2 reaches its conflict with 1 first (the regression
        // of random-lab-21: the nearer car's conflict cell is its second box cell).
        let first = |a: usize, b: usize| match (a, b) {
            (2, 1) => Some(true),
            (1, 2) => Some(false),
            _ => None,
        };
        assert_eq!(precedence_order(&[0, 1, 2, 3], first), vec![0, 2, 1, 3]);
        // A cycle 0 < 1 < 2 < 0: the nearest order breaks it.
        let cyc = |a: usize, b: usize| match (a, b) {
            (0, 1) | (1, 2) | (2, 0) => Some(true),
            (1, 0) | (2, 1) | (0, 2) => Some(false),
            _ => None,
        };
        assert_eq!(precedence_order(&[1, 0, 2], cyc), vec![1, 2, 0]);
        // No conflicts: the nearest order.
        assert_eq!(precedence_order(&[3, 1, 2, 0], |_, _| None), vec![3, 1, 2, 0]);
    }

    #[test]
    fn the_order_is_total_and_antisymmetric() {
        let ids: Vec<VehicleId> = (0..6).map(|k| id(&format!("v{k}"))).collect();
        let alongs = [2.0, 2.0, 2.85, 3.1, f64::NAN, 1.0];
        let keys: Vec<PriorityKey<'_>> = ids.iter().zip(alongs).map(|(v, s)| PriorityKey::new(v, Meters(s), Meters(0.3), Meters(3.0))).collect();
        for a in &keys {
            for b in &keys {
                let (ab, ba) = (right_of_way(a, b), right_of_way(b, a));
                assert_eq!(ab, ba.reverse());
                assert_eq!(ab == Ordering::Equal, a.id == b.id);
                for c in &keys {
                    if has_priority(a, b) && has_priority(b, c) {
                        assert!(has_priority(a, c));
                    }
                }
            }
        }
    }
}
