//! The spatial grid of the junction area (paper Sect. III-A), drivable cells, A* search and a
//! vehicle's grid path with the projection of its along-route distance onto the path index `l`.
//!
//! The grid is square, covers the control zone `[-c, c]²` (`c = control_zone_m`, rounded up to
//! whole cells) and is aligned so that the junction centre (0, 0) lies on cell boundaries:
//! column `i` spans `x ∈ [(i - n)·s, (i - n + 1)·s)` with `n = ceil(c / s)` and `s` the cell size,
//! and the same for rows in y. With cell size = lane width every lane boundary is a cell boundary.
//! A cell is *drivable* if its rectangle overlaps the cross of the roads (`|x| < h` or `|y| < h`,
//! `h` the half box) with positive area.
//!
//! A vehicle's [`GridPath`] is the ordered, 4-connected sequence of drivable cells its route
//! polyline passes through inside the grid ([`Grid::path_along`]): the polyline is sampled every
//! `s/8`, diagonal steps are closed through the corner cell nearest the polyline, and larger gaps
//! (or a stretch through a non-drivable cell) are bridged by A* over drivable cells. Each path
//! cell stores the range of along-route distance for which the route is inside it; bridging
//! cells get an empty range at the transition. That range ([`GridPath::along_range`], used by
//! [`GridPath::project`]) puts each transition halfway between the two samples around it, up to
//! `s/16` off the real cell boundary; [`GridPath::exact_range`] has the transitions located by
//! bisection (to 1e-6 of a cell), for the kinematic filter (`core::feasibility`), which must know
//! how much room is left in a cell. (Projecting with the exact ranges too would change every
//! run's plans near cell boundaries; kept as is.)

use super::geometry::RoutePolyline;
use super::ids::Cell;
use super::settings::{CrossroadGeometry, PlannerSettings};
use super::units::{Meters, Point2};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Largest number of cells per grid axis (guards against a tiny cell size).
pub const MAX_CELLS_PER_AXIS: i32 = 2048;

/// Why a grid or a path could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// The settings give an unusable grid.
    #[error("grid: {0}")]
    BadSettings(String),
    /// The route never enters the grid's drivable area.
    #[error("route does not pass through the grid's drivable cells")]
    RouteOutsideGrid,
    /// Two consecutive cells of the route could not be connected over drivable cells.
    #[error("no drivable connection between cells ({}, {}) and ({}, {})", .0.x, .0.y, .1.x, .1.y)]
    Disconnected(Cell, Cell),
}

/// An axis-aligned world rectangle `[x0, x1] × [y0, y1]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CellRect {
    /// West edge.
    pub x0: Meters,
    /// East edge.
    pub x1: Meters,
    /// South edge.
    pub y0: Meters,
    /// North edge.
    pub y1: Meters,
}

/// The spatial grid of the control zone.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    cell: f64,
    /// Cells from the centre to the edge along each axis (`n`).
    half: i32,
    /// `2n`.
    size: i32,
    drivable: Vec<bool>,
}

impl Grid {
    /// The grid for a crossroad and planner settings (see the module doc).
    pub fn new(geom: &CrossroadGeometry, settings: &PlannerSettings) -> Result<Grid, GridError> {
        let s = settings.cell_size_m.0;
        let c = geom.control_zone_m.0;
        if !(s.is_finite() && s > 0.0) {
            return Err(GridError::BadSettings("cell_size_m must be > 0".into()));
        }
        if !(c.is_finite() && c > 0.0) {
            return Err(GridError::BadSettings("control_zone_m must be > 0".into()));
        }
        let halff = (c / s - 1e-9).ceil().max(1.0);
        if halff > (MAX_CELLS_PER_AXIS / 2) as f64 {
            return Err(GridError::BadSettings(format!(
                "control zone {c} m / cell {s} m gives more than {MAX_CELLS_PER_AXIS} cells per axis"
            )));
        }
        let half = halff as i32;
        let size = 2 * half;
        let h = geom.half_box().0;
        let tol = 1e-9 * s.max(h);
        let mut drivable = vec![false; (size * size) as usize];
        for iy in 0..size {
            for ix in 0..size {
                let (x0, x1) = ((ix - half) as f64 * s, (ix - half + 1) as f64 * s);
                let (y0, y1) = ((iy - half) as f64 * s, (iy - half + 1) as f64 * s);
                let in_ns = x0 < h - tol && x1 > -h + tol;
                let in_ew = y0 < h - tol && y1 > -h + tol;
                drivable[(iy * size + ix) as usize] = in_ns || in_ew;
            }
        }
        Ok(Grid { cell: s, half, size, drivable })
    }

    /// Edge length of a cell.
    pub fn cell_size(&self) -> Meters { Meters(self.cell) }

    /// The lower-left (south-west) corner of cell (0, 0) in the world frame.
    pub fn origin(&self) -> Point2 {
        let o = -(self.half as f64) * self.cell;
        Point2::new(o, o)
    }

    /// Number of cells per axis.
    pub fn cells_per_axis(&self) -> u32 { self.size as u32 }

    /// Whether the cell lies in the grid.
    #[inline]
    pub fn contains(&self, c: Cell) -> bool { c.x >= 0 && c.y >= 0 && c.x < self.size && c.y < self.size }

    /// Whether the cell lies in the grid and overlaps the roads.
    #[inline]
    pub fn is_drivable(&self, c: Cell) -> bool {
        self.contains(c) && self.drivable[(c.y * self.size + c.x) as usize]
    }

    /// All drivable cells, row by row.
    pub fn drivable_cells(&self) -> impl Iterator<Item = Cell> + '_ {
        (0..self.size).flat_map(move |y| (0..self.size).map(move |x| Cell::new(x, y))).filter(|&c| self.is_drivable(c))
    }

    /// The cell containing a world point (points on a boundary belong to the cell east/north of
    /// it), or `None` outside the grid.
    pub fn cell_of(&self, p: Point2) -> Option<Cell> {
        let fx = (p.x.0 / self.cell).floor();
        let fy = (p.y.0 / self.cell).floor();
        if !(fx.is_finite() && fy.is_finite()) {
            return None;
        }
        let lim = (self.half + 1) as f64;
        if fx.abs() > lim || fy.abs() > lim {
            return None;
        }
        let c = Cell::new(fx as i32 + self.half, fy as i32 + self.half);
        self.contains(c).then_some(c)
    }

    /// The world rectangle of a cell.
    pub fn cell_rect(&self, c: Cell) -> CellRect {
        let x0 = (c.x - self.half) as f64 * self.cell;
        let y0 = (c.y - self.half) as f64 * self.cell;
        CellRect { x0: Meters(x0), x1: Meters(x0 + self.cell), y0: Meters(y0), y1: Meters(y0 + self.cell) }
    }

    /// The centre of a cell.
    pub fn cell_center(&self, c: Cell) -> Point2 {
        Point2::new((c.x - self.half) as f64 * self.cell + 0.5 * self.cell, (c.y - self.half) as f64 * self.cell + 0.5 * self.cell)
    }

    fn neighbours(&self, c: Cell) -> impl Iterator<Item = Cell> + '_ {
        [(1, 0), (-1, 0), (0, 1), (0, -1)].into_iter().map(move |(dx, dy)| Cell::new(c.x + dx, c.y + dy)).filter(|&n| self.is_drivable(n))
    }

    /// A* over drivable cells (4-connected, unit step cost) from `start` to the nearest cell
    /// satisfying `is_goal`; `h` is an admissible heuristic (cells to the goal set). Returns the
    /// cells from `start` to the goal, both included. Deterministic (ties broken by insertion
    /// order).
    pub fn astar(&self, start: Cell, is_goal: impl Fn(Cell) -> bool, h: impl Fn(Cell) -> u32) -> Option<Vec<Cell>> {
        if !self.is_drivable(start) {
            return None;
        }
        let n = (self.size * self.size) as usize;
        let idx = |c: Cell| (c.y * self.size + c.x) as usize;
        let mut g = vec![u32::MAX; n];
        let mut parent = vec![u32::MAX; n];
        let mut heap = BinaryHeap::new();
        let mut seq = 0u64;
        g[idx(start)] = 0;
        heap.push(Reverse((h(start), seq, start.x, start.y)));
        while let Some(Reverse((_, _, x, y))) = heap.pop() {
            let c = Cell::new(x, y);
            if is_goal(c) {
                let mut out = vec![c];
                let mut k = idx(c);
                while parent[k] != u32::MAX {
                    k = parent[k] as usize;
                    out.push(Cell::new(k as i32 % self.size, k as i32 / self.size));
                }
                out.reverse();
                return Some(out);
            }
            let gc = g[idx(c)];
            for nb in self.neighbours(c) {
                let k = idx(nb);
                if gc + 1 < g[k] {
                    g[k] = gc + 1;
                    parent[k] = idx(c) as u32;
                    seq += 1;
                    heap.push(Reverse((gc + 1 + h(nb), seq, nb.x, nb.y)));
                }
            }
        }
        None
    }

    /// A* between two cells (Manhattan heuristic).
    pub fn astar_between(&self, a: Cell, b: Cell) -> Option<Vec<Cell>> {
        self.astar(a, |c| c == b, |c| c.manhattan(b))
    }

    /// A* from `start` to the exit cells of a route: the drivable cells of the grid's border that
    /// `route` leaves through (its last cell inside the grid). This is the "path from a vehicle's
    /// cell to its exit" of the paper; the planner itself uses [`Grid::path_along`], which follows
    /// the route exactly.
    pub fn astar_to_exit(&self, start: Cell, route: &RoutePolyline) -> Option<Vec<Cell>> {
        let path = self.path_along(route).ok()?;
        let goal = *path.cells().last()?;
        self.astar_between(start, goal)
    }

    /// The along-route distance in `(a, b]` where the route leaves cell `from` (`None`: the
    /// outside of the drivable grid) — it is in `from` at `a` and not at `b` — by bisection to
    /// 1e-6 of a cell.
    fn crossing(&self, route: &RoutePolyline, from: Option<Cell>, a: f64, b: f64) -> f64 {
        let (mut a, mut b) = (a, b);
        let tol = 1e-6 * self.cell;
        while b - a > tol {
            let m = 0.5 * (a + b);
            let c = self.cell_of(route.point_at(Meters(m))).filter(|&c| self.is_drivable(c));
            if c == from {
                a = m;
            } else {
                b = m;
            }
        }
        b
    }

    /// The grid path of a route polyline (see the module doc).
    pub fn path_along(&self, route: &RoutePolyline) -> Result<GridPath, GridError> {
        let len = route.length().0;
        let ds = self.cell / 8.0;
        let steps = (len / ds).ceil().max(1.0) as usize;
        let mut cells: Vec<Cell> = Vec::new();
        let mut s_in: Vec<f64> = Vec::new();
        let mut s_out: Vec<f64> = Vec::new();
        // The same with exact transitions.
        let mut e_in: Vec<f64> = Vec::new();
        let mut e_out: Vec<f64> = Vec::new();
        let mut prev_s = 0.0;
        let mut inside = false;
        for k in 0..=steps {
            let s = (len * k as f64 / steps as f64).min(len);
            let p = route.point_at(Meters(s));
            let Some(c) = self.cell_of(p).filter(|&c| self.is_drivable(c)) else {
                // Leaving the drivable grid: the last cell's range ends at the transition.
                if let (Some(o), true) = (s_out.last_mut(), inside) {
                    *o = 0.5 * (prev_s + s);
                }
                if let (Some(&last), Some(o), true) = (cells.last(), e_out.last_mut(), inside) {
                    *o = self.crossing(route, Some(last), prev_s, s);
                }
                inside = false;
                prev_s = s;
                continue;
            };
            let inside_before = inside;
            inside = true;
            match cells.last().copied() {
                Some(last) if last == c => {
                    if let Some(o) = s_out.last_mut() {
                        *o = s;
                    }
                    if let Some(o) = e_out.last_mut() {
                        *o = s;
                    }
                }
                Some(last) => {
                    // Loop removal: returning to an earlier cell cuts the loop.
                    if let Some(j) = cells.iter().rposition(|&q| q == c) {
                        cells.truncate(j + 1);
                        s_in.truncate(j + 1);
                        s_out.truncate(j + 1);
                        s_out[j] = s;
                        e_in.truncate(j + 1);
                        e_out.truncate(j + 1);
                        e_out[j] = s;
                        prev_s = s;
                        continue;
                    }
                    let t = 0.5 * (prev_s + s);
                    let te = if inside_before { self.crossing(route, Some(last), prev_s, s) } else { t };
                    if let Some(o) = s_out.last_mut() {
                        *o = o.max(t);
                    }
                    if let Some(o) = e_out.last_mut() {
                        *o = o.max(te);
                    }
                    if last.manhattan(c) > 1 {
                        let bridge = self.bridge(last, c, route.point_at(Meters(t)))?;
                        for b in bridge {
                            cells.push(b);
                            s_in.push(t);
                            s_out.push(t);
                            e_in.push(te);
                            e_out.push(te);
                        }
                    }
                    cells.push(c);
                    s_in.push(t);
                    s_out.push(s);
                    e_in.push(te);
                    e_out.push(s);
                }
                None => {
                    let t = if k == 0 { s } else { 0.5 * (prev_s + s) };
                    let te = if k == 0 { s } else { self.crossing(route, None, prev_s, s) };
                    cells.push(c);
                    s_in.push(t);
                    s_out.push(s);
                    e_in.push(te);
                    e_out.push(s);
                }
            }
            prev_s = s;
        }
        if cells.is_empty() {
            return Err(GridError::RouteOutsideGrid);
        }
        Ok(GridPath { cells, s_in, s_out, e_in, e_out })
    }

    /// Interior cells connecting `a` to `b` (exclusive of both), 4-connected over drivable cells.
    fn bridge(&self, a: Cell, b: Cell, near: Point2) -> Result<Vec<Cell>, GridError> {
        if (a.x - b.x).abs() == 1 && (a.y - b.y).abs() == 1 {
            let c1 = Cell::new(b.x, a.y);
            let c2 = Cell::new(a.x, b.y);
            let d1 = self.cell_center(c1).dist(near).0;
            let d2 = self.cell_center(c2).dist(near).0;
            let order = if d1 <= d2 { [c1, c2] } else { [c2, c1] };
            for c in order {
                if self.is_drivable(c) {
                    return Ok(vec![c]);
                }
            }
        }
        let mut p = self.astar_between(a, b).ok_or(GridError::Disconnected(a, b))?;
        p.pop();
        p.remove(0);
        Ok(p)
    }
}

/// Where an along-route distance falls on a grid path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Projection {
    /// Before the path's first cell (the vehicle has not reached the grid yet).
    Before,
    /// On the path at index `l`.
    At(usize),
    /// Past the path's last cell (the vehicle has left the grid).
    After,
}

/// A vehicle's path through the grid: 4-connected drivable cells with along-route ranges.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GridPath {
    cells: Vec<Cell>,
    s_in: Vec<f64>,
    s_out: Vec<f64>,
    /// Exact transitions (see the module doc).
    e_in: Vec<f64>,
    e_out: Vec<f64>,
}

impl GridPath {
    /// A path from explicit cells and along-route ranges (for tests and adapters that compute
    /// paths themselves). `ranges[i] = (s_in, s_out)` must be non-decreasing; they serve as both
    /// [`GridPath::along_range`] and [`GridPath::exact_range`].
    pub fn from_parts(cells: Vec<Cell>, ranges: Vec<(Meters, Meters)>) -> Option<GridPath> {
        if cells.is_empty() || cells.len() != ranges.len() {
            return None;
        }
        let s_in: Vec<f64> = ranges.iter().map(|r| r.0 .0).collect();
        let s_out: Vec<f64> = ranges.iter().map(|r| r.1 .0).collect();
        let monotone = s_in.windows(2).all(|w| w[0] <= w[1]) && s_in.iter().zip(&s_out).all(|(a, b)| a <= b);
        let (e_in, e_out) = (s_in.clone(), s_out.clone());
        monotone.then_some(GridPath { cells, s_in, s_out, e_in, e_out })
    }

    /// The cells in driving order.
    pub fn cells(&self) -> &[Cell] { &self.cells }

    /// Number of cells.
    pub fn len(&self) -> usize { self.cells.len() }

    /// Whether the path is empty (never for a built path).
    pub fn is_empty(&self) -> bool { self.cells.is_empty() }

    /// Along-route distance range `[in, out]` of cell `i`.
    pub fn along_range(&self, i: usize) -> (Meters, Meters) { (Meters(self.s_in[i]), Meters(self.s_out[i])) }

    /// Along-route distance range `[in, out]` of cell `i` with the transitions at the real cell
    /// boundaries (see the module doc).
    pub fn exact_range(&self, i: usize) -> (Meters, Meters) { (Meters(self.e_in[i]), Meters(self.e_out[i])) }

    /// The along-route middle of cell `i` between its exact transitions ([`GridPath::exact_range`]),
    /// in metres: where the body model's references anchor.
    pub fn middle(&self, i: usize) -> f64 { 0.5 * (self.e_in[i] + self.e_out[i]) }

    /// The first cell middle at or after along-route distance `x` (metres), unless that cell lies in
    /// `avoid` (an inclusive index range, e.g. the junction box) or past the path: where a motion
    /// that cannot stop at its hold point may come to rest instead (`core::motion::track_to_a_middle`).
    pub fn next_middle_outside(&self, x: f64, avoid: Option<(usize, usize)>) -> Option<f64> {
        let jx = match self.project(Meters(x)) {
            Projection::At(jx) if self.middle(jx) >= x => jx,
            Projection::At(jx) => jx + 1,
            _ => return None,
        };
        if avoid.is_some_and(|(b0, b1)| (b0..=b1).contains(&jx)) {
            return None;
        }
        (jx < self.len()).then(|| self.middle(jx))
    }

    /// Index of a cell on the path.
    pub fn index_of(&self, c: Cell) -> Option<usize> { self.cells.iter().position(|&q| q == c) }

    /// Project an along-route distance onto the path: the last cell whose range starts at or
    /// before `along` (bridging cells, with empty ranges, are passed over).
    pub fn project(&self, along: Meters) -> Projection {
        let s = along.0;
        if !s.is_finite() || s < self.s_in[0] {
            return Projection::Before;
        }
        if s > *self.s_out.last().unwrap_or(&f64::INFINITY) {
            return Projection::After;
        }
        let mut k = self.s_in.partition_point(|&a| a <= s).saturating_sub(1);
        // Prefer a cell whose range really contains s (skip empty bridging ranges at a tie).
        while k > 0 && self.s_in[k] == self.s_out[k] && self.s_in[k] == s && self.s_out[k - 1] >= s {
            k -= 1;
        }
        Projection::At(k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::geometry::crossroad_route;
    use crate::core::settings::{Approach, Turn};

    #[test]
    fn grid_aligns_with_centre_and_lanes() {
        let g = Grid::new(&CrossroadGeometry::default(), &PlannerSettings::default()).unwrap();
        assert_eq!(g.cells_per_axis(), 16);
        let c = g.cell_of(Point2::new(0.01, 0.01)).unwrap();
        let r = g.cell_rect(c);
        assert!(r.x0.0.abs() < 1e-12 && r.y0.0.abs() < 1e-12);
        assert!(g.is_drivable(c));
        assert!(!g.is_drivable(g.cell_of(Point2::new(1.0, 1.0)).unwrap()));
        assert!(g.is_drivable(g.cell_of(Point2::new(-2.3, -0.1)).unwrap()));
        assert_eq!(g.drivable_cells().count(), 2 * 16 * 2 - 4);
    }

    #[test]
    fn straight_path_is_one_row() {
        let geom = CrossroadGeometry::default();
        let g = Grid::new(&geom, &PlannerSettings::default()).unwrap();
        let r = crossroad_route(&geom, Approach::West, Turn::Straight, 0).unwrap();
        let p = g.path_along(&r).unwrap();
        assert_eq!(p.len(), 16);
        assert!(p.cells().iter().all(|c| c.y == 7));
        assert_eq!(p.project(Meters(0.0)), Projection::Before);
        assert_eq!(p.project(Meters(0.9 + 0.01)), Projection::At(0));
        assert_eq!(p.project(Meters(0.9 + 0.31)), Projection::At(1));
        assert_eq!(p.project(r.length()), Projection::After);
        // Exact ranges meet at the cell boundaries (x = -2.4 + 0.3 k); the sampled ones are
        // within s/16 of them.
        for k in 1..p.len() {
            let (a, _) = p.exact_range(k);
            assert!((a.0 - (0.9 + 0.3 * k as f64)).abs() < 1e-5, "cell {k} starts at {a}");
            assert!((p.exact_range(k - 1).1 .0 - a.0).abs() < 1e-12);
            assert!((p.along_range(k).0 .0 - a.0).abs() <= 0.3 / 16.0 + 1e-9);
        }
    }
}
