//! Body occupancy: which grid cells a vehicle's body covers while it drives a motion (beyond the
//! paper; the planner's `motion = "body"`).
//!
//! The paper's IM reasons about one grid point per vehicle and step; a car as long as a cell
//! covers two cells while it moves between two cell middles, and on a turn its rotated body
//! reaches into cells off its path. Here the IM reasons about *footprints*: for grid step `t ≥ 1`,
//! the set of cells the body (length × width, rotated with the route's heading) touches while
//! the centre sweeps the motion's along-route range over `[t_{t-1}, t_t]`
//! ([`crate::core::motion::AlongMotion::step_range`]); for `t = 0`, the cells it covers now.
//!
//! # Sweep
//! [`BodySweep::cells_between`] cuts the centre's range into sub-segments of at most
//! `ds = cell / 10` and unites, per sub-segment, the cells overlapped by the body rectangle
//! centred on it, rotated with the route's heading there and stretched by the sub-segment's length
//! (separating-axis test against each candidate cell; touching is not overlapping). On straight
//! segments this is exactly the swept body; on the polyline's bends the heading changes little
//! over `ds`. The body is shortened by `cell / 25` at each end — so that a car exactly one cell
//! long standing at a cell middle covers that cell only, and a car standing still covers at every
//! later step exactly what it covers now.
//! Bodies of crossing vehicles have lateral clearance in their cells (cell − width), far above
//! that tolerance.

use super::corridor::GridFrame;
use super::geometry::RoutePolyline;
use super::ids::Cell;
use super::motion::AlongMotion;
use super::units::Meters;

/// Sub-segments of a sweep per cell of travel.
pub const SWEEP_PER_CELL: f64 = 10.0;
/// Shortening of the body at each end, in cells (module doc).
pub const END_TOLERANCE_CELLS: f64 = 1.0 / 25.0;

/// The body sweep of one vehicle: its route, body size and the grid (module doc).
#[derive(Debug, Clone)]
pub struct BodySweep<'a> {
    route: &'a RoutePolyline,
    half_len: f64,
    half_w: f64,
    ds: f64,
    frame: &'a GridFrame,
}

impl<'a> BodySweep<'a> {
    /// The sweep of a body `length × width` along `route` on `frame`'s cells.
    pub fn new(route: &'a RoutePolyline, length: f64, width: f64, frame: &'a GridFrame) -> BodySweep<'a> {
        let cell = frame.cell_size().0;
        BodySweep {
            route,
            half_len: 0.5 * (length - 2.0 * END_TOLERANCE_CELLS * cell).max(1e-6),
            half_w: 0.5 * width,
            ds: cell / SWEEP_PER_CELL,
            frame,
        }
    }

    /// Append to `out` the cells the body overlaps while its centre sweeps `[lo, hi]` along the
    /// route (sorted, unique): the union of one rectangle per sub-segment of at most `ds`,
    /// centred on the sub-segment and stretched by its length (exact on straight segments).
    pub fn cells_between(&self, lo: f64, hi: f64, out: &mut Vec<Cell>) {
        let from = out.len();
        let hi = hi.max(lo);
        let n = (((hi - lo) / self.ds).ceil() as usize).clamp(1, 100_000);
        let d = (hi - lo) / n as f64;
        for i in 0..n {
            let m = lo + d * (i as f64 + 0.5);
            let c = self.route.point_at(Meters(m));
            let h = self.route.heading_at(Meters(m)).0;
            rect_cells(c.x.0, c.y.0, h, self.half_len + 0.5 * d, self.half_w, self.frame, out);
        }
        out[from..].sort_unstable();
        let mut w = from;
        for r in from..out.len() {
            if w == from || out[w - 1] != out[r] {
                out[w] = out[r];
                w += 1;
            }
        }
        out.truncate(w);
    }
}

/// Push the cells an oriented rectangle overlaps (open overlap: touching is not overlapping).
fn rect_cells(cx: f64, cy: f64, heading: f64, half_len: f64, half_w: f64, frame: &GridFrame, out: &mut Vec<Cell>) {
    let (c, s) = (heading.cos(), heading.sin());
    let ex = (half_len * c).abs() + (half_w * s).abs();
    let ey = (half_len * s).abs() + (half_w * c).abs();
    let cell = frame.cell_size().0;
    let o = frame.origin();
    let eps = 1e-9 * cell.max(1.0);
    let ix0 = ((cx - ex - o.x.0) / cell + eps).floor() as i32;
    let ix1 = ((cx + ex - o.x.0) / cell - eps).floor() as i32;
    let iy0 = ((cy - ey - o.y.0) / cell + eps).floor() as i32;
    let iy1 = ((cy + ey - o.y.0) / cell - eps).floor() as i32;
    for ix in ix0..=ix1 {
        for iy in iy0..=iy1 {
            // Separating axis along the rectangle's own axes (the cell's axes are covered by the
            // bounding-box range above).
            let qx = o.x.0 + (ix as f64 + 0.5) * cell - cx;
            let qy = o.y.0 + (iy as f64 + 0.5) * cell - cy;
            let hc = 0.5 * cell;
            let along = (qx * c + qy * s).abs();
            let across = (-qx * s + qy * c).abs();
            let r_along = hc * (c.abs() + s.abs());
            if along >= half_len + r_along - eps || across >= half_w + r_along - eps {
                continue;
            }
            out.push(Cell::new(ix, iy));
        }
    }
}

/// The footprints of a vehicle's options (library trajectories and its fallback): per option and
/// grid step `t` (0 = now), the cells its body covers (module doc). Compressed rows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Footprints {
    horizon: usize,
    start: Vec<u32>,
    cells: Vec<Cell>,
}

impl Footprints {
    /// Empty, for `horizon` grid points per option.
    pub fn clear(&mut self, horizon: usize) {
        self.horizon = horizon;
        self.start.clear();
        self.start.push(0);
        self.cells.clear();
    }

    /// Append the footprint rows of one option driving `m` (its steps are `horizon - 1`).
    pub fn push_motion(&mut self, m: &AlongMotion, raster: &BodySweep<'_>) {
        let s_now = m.s[0];
        raster.cells_between(s_now, s_now, &mut self.cells);
        self.start.push(self.cells.len() as u32);
        for k in 0..self.horizon.saturating_sub(1) {
            let (lo, hi) = m.step_range(k);
            raster.cells_between(lo, hi, &mut self.cells);
            self.start.push(self.cells.len() as u32);
        }
    }

    /// Grid points per option.
    pub fn horizon(&self) -> usize { self.horizon }

    /// Number of options.
    pub fn options(&self) -> usize { (self.start.len().saturating_sub(1)).checked_div(self.horizon).unwrap_or(0) }

    /// The cells of option `k` at grid step `t`.
    pub fn get(&self, k: usize, t: usize) -> &[Cell] {
        let r = k * self.horizon + t;
        &self.cells[self.start[r] as usize..self.start[r + 1] as usize]
    }
}

/// Whether two sorted cell lists share a cell.
pub fn share_a_cell(a: &[Cell], b: &[Cell]) -> Option<Cell> {
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => return Some(a[i]),
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::units::Point2;

    fn frame() -> GridFrame { GridFrame::new(Point2::new(0.0, 0.0), Meters(0.3)).unwrap() }

    fn east() -> RoutePolyline { RoutePolyline::new(vec![Point2::new(0.0, 0.15), Point2::new(3.0, 0.15)]).unwrap() }

    #[test]
    fn a_car_one_cell_long_at_a_middle_covers_one_cell() {
        let (route, frame) = (east(), frame());
        let r = BodySweep::new(&route, 0.3, 0.15, &frame);
        let mut out = Vec::new();
        r.cells_between(0.45, 0.45, &mut out);
        assert_eq!(out, vec![Cell::new(1, 0)]);
    }

    #[test]
    fn moving_between_two_middles_covers_both_cells_only() {
        let (route, frame) = (east(), frame());
        let r = BodySweep::new(&route, 0.3, 0.15, &frame);
        let mut out = Vec::new();
        r.cells_between(0.45, 0.75, &mut out);
        assert_eq!(out, vec![Cell::new(1, 0), Cell::new(2, 0)]);
        out.clear();
        r.cells_between(0.46, 0.5, &mut out);
        assert_eq!(out, vec![Cell::new(1, 0), Cell::new(2, 0)]);
    }

    #[test]
    fn a_diagonal_body_reaches_off_its_path() {
        let route = RoutePolyline::new(vec![Point2::new(0.0, 0.0), Point2::new(3.0, 3.0)]).unwrap();
        let frame = frame();
        let r = BodySweep::new(&route, 0.3, 0.15, &frame);
        let mut out = Vec::new();
        // Centre at (0.45, 0.45), the middle of cell (1, 1), heading 45°.
        r.cells_between(0.45 * 2f64.sqrt(), 0.45 * 2f64.sqrt(), &mut out);
        assert!(out.contains(&Cell::new(1, 1)));
        assert!(out.len() > 1, "a rotated body is not inside one cell: {out:?}");
    }

    #[test]
    fn footprints_rows_and_overlap() {
        let (route, frame) = (east(), frame());
        let r = BodySweep::new(&route, 0.3, 0.15, &frame);
        let m = AlongMotion { h: 0.3, per_step: 2, checked_steps: 2, s: vec![0.45, 0.6, 0.75, 0.75, 0.75], v: vec![0.5; 5], a: vec![0.0; 5] };
        let mut f = Footprints::default();
        f.clear(3);
        f.push_motion(&m, &r);
        assert_eq!(f.options(), 1);
        assert_eq!(f.get(0, 0), &[Cell::new(1, 0)]);
        assert_eq!(f.get(0, 1), &[Cell::new(1, 0), Cell::new(2, 0)]);
        assert_eq!(f.get(0, 2), &[Cell::new(2, 0)]);
        assert_eq!(share_a_cell(f.get(0, 1), &[Cell::new(2, 0)]), Some(Cell::new(2, 0)));
        assert_eq!(share_a_cell(f.get(0, 0), &[Cell::new(2, 0)]), None);
    }
}
