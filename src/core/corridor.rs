//! Safety corridor (paper Sect. V): axis-aligned rectangles in world metres built from a sampled
//! coarse grid trajectory.
//!
//! The grid trajectory is a sequence of `N + 1` spatial cells `c_0 .. c_N`, one per time step of
//! `step_s` seconds (`c_0` = now). Each time step `[t, t+1]` gets one rectangle:
//!
//! * a **move** step (`c_t != c_{t+1}`): the bounding box of both cells (the paper's rectangle
//!   of two consecutive trajectory points);
//! * a **wait** step (`c_t == c_{t+1}`): the cell itself. While the grid plan says "wait", the
//!   vehicle stays inside the cell it reserved. This is stricter than merging the wait into the
//!   next move's box and keeps the vehicle, at every grid time `t`, inside the intersection of the
//!   two adjacent boxes, which for 4-neighbour moves is exactly the reserved cell `c_t`.
//!
//! Consecutive steps with the same rectangle (repeated waits) are merged into one
//! [`CorridorSegment`] whose duration is `steps × step_s`.
//!
//! The vehicle's real position may lie slightly outside `c_0` (projection onto the grid, lateral
//! offset). The first segment's rectangle is then inflated just enough to contain it (plus a tiny
//! margin) and [`Corridor::start_outside_by`] reports by how much it was outside.

use super::ids::Cell;
use super::units::{Meters, Point2, Seconds};
use serde::{Deserialize, Serialize};

/// Why a corridor could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorridorError {
    /// The grid frame's cell size is not a positive finite number.
    #[error("grid frame: cell size {0} m must be finite and > 0")]
    BadCellSize(f64),
    /// The grid frame's origin is not finite.
    #[error("grid frame: origin is not finite")]
    BadOrigin,
    /// The time step is not a positive finite number.
    #[error("corridor: step {0} s must be finite and > 0")]
    BadStep(f64),
    /// Fewer than two cells (no time step to refine).
    #[error("corridor: the grid trajectory needs at least 2 cells (got {0})")]
    TooShort(usize),
    /// The start position is not finite.
    #[error("corridor: start position is not finite")]
    BadStart,
}

/// Placement of the spatial grid in the world frame: cell `Cell{x, y}` covers
/// `[x0 + x·c, x0 + (x+1)·c] × [y0 + y·c, y0 + (y+1)·c]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GridFrame {
    origin: Point2,
    cell_size: Meters,
}

impl GridFrame {
    /// A frame with lower-left grid corner `origin` and square cells of edge `cell_size`.
    pub fn new(origin: Point2, cell_size: Meters) -> Result<Self, CorridorError> {
        if !(cell_size.0.is_finite() && cell_size.0 > 0.0) {
            return Err(CorridorError::BadCellSize(cell_size.0));
        }
        if !(origin.x.is_finite() && origin.y.is_finite()) {
            return Err(CorridorError::BadOrigin);
        }
        Ok(Self { origin, cell_size })
    }
    /// The frame of the planner's spatial grid (same cell indices and rectangles).
    pub fn of_grid(grid: &super::grid::Grid) -> Self {
        let r = grid.cell_rect(Cell::new(0, 0));
        Self { origin: Point2 { x: r.x0, y: r.y0 }, cell_size: grid.cell_size() }
    }
    /// Lower-left corner of cell (0, 0).
    pub fn origin(&self) -> Point2 { self.origin }
    /// Edge length of a cell.
    pub fn cell_size(&self) -> Meters { self.cell_size }
    /// The rectangle a cell covers.
    pub fn rect(&self, c: Cell) -> Rect {
        let s = self.cell_size.0;
        let x0 = self.origin.x.0 + c.x as f64 * s;
        let y0 = self.origin.y.0 + c.y as f64 * s;
        Rect { x_min: Meters(x0), x_max: Meters(x0 + s), y_min: Meters(y0), y_max: Meters(y0 + s) }
    }
    /// Centre of a cell.
    pub fn centre(&self, c: Cell) -> Point2 { self.rect(c).centre() }
    /// The cell containing a point (cells are half-open on their upper sides). Points far
    /// outside the `i32` range saturate.
    pub fn cell_of(&self, p: Point2) -> Cell {
        let s = self.cell_size.0;
        let fx = ((p.x.0 - self.origin.x.0) / s).floor();
        let fy = ((p.y.0 - self.origin.y.0) / s).floor();
        Cell::new(fx as i32, fy as i32)
    }
}

/// An axis-aligned rectangle in world metres (closed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rect {
    /// West edge.
    pub x_min: Meters,
    /// East edge.
    pub x_max: Meters,
    /// South edge.
    pub y_min: Meters,
    /// North edge.
    pub y_max: Meters,
}

impl Rect {
    /// Smallest rectangle containing both.
    pub fn union(&self, o: &Rect) -> Rect {
        Rect {
            x_min: self.x_min.min(o.x_min),
            x_max: self.x_max.max(o.x_max),
            y_min: self.y_min.min(o.y_min),
            y_max: self.y_max.max(o.y_max),
        }
    }
    /// Whether `p` lies inside, allowing `tol` metres outside.
    pub fn contains(&self, p: Point2, tol: Meters) -> bool {
        let t = tol.0;
        p.x.0 >= self.x_min.0 - t && p.x.0 <= self.x_max.0 + t && p.y.0 >= self.y_min.0 - t && p.y.0 <= self.y_max.0 + t
    }
    /// How far `p` lies outside (0 inside), Chebyshev distance.
    pub fn outside_by(&self, p: Point2) -> Meters {
        let dx = (self.x_min.0 - p.x.0).max(p.x.0 - self.x_max.0).max(0.0);
        let dy = (self.y_min.0 - p.y.0).max(p.y.0 - self.y_max.0).max(0.0);
        Meters(dx.max(dy))
    }
    /// Centre point.
    pub fn centre(&self) -> Point2 {
        Point2::new(0.5 * (self.x_min.0 + self.x_max.0), 0.5 * (self.y_min.0 + self.y_max.0))
    }
    /// Grown to contain `p` with `margin` metres to spare on the sides it had to move.
    pub fn grown_to(&self, p: Point2, margin: Meters) -> Rect {
        let m = margin.0;
        let mut r = *self;
        if p.x.0 - m < r.x_min.0 { r.x_min = Meters(p.x.0 - m) }
        if p.x.0 + m > r.x_max.0 { r.x_max = Meters(p.x.0 + m) }
        if p.y.0 - m < r.y_min.0 { r.y_min = Meters(p.y.0 - m) }
        if p.y.0 + m > r.y_max.0 { r.y_max = Meters(p.y.0 + m) }
        r
    }
}

/// How grid steps that repeat a cell ("wait") become corridor segments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WaitPolicy {
    /// A wait step's rectangle is the cell itself: while the plan waits, the vehicle stays in
    /// the cell it reserved (strict; at every grid time the vehicle is in the intersection of the
    /// adjacent boxes, i.e. its reserved cell for 4-neighbour moves).
    #[default]
    StayInCell,
    /// The paper's reading: one rectangle per pair of consecutive *distinct* cells (their
    /// bounding box), lasting `stays × step` of the first cell; only waiting in the final cell
    /// is a cell-only segment. Looser: during a wait the vehicle may already creep into the
    /// next cell.
    MergeIntoMove,
}

/// What the vehicle does in a corridor segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentKind {
    /// Moves from `from` to the neighbouring `to` (one step, or `stays` steps under
    /// [`WaitPolicy::MergeIntoMove`]).
    Move,
    /// Waits in `from` (= `to`) for `steps` time steps.
    Wait,
}

/// One rectangle of the corridor with the time the vehicle spends in it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CorridorSegment {
    /// The rectangle (world metres). For segment 0 possibly inflated to contain the start.
    pub rect: Rect,
    /// Move or wait.
    pub kind: SegmentKind,
    /// Cell at the segment's start.
    pub from: Cell,
    /// Cell at the segment's end.
    pub to: Cell,
    /// Index of the first grid time step of this segment.
    pub first_step: u32,
    /// Number of grid time steps (≥ 1).
    pub steps: u32,
    /// Start time relative to now, in seconds.
    pub start_time: Seconds,
    /// Duration, `steps × step_s`, in seconds.
    pub duration: Seconds,
}

/// The safety corridor of one vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Corridor {
    /// Segments in time order; they cover `[0, N·step_s]` without gaps.
    pub segments: Vec<CorridorSegment>,
    /// The sampled grid trajectory it was built from (`N + 1` cells).
    pub cells: Vec<Cell>,
    /// Duration of one grid time step, in seconds.
    pub step: Seconds,
    /// Centre of the last cell (the "end point" of the grid trajectory).
    pub end_point: Point2,
    /// How far (Chebyshev, metres) the start position lay outside the first segment's
    /// un-inflated rectangle; 0 when inside.
    pub start_outside_by: Meters,
    /// Rectangle of the current cell `c_0` (where a fallback brakes).
    pub start_cell: Rect,
}

/// Margin kept between an inflated first rectangle and the start point, relative to the cell size.
const START_MARGIN_REL: f64 = 1e-4;

impl Corridor {
    /// Builds the corridor of `cells` (`N + 1` cells, one per grid time step of `step`), with
    /// the vehicle really at `start`, with the default [`WaitPolicy::StayInCell`].
    pub fn build(cells: &[Cell], frame: &GridFrame, step: Seconds, start: Point2) -> Result<Corridor, CorridorError> {
        Self::build_with(cells, frame, step, start, WaitPolicy::default())
    }

    /// Builds the corridor with an explicit [`WaitPolicy`].
    pub fn build_with(cells: &[Cell], frame: &GridFrame, step: Seconds, start: Point2, policy: WaitPolicy) -> Result<Corridor, CorridorError> {
        if !(step.0.is_finite() && step.0 > 0.0) {
            return Err(CorridorError::BadStep(step.0));
        }
        if cells.len() < 2 {
            return Err(CorridorError::TooShort(cells.len()));
        }
        if !(start.x.is_finite() && start.y.is_finite()) {
            return Err(CorridorError::BadStart);
        }
        let mut segments: Vec<CorridorSegment> = Vec::with_capacity(cells.len() - 1);
        match policy {
            WaitPolicy::StayInCell => {
                for (k, w) in cells.windows(2).enumerate() {
                    let (a, b) = (w[0], w[1]);
                    let kind = if a == b { SegmentKind::Wait } else { SegmentKind::Move };
                    let rect = frame.rect(a).union(&frame.rect(b));
                    if let Some(last) = segments.last_mut() {
                        if kind == SegmentKind::Wait && last.kind == SegmentKind::Wait && last.from == a {
                            last.steps += 1;
                            last.duration = step * last.steps as f64;
                            continue;
                        }
                    }
                    segments.push(CorridorSegment { rect, kind, from: a, to: b, first_step: k as u32, steps: 1, start_time: step * k as f64, duration: step });
                }
            }
            WaitPolicy::MergeIntoMove => {
                // runs of equal cells: (cell, first index, stays)
                let mut runs: Vec<(Cell, usize, usize)> = Vec::new();
                for (k, &c) in cells.iter().enumerate() {
                    match runs.last_mut() {
                        Some(r) if r.0 == c => r.2 += 1,
                        _ => runs.push((c, k, 1)),
                    }
                }
                for w in runs.windows(2) {
                    let ((a, k, stays), (b, _, _)) = (w[0], w[1]);
                    segments.push(CorridorSegment {
                        rect: frame.rect(a).union(&frame.rect(b)),
                        kind: SegmentKind::Move,
                        from: a,
                        to: b,
                        first_step: k as u32,
                        steps: stays as u32,
                        start_time: step * k as f64,
                        duration: step * stays as f64,
                    });
                }
                if let Some(&(c, k, stays)) = runs.last() {
                    if stays > 1 {
                        segments.push(CorridorSegment {
                            rect: frame.rect(c),
                            kind: SegmentKind::Wait,
                            from: c,
                            to: c,
                            first_step: k as u32,
                            steps: (stays - 1) as u32,
                            start_time: step * k as f64,
                            duration: step * (stays - 1) as f64,
                        });
                    }
                }
            }
        }
        let first = &mut segments[0];
        let start_outside_by = first.rect.outside_by(start);
        if start_outside_by.0 > 0.0 {
            first.rect = first.rect.grown_to(start, frame.cell_size() * START_MARGIN_REL);
        }
        let end_point = frame.centre(cells[cells.len() - 1]);
        Ok(Corridor { segments, cells: cells.to_vec(), step, end_point, start_outside_by, start_cell: frame.rect(cells[0]) })
    }

    /// Number of grid time steps `N`.
    pub fn num_steps(&self) -> usize { self.cells.len() - 1 }

    /// Total duration `N × step`.
    pub fn duration(&self) -> Seconds { self.step * self.num_steps() as f64 }

    /// The segment that grid time step `k` (interval `[k, k+1]`) belongs to.
    pub fn segment_of_step(&self, k: usize) -> Option<usize> {
        self.segments
            .iter()
            .position(|s| (s.first_step as usize) <= k && k < (s.first_step + s.steps) as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> GridFrame { GridFrame::new(Point2::new(-1.0, -2.0), Meters(0.5)).unwrap() }

    #[test]
    fn rect_of_cell() {
        let r = frame().rect(Cell::new(2, 1));
        assert_eq!((r.x_min.0, r.x_max.0, r.y_min.0, r.y_max.0), (0.0, 0.5, -1.5, -1.0));
        assert_eq!(frame().cell_of(Point2::new(0.25, -1.25)), Cell::new(2, 1));
    }

    #[test]
    fn frame_of_grid_matches_grid_rects() {
        let g = crate::core::grid::Grid::new(
            &crate::core::settings::CrossroadGeometry::default(),
            &crate::core::settings::PlannerSettings::default(),
        )
        .unwrap();
        let f = GridFrame::of_grid(&g);
        for c in [Cell::new(0, 0), Cell::new(3, 7), Cell::new(15, 2)] {
            let (a, b) = (f.rect(c), g.cell_rect(c));
            assert!((a.x_min.0 - b.x0.0).abs() < 1e-12 && (a.x_max.0 - b.x1.0).abs() < 1e-12);
            assert!((a.y_min.0 - b.y0.0).abs() < 1e-12 && (a.y_max.0 - b.y1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn waits_merge_and_moves_box() {
        let cells = [Cell::new(0, 0), Cell::new(0, 0), Cell::new(0, 0), Cell::new(1, 0), Cell::new(1, 1)];
        let c = Corridor::build(&cells, &frame(), Seconds(0.5), frame().centre(cells[0])).unwrap();
        assert_eq!(c.segments.len(), 3);
        assert_eq!(c.segments[0].kind, SegmentKind::Wait);
        assert_eq!(c.segments[0].steps, 2);
        assert_eq!(c.segments[0].duration, Seconds(1.0));
        assert_eq!(c.segments[1].rect, frame().rect(Cell::new(0, 0)).union(&frame().rect(Cell::new(1, 0))));
        assert_eq!(c.segments[2].start_time, Seconds(1.5));
        assert_eq!(c.segment_of_step(1), Some(0));
        assert_eq!(c.segment_of_step(3), Some(2));
        assert_eq!(c.start_outside_by, Meters(0.0));
    }

    #[test]
    fn merge_policy_follows_the_paper() {
        let cells = [Cell::new(0, 0), Cell::new(0, 0), Cell::new(1, 0), Cell::new(2, 0), Cell::new(2, 0), Cell::new(2, 0)];
        let c = Corridor::build_with(&cells, &frame(), Seconds(0.5), frame().centre(cells[0]), WaitPolicy::MergeIntoMove).unwrap();
        assert_eq!(c.segments.len(), 3);
        assert_eq!((c.segments[0].steps, c.segments[0].kind), (2, SegmentKind::Move));
        assert_eq!(c.segments[0].rect, frame().rect(Cell::new(0, 0)).union(&frame().rect(Cell::new(1, 0))));
        assert_eq!((c.segments[1].first_step, c.segments[1].steps), (2, 1));
        assert_eq!((c.segments[2].first_step, c.segments[2].steps, c.segments[2].kind), (3, 2, SegmentKind::Wait));
        assert_eq!(c.segment_of_step(4), Some(2));
        let all_wait = Corridor::build_with(&[Cell::new(1, 1); 4], &frame(), Seconds(0.5), frame().centre(Cell::new(1, 1)), WaitPolicy::MergeIntoMove).unwrap();
        assert_eq!(all_wait.segments.len(), 1);
        assert_eq!(all_wait.segments[0].steps, 3);
    }

    #[test]
    fn start_outside_inflates_first_box() {
        let cells = [Cell::new(0, 0), Cell::new(1, 0)];
        let start = Point2::new(-1.1, -1.8);
        let c = Corridor::build(&cells, &frame(), Seconds(0.5), start).unwrap();
        assert!((c.start_outside_by.0 - 0.1).abs() < 1e-12);
        assert!(c.segments[0].rect.contains(start, Meters(0.0)));
        assert!(c.segments[0].rect.outside_by(start).0 == 0.0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(GridFrame::new(Point2::new(0.0, 0.0), Meters(0.0)).is_err());
        assert!(Corridor::build(&[Cell::new(0, 0)], &frame(), Seconds(0.5), Point2::default()).is_err());
        assert!(Corridor::build(&[Cell::new(0, 0); 2], &frame(), Seconds(-1.0), Point2::default()).is_err());
    }
}
