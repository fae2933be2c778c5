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
