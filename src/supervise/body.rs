//! The one rectangle-overlap test of the crate: a vehicle body (oriented rectangle) and the
//! separating-axis test, used by the supervisor's guards, the SUMO run's overlap metric
//! (`report::metrics`) and the simulated lab's collision check (`bridge::labsim`).

use crate::core::units::Point2;

/// A vehicle body: an oriented rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Centre.
    pub centre: Point2,
    /// Heading, radians counter-clockwise from east.
    pub heading: f64,
    /// Length, in metres.
    pub length: f64,
    /// Width, in metres.
    pub width: f64,
}

impl Body {
    /// The four corners (front left, front right, rear right, rear left).
    pub fn corners(&self) -> [(f64, f64); 4] {
        let (c, s) = (self.heading.cos(), self.heading.sin());
        let (hl, hw) = (0.5 * self.length, 0.5 * self.width);
        let (x, y) = (self.centre.x.0, self.centre.y.0);
        [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)].map(|(a, b)| (x + a * c - b * s, y + a * s + b * c))
    }

    /// The same body enlarged by `margin` on every side.
    pub fn inflated(&self, margin: f64) -> Body { Body { length: self.length + 2.0 * margin, width: self.width + 2.0 * margin, ..*self } }

    /// Whether two bodies intersect (separating-axis test; touching does not count).
    pub fn overlaps(&self, o: &Body) -> bool {
        let (ca, cb) = (self.corners(), o.corners());
        for h in [self.heading, o.heading] {
            for (ax, ay) in [(h.cos(), h.sin()), (-h.sin(), h.cos())] {
                let proj = |cs: &[(f64, f64); 4]| {
                    cs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (x, y)| {
                        let p = x * ax + y * ay;
                        (lo.min(p), hi.max(p))
                    })
                };
                let (a0, a1) = proj(&ca);
                let (b0, b1) = proj(&cb);
                if a1 <= b0 + 1e-9 || b1 <= a0 + 1e-9 {
                    return false;
                }
            }
        }
        true
    }

    /// [`Body::overlaps`] after a bounding-circle test (skips the separating-axis test for bodies
    /// far apart, the common case with many vehicles).
    pub fn overlaps_fast(&self, o: &Body) -> bool {
        let r = 0.5 * (self.length.hypot(self.width) + o.length.hypot(o.width));
        let (dx, dy) = (self.centre.x.0 - o.centre.x.0, self.centre.y.0 - o.centre.y.0);
        dx * dx + dy * dy < r * r && self.overlaps(o)
    }
}

/// Whether two predictions (bodies at the same instants) overlap at some common instant.
pub fn overlap_in_step(a: &[Body], b: &[Body]) -> bool { a.iter().zip(b).any(|(x, y)| x.overlaps_fast(y)) }

/// Whether any body of `a` overlaps any body of `b` (swept paths, whatever the instants).
pub fn overlap_anywhere(a: &[Body], b: &[Body]) -> bool { a.iter().any(|x| b.iter().any(|y| x.overlaps_fast(y))) }

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separating_axis_test() {
        let car = |x: f64, y: f64, h: f64| Body { centre: Point2::new(x, y), heading: h, length: 0.3, width: 0.15 };
        assert!(car(0.0, 0.0, 0.0).overlaps(&car(0.2, 0.0, 0.0)));
        assert!(!car(0.0, 0.0, 0.0).overlaps(&car(0.31, 0.0, 0.0)));
        // Touching is no overlap.
        assert!(!car(0.0, 0.0, 0.0).overlaps(&car(0.3, 0.0, 0.0)));
        // Crossing at right angles, the corner of one inside the other.
        assert!(car(0.0, 0.0, 0.0).overlaps(&car(0.1, 0.1, std::f64::consts::FRAC_PI_2)));
        assert!(!car(0.0, 0.0, 0.0).overlaps(&car(0.0, 0.16, 0.0)));
        // Rotated 45°: the corner reaches closer than the axis-aligned box would.
        assert!(car(0.0, 0.0, 0.0).overlaps(&car(0.0, 0.18, std::f64::consts::FRAC_PI_4)));
        assert!(!car(0.0, 0.0, 0.0).overlaps(&car(0.0, 0.25, std::f64::consts::FRAC_PI_4)));
        assert_eq!(car(0.0, 0.0, 0.0).overlaps_fast(&car(0.25, 0.2, 0.7)), car(0.0, 0.0, 0.0).overlaps(&car(0.25, 0.2, 0.7)));
        let a = [car(0.0, 0.0, 0.0), car(1.0, 0.0, 0.0)];
        let b = [car(1.0, 0.0, 0.0), car(5.0, 0.0, 0.0)];
        assert!(!overlap_in_step(&a, &b));
        assert!(overlap_anywhere(&a, &b));
        assert_eq!(car(0.0, 0.0, 0.0).inflated(0.1).length, 0.5);
    }
}
