//! Route polylines and the analytic route centrelines of the symmetric crossroad.
//!
//! World frame: junction centre at the origin, x east, y north, right-hand traffic. Every arm
//! carries `lanes_per_direction` lanes per direction of width `lane_width_m`; the junction box is
//! `[-h, h]²` with `h = CrossroadGeometry::half_box()`, and each arm extends `arm_length_m`
//! beyond the box. Lane `k` (0 = rightmost, as in SUMO) of a direction has its centreline at
//! distance `h - (k + 1/2)·w` from the road's axis, on the right-hand side of the direction of
//! travel: a vehicle from the west (driving east) in lane 0 of a one-lane road runs along
//! `y = -w/2`, one from the south (driving north) along `x = +w/2`.
//!
//! Inside the box, [`crossroad_route`] joins the in-lane and out-lane centrelines (same lane
//! index) with a quarter circle centred on a corner of the box: radius `h - a` for a right turn
//! and `h + a` for a left turn, `a` the lane's offset from the axis. SUMO's internal lanes are
//! smooth curves close to these; in the SUMO loop the route polyline comes from SUMO's lane
//! shapes instead, and the rest of the core accepts any [`RoutePolyline`].

use super::settings::{Approach, CrossroadGeometry, Turn};
use super::units::{Meters, Point2, Radians};

/// Why a route polyline could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// Fewer than two distinct points.
    #[error("route polyline needs at least two distinct points (got {0})")]
    TooFewPoints(usize),
    /// A coordinate is NaN or infinite.
    #[error("route polyline point {0} is not finite")]
    NonFinite(usize),
    /// The lane index does not exist on this crossroad.
    #[error("lane {lane} does not exist (lanes_per_direction = {lanes})")]
    NoSuchLane {
        /// The requested lane.
        lane: u32,
        /// Lanes per direction of the geometry.
        lanes: u32,
    },
}

/// A vehicle's route as a polyline of world points, with cumulative arc length. Distances
/// "along the route" (`along`) are measured from its first point.
#[derive(Debug, Clone, PartialEq)]
pub struct RoutePolyline {
    points: Vec<Point2>,
    /// Cumulative arc length at each point, metres; `cum[0] = 0`.
    cum: Vec<f64>,
    /// A speed limit on one stretch of the route (the junction: SUMO's internal lane speed).
    speed_limit: Option<SpeedLimit>,
}

/// A speed limit on a stretch of a route, as the vehicle's *front* bumper sees it (SUMO applies
/// the limit of the lane the front is on).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedLimit {
    /// Where the stretch begins, along the route, metres.
    pub from: Meters,
    /// Where it ends, metres.
    pub to: Meters,
    /// The limit, metres per second.
    pub speed: f64,
}

impl RoutePolyline {
    /// A polyline from world points. Consecutive duplicates are dropped; at least two distinct
    /// finite points are required.
    pub fn new(points: Vec<Point2>) -> Result<RoutePolyline, GeometryError> {
        let mut pts: Vec<Point2> = Vec::with_capacity(points.len());
        for (i, p) in points.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(GeometryError::NonFinite(i));
            }
            if pts.last().is_none_or(|q| q.dist(*p).0 > 1e-12) {
                pts.push(*p);
            }
        }
        if pts.len() < 2 {
            return Err(GeometryError::TooFewPoints(pts.len()));
        }
        let mut cum = Vec::with_capacity(pts.len());
        let mut acc = 0.0;
        cum.push(0.0);
        for w in pts.windows(2) {
            acc += w[0].dist(w[1]).0;
            cum.push(acc);
        }
        Ok(RoutePolyline { points: pts, cum, speed_limit: None })
    }

    /// The same route with a speed limit on `[from, to]` (front-bumper distances along it).
    pub fn with_speed_limit(mut self, limit: SpeedLimit) -> RoutePolyline {
        self.speed_limit = Some(limit);
        self
    }

    /// Its speed limit, if it has one.
    pub fn speed_limit(&self) -> Option<SpeedLimit> { self.speed_limit }

    /// The vertices.
    pub fn points(&self) -> &[Point2] { &self.points }

    /// Cumulative arc length at each vertex.
    pub fn vertex_along(&self, i: usize) -> Meters { Meters(self.cum[i]) }

    /// Total length.
    pub fn length(&self) -> Meters { Meters(*self.cum.last().unwrap_or(&0.0)) }

    /// Index of the segment containing arc length `s` (clamped to the polyline).
    fn segment_at(&self, s: f64) -> usize {
        let k = self.cum.partition_point(|&c| c <= s);
        k.saturating_sub(1).min(self.points.len() - 2)
    }

    /// The point at arc length `along` (clamped to `[0, length]`).
    pub fn point_at(&self, along: Meters) -> Point2 {
        let s = along.0.clamp(0.0, self.length().0);
        let i = self.segment_at(s);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let len = self.cum[i + 1] - self.cum[i];
        let f = if len > 0.0 { ((s - self.cum[i]) / len).clamp(0.0, 1.0) } else { 0.0 };
        Point2::new(a.x.0 + f * (b.x.0 - a.x.0), a.y.0 + f * (b.y.0 - a.y.0))
    }

    /// The direction of travel at arc length `along` (angle from the x axis).
    pub fn heading_at(&self, along: Meters) -> Radians {
        let s = along.0.clamp(0.0, self.length().0);
        let i = self.segment_at(s);
        let (a, b) = (self.points[i], self.points[i + 1]);
        Radians((b.y.0 - a.y.0).atan2(b.x.0 - a.x.0))
    }

    /// Arc length of the point of the polyline closest to `p` (first one on ties).
    pub fn project(&self, p: Point2) -> Meters {
        let mut best = (f64::INFINITY, 0.0);
        for (i, w) in self.points.windows(2).enumerate() {
            let (ax, ay) = (w[0].x.0, w[0].y.0);
            let (dx, dy) = (w[1].x.0 - ax, w[1].y.0 - ay);
            let l2 = dx * dx + dy * dy;
            let f = if l2 > 0.0 { (((p.x.0 - ax) * dx + (p.y.0 - ay) * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
            let (qx, qy) = (ax + f * dx, ay + f * dy);
            let d2 = (p.x.0 - qx).powi(2) + (p.y.0 - qy).powi(2);
            if d2 < best.0 {
                best = (d2, self.cum[i] + f * (self.cum[i + 1] - self.cum[i]));
            }
        }
        Meters(best.1)
    }
}

/// Distance of lane `lane`'s centreline from the road axis (see the module doc).
pub fn lane_offset(geom: &CrossroadGeometry, lane: u32) -> Meters {
    geom.half_box() - geom.lane_width_m * (lane as f64 + 0.5)
}

/// Arc length, along a route from [`crossroad_route`], at which the route enters the junction box.
pub fn box_entry_along(geom: &CrossroadGeometry) -> Meters { geom.arm_length_m }

/// Rotate a point of the canonical frame (vehicle from the west, driving east) into the frame of
/// `approach`.
fn rotate(approach: Approach, x: f64, y: f64) -> Point2 {
    match approach {
        Approach::West => Point2::new(x, y),
        Approach::South => Point2::new(-y, x),
        Approach::East => Point2::new(-x, -y),
        Approach::North => Point2::new(y, -x),
    }
}

/// The analytic centreline of a route through the crossroad: from the outer end of the
/// `approach` arm, in lane `lane`, through the box (straight, or a quarter circle for a turn) to
/// the outer end of the exit arm, in the lane with the same index. The arcs are sampled finely
/// (chord ≤ lane width / 8, at least 16 segments per quarter circle).
pub fn crossroad_route(
    geom: &CrossroadGeometry,
    approach: Approach,
    turn: Turn,
    lane: u32,
) -> Result<RoutePolyline, GeometryError> {
    if lane >= geom.lanes_per_direction {
        return Err(GeometryError::NoSuchLane { lane, lanes: geom.lanes_per_direction });
    }
    let h = geom.half_box().0;
    let a = lane_offset(geom, lane).0;
    let far = h + geom.arm_length_m.0;
    let w = geom.lane_width_m.0;
    // Canonical frame: driving east along y = -a.
    let mut pts: Vec<(f64, f64)> = vec![(-far, -a), (-h, -a)];
    let arc = |cx: f64, cy: f64, r: f64, th0: f64, th1: f64, pts: &mut Vec<(f64, f64)>| {
        let len = r * (th1 - th0).abs();
        let n = ((len / (w / 8.0)).ceil() as usize).max(16);
        for k in 1..=n {
            let th = th0 + (th1 - th0) * k as f64 / n as f64;
            pts.push((cx + r * th.cos(), cy + r * th.sin()));
        }
    };
    match turn {
        Turn::Straight => {
            pts.push((h, -a));
            pts.push((far, -a));
        }
        Turn::Right => {
            // Centre (-h, -h): from angle +90° (the entry point) down to 0° (exit, x = -a).
            arc(-h, -h, h - a, std::f64::consts::FRAC_PI_2, 0.0, &mut pts);
            pts.push((-a, -far));
        }
        Turn::Left => {
            // Centre (-h, +h): from angle -90° up to 0° (exit, x = +a, driving north).
            arc(-h, h, h + a, -std::f64::consts::FRAC_PI_2, 0.0, &mut pts);
            pts.push((a, far));
        }
    }
    RoutePolyline::new(pts.into_iter().map(|(x, y)| rotate(approach, x, y)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Point2, x: f64, y: f64) -> bool { (a.x.0 - x).abs() < 1e-9 && (a.y.0 - y).abs() < 1e-9 }

    #[test]
    fn lane_centrelines_match_the_convention() {
        let g = CrossroadGeometry::default();
        let w = g.lane_width_m.0;
        let r = crossroad_route(&g, Approach::West, Turn::Straight, 0).unwrap();
        assert!(close(r.point_at(Meters(1.0)), -(w + 3.0) + 1.0, -w / 2.0));
        let r = crossroad_route(&g, Approach::South, Turn::Straight, 0).unwrap();
        assert!(close(r.points()[0], w / 2.0, -(w + 3.0)));
        let r = crossroad_route(&g, Approach::North, Turn::Straight, 0).unwrap();
        assert!(close(r.points()[0], -w / 2.0, w + 3.0));
        let r = crossroad_route(&g, Approach::East, Turn::Straight, 0).unwrap();
        assert!(close(r.points()[0], w + 3.0, w / 2.0));
    }

    #[test]
    fn turns_end_on_the_exit_lane() {
        let g = CrossroadGeometry { lanes_per_direction: 2, ..Default::default() };
        let w = g.lane_width_m.0;
        let far = 2.0 * w + 3.0;
        // West, right turn -> southbound lane 0 at x = -(2w - w/2).
        let r = crossroad_route(&g, Approach::West, Turn::Right, 0).unwrap();
        assert!(close(*r.points().last().unwrap(), -1.5 * w, -far));
        let r = crossroad_route(&g, Approach::West, Turn::Left, 1).unwrap();
        assert!(close(*r.points().last().unwrap(), 0.5 * w, far));
        // Lengths: arms plus quarter circle.
        let r = crossroad_route(&g, Approach::North, Turn::Left, 0).unwrap();
        let expect = 2.0 * 3.0 + std::f64::consts::FRAC_PI_2 * (2.0 * w + 1.5 * w);
        assert!((r.length().0 - expect).abs() < 1e-3, "{} vs {expect}", r.length().0);
    }

    #[test]
    fn project_inverts_point_at() {
        let g = CrossroadGeometry::default();
        let r = crossroad_route(&g, Approach::East, Turn::Left, 0).unwrap();
        for k in 0..50 {
            let s = r.length().0 * k as f64 / 49.0;
            let p = r.point_at(Meters(s));
            assert!((r.project(p).0 - s).abs() < 1e-6);
        }
        assert!(RoutePolyline::new(vec![Point2::new(0.0, 0.0), Point2::new(0.0, 0.0)]).is_err());
    }
}
