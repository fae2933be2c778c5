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
//! # Raster
//! [`BodyRaster`] cuts the route into pieces of `ds = cell / 40` of the centre's along-route
//! distance, aligned on the route's start (the same pieces in every cycle), and stores per piece
//! the cells overlapped by the body rectangle centred on it, rotated with the route's heading
//! there and stretched by `ds` (separating-axis test against each candidate cell; touching is not
//! overlapping): the body anywhere in the piece is inside. A sweep `[lo, hi]` is the union over the
//! pieces it meets, so a sub-range never has a cell the whole range has not (the previous cycle's
//! motion followed on stays inside the cells checked then). The body is shortened by `cell / 16`
//! at each end (more than `ds`): a car exactly one cell long standing at a cell middle covers that
//! cell only.
//! A bumper within that tolerance of a neighbour cell (1.9 cm at lab scale, 31 cm at road scale)
//! cannot touch a vehicle crossing that cell: a crossing body has a lateral clearance of
//! (cell − width) / 2 in its cell (7.5 cm and 1.6 m), well above it. Vehicles on the same lane
//! are kept apart by SUMO's car following as well.

use super::corridor::GridFrame;
use super::geometry::RoutePolyline;
use super::ids::Cell;
use super::motion::AlongMotion;
use super::units::Meters;

/// Raster pieces per cell of travel (their length must stay below the end tolerance).
pub const PIECES_PER_CELL: f64 = 40.0;
/// Shortening of the body at each end, in cells (module doc).
pub const END_TOLERANCE_CELLS: f64 = 1.0 / 16.0;

/// The cells a vehicle's body covers, per piece of its route: pieces `[i·ds, (i+1)·ds]` of the
/// centre's along-route distance, aligned on the route's start so that they are the same in every
/// cycle (module doc). Rebuilt per vehicle and cycle over the range its options can reach.
#[derive(Debug, Clone, Default)]
pub struct BodyRaster {
    ds: f64,
    first: i64,
    /// Per piece, its run: consecutive pieces overlapping the same cells share one run.
    run: Vec<u32>,
    /// `start[r]..start[r + 1]` index `cells`: the cells of run `r`.
    start: Vec<u32>,
    cells: Vec<Cell>,
}

impl BodyRaster {
    /// The raster of a body `length × width` along `route` for centres in `[s_from, s_to]`.
    pub fn build(route: &RoutePolyline, s_from: f64, s_to: f64, length: f64, width: f64, frame: &GridFrame) -> BodyRaster {
        let mut r = BodyRaster::default();
        r.rebuild(route, s_from, s_to, length, width, frame);
        r
    }

    /// [`BodyRaster::build`] in place, reusing the storage.
    pub fn rebuild(&mut self, route: &RoutePolyline, s_from: f64, s_to: f64, length: f64, width: f64, frame: &GridFrame) {
        let cell = frame.cell_size().0;
        self.ds = cell / PIECES_PER_CELL;
        self.first = (s_from / self.ds).floor() as i64;
        let last = ((s_to.max(s_from) / self.ds).ceil() as i64).max(self.first + 1).min(self.first + 2_000_000);
        self.run.clear();
        self.start.clear();
        self.cells.clear();
        self.start.push(0);
        let half_len = 0.5 * ((length - 2.0 * END_TOLERANCE_CELLS * cell).max(1e-6) + self.ds);
        let half_w = 0.5 * width;
        for i in self.first..last {
            let m = (i as f64 + 0.5) * self.ds;
            let c = route.point_at(Meters(m));
            let h = route.heading_at(Meters(m)).0;
            let at = self.cells.len();
            rect_cells(c.x.0, c.y.0, h, half_len, half_w, frame, &mut self.cells);
            // The same cells as the piece before (in `rect_cells`' fixed order): one run.
            let runs = self.start.len() - 1;
            if runs > 0 && self.cells[self.start[runs - 1] as usize..at] == self.cells[at..] {
                self.cells.truncate(at);
                self.run.push(runs as u32 - 1);
            } else {
                self.start.push(self.cells.len() as u32);
                self.run.push(runs as u32);
            }
        }
    }

    /// Number of pieces.
    pub fn len(&self) -> usize { self.run.len() }

    /// Whether there is no piece.
    pub fn is_empty(&self) -> bool { self.len() == 0 }

    /// Append to `out` the cells the body overlaps while its centre sweeps `[lo, hi]` (sorted,
    /// unique): the union over the pieces the range meets (a point: the piece containing it).
    /// Monotone: a sub-range never gives a cell its range does not.
    pub fn cells_between(&self, lo: f64, hi: f64, out: &mut Vec<Cell>) {
        if self.is_empty() {
            return;
        }
        let from = out.len();
        let n = self.len() as i64;
        let i0 = ((lo / self.ds).floor() as i64 - self.first).clamp(0, n - 1);
        let i1 = (((hi.max(lo) / self.ds).ceil() as i64 - 1 - self.first).clamp(0, n - 1)).max(i0);
        // Neighbouring pieces cover nearly the same cells (one run while they cover the same):
        // keep the few distinct ones as they come (a linear check over a handful), then sort
        // those, instead of sorting every piece's cells.
        for r in self.run[i0 as usize]..=self.run[i1 as usize] {
            let r = r as usize;
            for &c in &self.cells[self.start[r] as usize..self.start[r + 1] as usize] {
                if !out[from..].contains(&c) {
                    out.push(c);
                }
            }
        }
        out[from..].sort_unstable();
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
    pub fn push_motion(&mut self, m: &AlongMotion, raster: &BodyRaster) {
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
        let r = BodyRaster::build(&route, 0.0, 3.0, 0.3, 0.15, &frame);
        let mut out = Vec::new();
        r.cells_between(0.45, 0.45, &mut out);
        assert_eq!(out, vec![Cell::new(1, 0)]);
    }

    #[test]
    fn moving_between_two_middles_covers_both_cells_only() {
        let (route, frame) = (east(), frame());
        let r = BodyRaster::build(&route, 0.0, 3.0, 0.3, 0.15, &frame);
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
        let r = BodyRaster::build(&route, 0.0, 3.0, 0.3, 0.15, &frame);
        let mut out = Vec::new();
        // Centre at (0.45, 0.45), the middle of cell (1, 1), heading 45°.
        r.cells_between(0.45 * 2f64.sqrt(), 0.45 * 2f64.sqrt(), &mut out);
        assert!(out.contains(&Cell::new(1, 1)));
        assert!(out.len() > 1, "a rotated body is not inside one cell: {out:?}");
    }

    #[test]
    fn footprints_rows_and_overlap() {
        let (route, frame) = (east(), frame());
        let r = BodyRaster::build(&route, 0.0, 3.0, 0.3, 0.15, &frame);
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
