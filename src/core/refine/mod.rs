//! Trajectory refinement (paper Sect. V, eqs. 13–15): a minimum-jerk QP over the safety
//! corridor, posed in the Bernstein (Bézier) basis and solved with Clarabel.
//!
//! # Formulation
//!
//! The horizon of `N` grid steps is split into `N` pieces of one step each (`T = step_s`); piece
//! `k` must stay in the rectangle of the corridor segment containing step `k`. (A merged wait
//! segment of several steps therefore has several pieces in the same rectangle: one long piece
//! would make the Bézier hull too loose to brake inside a cell.) Each piece is a degree-`n`
//! Bézier curve in x and in y, with control points as the QP variables.
//!
//! * **Objective**: the exact integrated squared jerk, `Σ (n(n−1)(n−2))²/T⁵ · pᵀ D3ᵀ G D3 p`
//!   per piece and axis (`G` = Gram matrix of the degree-`n−3` Bernstein basis).
//! * **Equalities**: start position, velocity and acceleration; continuity of derivatives 0–3 at
//!   every joint; the end condition ([`EndCondition`], default: end at the centre of the last
//!   cell with free velocity — the receding horizon replans long before the end).
//! * **Containment**: every control point inside its piece's rectangle; by the convex-hull
//!   property the whole curve is inside.
//! * **Speed**: every velocity control point `n/T·(p_{j+1} − p_j)` (a 2-vector) inside the disc
//!   of radius `max_speed` — a second-order cone, exact for the control points and, by the hull
//!   property, a sound bound for the whole curve: `|v(t)| ≤ max_speed`. x and y couple only here
//!   and in the acceleration cone.
//! * **Acceleration**: every acceleration control point inside the disc of radius
//!   `min(max_accel, max_decel)`; this bounds the whole acceleration vector (tangential and
//!   centripetal), so both the accelerating and the braking limit hold.
//! * **No reversing** (option, default on): in a move segment the velocity component along the
//!   move has the move's sign.
//!
//! The start state is data, not a decision: the control points it fixes (first velocity point,
//! second velocity point `v0 + a0·T/(n−1)`, first acceleration point) are exempt from the speed
//! and acceleration bounds, so a vehicle that is already a little over a limit is not declared
//! infeasible; the bounds hold from there on. The first rectangle is inflated to contain the
//! start position if needed (reported by the corridor).
//!
//! # Solve
//!
//! The QP's equality part depends only on `(N, n, T, end condition)`, so its KKT matrix is
//! factorised once per structure and cached in the [`Refiner`] (with the top-left block of its
//! inverse). Then, in order:
//!
//! 1. **Fast path**: the equality-only optimum is a few scaled columns; if it satisfies every
//!    inequality it is the optimum of the full QP ([`RefineStatus::FastPath`]).
//! 2. **Active set** (`active` module): a Goldfarb–Idnani dual active-set method on the cached
//!    inverse (warm-started at the fast path's solution; Schur complement of the working set,
//!    updated Cholesky factor), with the speed/acceleration discs replaced by inscribed
//!    32-gons (sound, 0.5 % of the limit lost) and joint constraints that continuity makes
//!    identical posed once; it stops only at a KKT point, so its result is optimal for that
//!    polygonal problem ([`RefineStatus::ActiveSet`]), or with an infeasibility certificate
//!    (confirmed with circumscribed polygons if a polygon side took part, so it holds for the
//!    discs). Before it runs on a whole rung, the free-end problems on the first 1, 2, 4
//!    pieces (relaxations of every rung with that piece duration) are tried: the common "too
//!    fast to stay in the reserved cell" infeasibility is certified there cheaply.
//! 3. **Clarabel** on the full QP with exact second-order cones ([`RefineStatus::Optimal`]), only
//!    for rungs the active set gave up on (iteration cap, numerical trouble); its
//!    solver object is cached per structure and only `b` is updated between calls. Clarabel gets
//!    bounds tightened by a relative 1e-6 so its interior-point tolerance cannot push the result
//!    outside; the result is verified against the original bounds (1e-9) before it is accepted.
//!
//! What the chain did is counted in [`Refiner::stats`].
//!
//! If the configured problem fails, a **relaxation ladder** is tried (option `relax`, on by
//! default): free end ([`Relaxation::FreeEnd`]), then pieces stretched to 1.5× and 2× the step
//! ([`Relaxation::TimeStretch`]: same rectangles in the same order, later than the grid plan —
//! typically a start from rest that cannot reach the next cell within one step under the
//! Bézier hull's conservative acceleration bound). The relaxation used is in
//! [`Refinement::relaxed`].
//!
//! If all fail (the active set or Clarabel certifies infeasibility, Clarabel reports trouble,
//! or verification fails), the result
//! is a **fallback**: braking at `max_decel` along the current heading from the real start
//! position and velocity, then standing still ([`RefineStatus::Fallback`], with the reason and
//! whether the stop lies inside the current cell), and the configured problem is returned as
//! Clarabel-format JSON in [`Refinement::dumps`] (loadable with
//! `DefaultSolver::load_from_file`) for the adapter to write to the run folder.

mod active;
pub mod bezier;
pub mod trajectory;

use self::bezier::{elevate, falling, jerk_hessian};
pub use self::trajectory::{BezierPiece, KinState, ProfileError, RefinedTrajectory, ReferencePoint};
pub use self::active::POLYGON_SIDES;
use super::corridor::{Corridor, Rect, SegmentKind};
use super::settings::{InvalidSetting, PlannerSettings, VehicleLimits};
use super::units::{Meters, MetersPerSecond, MetersPerSecond2, Point2, Radians, Seconds};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    SupportedConeT::{NonnegativeConeT, SecondOrderConeT, ZeroConeT},
};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Why refinement could not even start (bad input). Solver failures are not errors: they give a
/// [`RefineStatus::Fallback`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RefineError {
    /// Bézier degree outside 4..=9.
    #[error("refine: bezier_degree {0} must be in 4..=9")]
    BadDegree(u32),
    /// Start state with a non-finite component.
    #[error("refine: start state has a non-finite {0}")]
    BadStart(&'static str),
    /// Invalid vehicle limits.
    #[error("refine: {0}")]
    BadLimits(#[from] InvalidSetting),
    /// More than [`MAX_PIECES`] grid steps.
    #[error("refine: corridor has {0} steps (max {MAX_PIECES})")]
    TooLong(usize),
    /// The corridor's step is not a positive finite number.
    #[error("refine: corridor step {0} s must be finite and > 0")]
    BadStep(f64),
}

/// Longest corridor (grid steps) accepted.
pub const MAX_PIECES: usize = 64;

/// The vehicle's real state at the planning instant (world frame).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartState {
    /// Position.
    pub pos: Point2,
    /// Velocity, east component.
    pub vel_x: MetersPerSecond,
    /// Velocity, north component.
    pub vel_y: MetersPerSecond,
    /// Acceleration, east component.
    pub acc_x: MetersPerSecond2,
    /// Acceleration, north component.
    pub acc_y: MetersPerSecond2,
}

impl StartState {
    /// Standing still at `pos`.
    pub fn at_rest(pos: Point2) -> Self {
        Self { pos, vel_x: MetersPerSecond(0.0), vel_y: MetersPerSecond(0.0), acc_x: MetersPerSecond2(0.0), acc_y: MetersPerSecond2(0.0) }
    }
    /// From speed, heading (counter-clockwise from east, i.e. `atan2(v_y, v_x)`; SUMO's angle is
    /// clockwise from north in degrees: `heading = π/2 − angle·π/180`) and tangential
    /// acceleration.
    pub fn from_speed_heading(pos: Point2, speed: MetersPerSecond, heading: Radians, accel: MetersPerSecond2) -> Self {
        let (s, c) = heading.0.sin_cos();
        Self {
            pos,
            vel_x: MetersPerSecond(speed.0 * c),
            vel_y: MetersPerSecond(speed.0 * s),
            acc_x: MetersPerSecond2(accel.0 * c),
            acc_y: MetersPerSecond2(accel.0 * s),
        }
    }
    /// Speed.
    pub fn speed(&self) -> MetersPerSecond { MetersPerSecond(self.vel_x.0.hypot(self.vel_y.0)) }
    fn check(&self) -> Result<(), RefineError> {
        let f = |v: f64, n| if v.is_finite() { Ok(()) } else { Err(RefineError::BadStart(n)) };
        f(self.pos.x.0, "pos.x")?;
        f(self.pos.y.0, "pos.y")?;
        f(self.vel_x.0, "vel_x")?;
        f(self.vel_y.0, "vel_y")?;
        f(self.acc_x.0, "acc_x")?;
        f(self.acc_y.0, "acc_y")
    }
}

/// What is fixed at the end of the horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndCondition {
    /// Nothing fixed (natural boundary conditions): the vehicle may lag anywhere in the boxes.
    Free,
    /// End position at the centre of the last cell (the grid trajectory's end point); velocity
    /// and acceleration free.
    #[default]
    CellCentre,
    /// At rest (velocity and acceleration 0) at the centre of the last cell.
    RestAtCentre,
}

/// Options of the refinement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineOptions {
    /// End condition of the horizon.
    pub end: EndCondition,
    /// Forbid velocity against the move direction in move segments.
    pub no_reverse: bool,
    /// Try the equality-constrained fast path before anything else.
    pub fast_path: bool,
    /// If the fast path violates a bound, try the active-set solver before Clarabel (only
    /// with `fast_path`).
    pub active_set: bool,
    /// Keep the Clarabel solver between calls and only update `b`.
    pub reuse_solver: bool,
    /// When the configured problem fails, try a free end, then time-stretched pieces
    /// ([`STRETCH_FACTORS`]) before falling back to braking.
    pub relax: bool,
}

impl Default for RefineOptions {
    fn default() -> Self { Self { end: EndCondition::CellCentre, no_reverse: true, fast_path: true, active_set: true, reuse_solver: true, relax: true } }
}

/// Why the QP result was not used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FallbackReason {
    /// Clarabel or the active set certified (Clarabel: or nearly certified) the QP infeasible:
    /// the start state cannot be carried through the corridor within the limits.
    Infeasible {
        /// Clarabel's status, or `ActiveSetInfeasible`.
        status: String,
    },
    /// Clarabel stopped without a solution (iterations, numerical error, no progress).
    SolverFailed {
        /// Clarabel's status.
        status: String,
    },
    /// Clarabel could not be set up.
    SetupFailed {
        /// The error.
        detail: String,
    },
    /// The returned solution violated a constraint beyond tolerance.
    Verification {
        /// Which constraint and by how much.
        detail: String,
    },
}

impl std::fmt::Display for FallbackReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FallbackReason::Infeasible { status } => write!(f, "QP infeasible ({status})"),
            FallbackReason::SolverFailed { status } => write!(f, "QP solver failed ({status})"),
            FallbackReason::SetupFailed { detail } => write!(f, "QP setup failed: {detail}"),
            FallbackReason::Verification { detail } => write!(f, "QP solution failed verification: {detail}"),
        }
    }
}

/// How the trajectory was obtained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum RefineStatus {
    /// Clarabel solved the full QP (verified).
    Optimal {
        /// Interior-point iterations.
        iterations: u32,
    },
    /// The equality-constrained optimum already satisfied every bound (exactly optimal).
    FastPath,
    /// The active-set solver on the cached KKT inverse found the optimum (speed and
    /// acceleration discs as inscribed 32-gons; verified).
    ActiveSet {
        /// Constraints added or dropped.
        iterations: u32,
    },
    /// Braking fallback.
    Fallback {
        /// Why.
        reason: FallbackReason,
        /// Whether the braking stop (and the start) lie inside the current cell.
        stays_in_cell: bool,
    },
}

impl RefineStatus {
    /// Whether this is the fallback.
    pub fn is_fallback(&self) -> bool { matches!(self, RefineStatus::Fallback { .. }) }
}

/// A failed QP, as data: `clarabel_json` is Clarabel's own JSON problem format (`P`, `q`, `A`,
/// `b`, `cones`), readable by `DefaultSolver::load_from_file`, in the local frame (origin at
/// the start position; variables = x control points of all pieces, then y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QpDump {
    /// Why it was dumped.
    pub reason: String,
    /// World position of the local frame's origin.
    pub origin: Point2,
    /// Clarabel problem JSON.
    pub clarabel_json: String,
}

/// How the problem was relaxed after the configured one failed (the trajectory is still inside
/// the corridor and within the limits).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Relaxation {
    /// Solved with [`EndCondition::Free`] instead of the configured end condition.
    FreeEnd,
    /// Solved with a free end and every piece lasting `factor × step_s`: the vehicle follows
    /// the corridor's rectangles in order but later than the grid plan's times (typically a
    /// start from rest that cannot reach the next cell within one step).
    TimeStretch {
        /// Duration factor (> 1).
        factor: f64,
    },
}

/// Time-stretch factors tried, in order, after the free-end relaxation.
pub const STRETCH_FACTORS: [f64; 2] = [1.5, 2.0];

/// Result of refining one vehicle's corridor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refinement {
    /// The corridor it was refined in (rectangles and segment times).
    pub corridor: Corridor,
    /// The trajectory (QP optimum or fallback).
    pub trajectory: RefinedTrajectory,
    /// How it was obtained.
    pub status: RefineStatus,
    /// Integrated squared jerk of `trajectory` over both axes, m²/s⁵ (NaN-free; 0 for the
    /// fallback's piecewise quadratic).
    pub jerk_cost: f64,
    /// Failed problems, for the adapter to write to the run folder: the configured problem's,
    /// when every attempt failed (empty otherwise).
    pub dumps: Vec<QpDump>,
    /// Set when the configured problem failed and a relaxation succeeded.
    pub relaxed: Option<Relaxation>,
}

// ---------------------------------------------------------------------------------------------
// Problem structure (cached per (N, n, T, end))

#[derive(Debug, Clone, Copy, PartialEq)]
struct Key {
    pieces: usize,
    degree: usize,
    step: f64,
    end: EndCondition,
}

/// A sparse row `Σ c·z[col]`.
type Row = Vec<(usize, f64)>;

/// Which data feeds an equality row's right-hand side.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Rhs {
    Zero,
    StartVel,
    StartAcc,
    EndPos,
}

struct Structure {
    key: Key,
    nv: usize,
    eq: Vec<(Row, Rhs)>,
    hess: Vec<f64>,
    /// For each data row (`Rhs != Zero`): the solution of the equality-only QP for a unit rhs.
    fast_cols: Option<Vec<(Rhs, Vec<f64>)>>,
    /// Top-left `nv × nv` block of the KKT inverse (column-major), for the active-set solver.
    m_inv: Option<Vec<f64>>,
    /// Clarabel data (built lazily).
    qp: Option<ClarabelData>,
}

struct ClarabelData {
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    cones: Vec<SupportedConeT<f64>>,
    layout: Layout,
    solver: Option<DefaultSolver<f64>>,
    /// JSON of `P`, `A` and the cones (constant per structure), for [`make_dump`].
    json: Option<[String; 3]>,
}

/// Row layout of the Clarabel constraint matrix.
#[derive(Debug, Clone, Copy)]
struct Layout {
    /// rows of x equalities, then y equalities: 2 m_eq
    m_eq: usize,
    /// position bounds: for axis, var: (upper, lower) → 4 nv rows
    pos0: usize,
    /// velocity boxes: for axis, piece, j<n: (upper, lower) → 4 pieces n rows
    vbox0: usize,
    /// speed cones (3 rows each)
    vsoc0: usize,
    n_vsoc: usize,
    /// accel cones (3 rows each)
    asoc0: usize,
    n_asoc: usize,
    rows: usize,
}

fn is_exempt_vel(piece: usize, j: usize) -> bool { piece == 0 && j <= 1 }
fn is_exempt_acc(piece: usize, j: usize) -> bool { piece == 0 && j == 0 }

impl Structure {
    fn new(key: Key) -> Self {
        let n = key.degree;
        let k1 = n + 1;
        let nv = key.pieces * k1;
        let var = |i: usize, j: usize| i * k1 + j;
        let mut eq: Vec<(Row, Rhs)> = Vec::new();
        eq.push((vec![(var(0, 0), 1.0)], Rhs::Zero));
        eq.push((vec![(var(0, 1), 1.0), (var(0, 0), -1.0)], Rhs::StartVel));
        eq.push((vec![(var(0, 2), 1.0), (var(0, 1), -2.0), (var(0, 0), 1.0)], Rhs::StartAcc));
        for i in 0..key.pieces.saturating_sub(1) {
            for k in 0..=3usize {
                let c = bezier::diff_coeffs(k);
                let mut row: Row = Vec::with_capacity(2 * (k + 1));
                for (l, cl) in c.iter().enumerate() {
                    row.push((var(i, n - k + l), *cl));
                }
                for (l, cl) in c.iter().enumerate() {
                    row.push((var(i + 1, l), -*cl));
                }
                eq.push((row, Rhs::Zero));
            }
        }
        let last = key.pieces - 1;
        match key.end {
            EndCondition::Free => {}
            EndCondition::CellCentre => eq.push((vec![(var(last, n), 1.0)], Rhs::EndPos)),
            EndCondition::RestAtCentre => {
                eq.push((vec![(var(last, n), 1.0)], Rhs::EndPos));
                eq.push((vec![(var(last, n), 1.0), (var(last, n - 1), -1.0)], Rhs::Zero));
                eq.push((vec![(var(last, n), 1.0), (var(last, n - 1), -2.0), (var(last, n - 2), 1.0)], Rhs::Zero));
            }
        }
        let hess = jerk_hessian(n);
        let mut s = Structure { key, nv, eq, hess, fast_cols: None, m_inv: None, qp: None };
        if let Some((cols, m)) = s.factor_kkt() {
            s.fast_cols = Some(cols);
            s.m_inv = Some(m);
        }
        s
    }

    /// Factorises the equality-constrained KKT matrix once and returns the solution columns for
    /// the rows that carry data. `None` if singular.
    #[allow(clippy::type_complexity)]
    fn factor_kkt(&self) -> Option<(Vec<(Rhs, Vec<f64>)>, Vec<f64>)> {
        let n1 = self.key.degree + 1;
        let m = self.eq.len();
        let dim = self.nv + m;
        let mut k = DMatrix::<f64>::zeros(dim, dim);
        for i in 0..self.key.pieces {
            for a in 0..n1 {
                for b in 0..n1 {
                    k[(i * n1 + a, i * n1 + b)] = self.hess[a * n1 + b];
                }
            }
        }
        for (r, (row, _)) in self.eq.iter().enumerate() {
            for &(c, v) in row {
                k[(self.nv + r, c)] += v;
                k[(c, self.nv + r)] += v;
            }
        }
        let lu = k.lu();
        if !lu.is_invertible() {
            return None;
        }
        let mut cols = Vec::new();
        for (r, (_, rhs)) in self.eq.iter().enumerate() {
            if *rhs == Rhs::Zero {
                continue;
            }
            let mut e = DVector::<f64>::zeros(dim);
            e[self.nv + r] = 1.0;
            let z = lu.solve(&e)?;
            if z.iter().any(|v| !v.is_finite()) {
                return None;
            }
            cols.push((*rhs, z.as_slice()[..self.nv].to_vec()));
        }
        let mut m = vec![0.0; self.nv * self.nv];
        for c in 0..self.nv {
            let mut e = DVector::<f64>::zeros(dim);
            e[c] = 1.0;
            let z = lu.solve(&e)?;
            m[c * self.nv..(c + 1) * self.nv].copy_from_slice(&z.as_slice()[..self.nv]);
        }
        if m.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some((cols, m))
    }

    fn build_clarabel(key: Key, nv: usize, eq: &[(Row, Rhs)], hess: &[f64]) -> ClarabelData {
        let n = key.degree;
        let n1 = n + 1;
        let np = key.pieces;
        // P: upper triangle of blockdiag(H) for x and y.
        let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
        for axis in 0..2 {
            for i in 0..np {
                let off = axis * nv + i * n1;
                for a in 0..n1 {
                    for b in a..n1 {
                        pi.push(off + a);
                        pj.push(off + b);
                        pv.push(hess[a * n1 + b]);
                    }
                }
            }
        }
        let p = CscMatrix::new_from_triplets(2 * nv, 2 * nv, pi, pj, pv);
        let (mut ai, mut aj, mut av) = (Vec::new(), Vec::new(), Vec::new());
        let mut row = 0usize;
        let m_eq = eq.len();
        for axis in 0..2 {
            for (r, _) in eq {
                for &(c, v) in r {
                    ai.push(row);
                    aj.push(axis * nv + c);
                    av.push(v);
                }
                row += 1;
            }
        }
        let pos0 = row;
        for axis in 0..2 {
            for c in 0..nv {
                ai.push(row);
                aj.push(axis * nv + c);
                av.push(1.0);
                ai.push(row + 1);
                aj.push(axis * nv + c);
                av.push(-1.0);
                row += 2;
            }
        }
        let vbox0 = row;
        for axis in 0..2 {
            for i in 0..np {
                for j in 0..n {
                    let (c0, c1) = (axis * nv + i * n1 + j, axis * nv + i * n1 + j + 1);
                    for (sgn, rr) in [(1.0, row), (-1.0, row + 1)] {
                        ai.push(rr);
                        aj.push(c1);
                        av.push(sgn);
                        ai.push(rr);
                        aj.push(c0);
                        av.push(-sgn);
                    }
                    row += 2;
                }
            }
        }
        let vsoc0 = row;
        let mut n_vsoc = 0;
        for i in 0..np {
            for j in 0..n {
                if is_exempt_vel(i, j) {
                    continue;
                }
                // row: radius (no A entries); row+1: -Δx; row+2: -Δy
                for axis in 0..2 {
                    let rr = row + 1 + axis;
                    let (c0, c1) = (axis * nv + i * n1 + j, axis * nv + i * n1 + j + 1);
                    ai.push(rr);
                    aj.push(c1);
                    av.push(-1.0);
                    ai.push(rr);
                    aj.push(c0);
                    av.push(1.0);
                }
                row += 3;
                n_vsoc += 1;
            }
        }
        let asoc0 = row;
        let mut n_asoc = 0;
        for i in 0..np {
            for j in 0..n - 1 {
                if is_exempt_acc(i, j) {
                    continue;
                }
                for axis in 0..2 {
                    let rr = row + 1 + axis;
                    let base = axis * nv + i * n1 + j;
                    for (l, cl) in [1.0, -2.0, 1.0].iter().enumerate() {
                        ai.push(rr);
                        aj.push(base + l);
                        av.push(-cl);
                    }
                }
                row += 3;
                n_asoc += 1;
            }
        }
        let a = CscMatrix::new_from_triplets(row, 2 * nv, ai, aj, av);
        let mut cones = vec![ZeroConeT(2 * m_eq), NonnegativeConeT(vsoc0 - pos0)];
        cones.extend(std::iter::repeat_n(SecondOrderConeT(3), n_vsoc + n_asoc));
        let layout = Layout { m_eq, pos0, vbox0, vsoc0, n_vsoc, asoc0, n_asoc, rows: row };
        ClarabelData { p, a, cones, layout, solver: None, json: None }
    }
}

// ---------------------------------------------------------------------------------------------
// Per-call bounds (local frame: origin at the start position, positions in metres, velocity
// bounds as bounds on Δp = v·T/n, acceleration bounds on Δ²p = a·T²/(n(n−1)))

struct Bounds {
    /// per piece: rect in local frame [x_lo, x_hi, y_lo, y_hi]
    rect: Vec<[f64; 4]>,
    /// per piece, per axis: (lo, hi) of Δp (no-reverse and box)
    vbox: Vec<[[f64; 2]; 2]>,
    /// radius for Δp
    v_rad: f64,
    /// radius for Δ²p
    a_rad: f64,
    /// equality data per axis
    start_vel: [f64; 2],
    start_acc: [f64; 2],
    end_pos: [f64; 2],
    /// scale for tolerances (metres)
    scale: f64,
}

fn local_rect(r: &Rect, o: Point2) -> [f64; 4] {
    [r.x_min.0 - o.x.0, r.x_max.0 - o.x.0, r.y_min.0 - o.y.0, r.y_max.0 - o.y.0]
}

/// Verification tolerance, relative to the corridor's scale.
const VERIFY_TOL: f64 = 1e-9;
/// Tolerance of the fast path's bound check (rounding only), relative.
const FAST_TOL: f64 = 1e-10;
/// Verification tolerance of the no-reversing sign bounds, relative to the speed radius.
const SIGN_TOL: f64 = 1e-6;
/// Tightening of bounds handed to Clarabel, relative.
const TIGHTEN: f64 = 1e-6;

/// Counters of what the solve chain did, summed over all calls of a [`Refiner`] since its
/// creation or the last [`Refiner::reset_stats`] (diagnostics and behaviour tests).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RefineStats {
    /// Calls of [`Refiner::refine`] that got to the solvers.
    pub calls: u64,
    /// Problems (ladder rungs) posed to the cheap solvers.
    pub rungs: u64,
    /// Solved by the equality-only fast path.
    pub fast_path: u64,
    /// Solved by the active-set solver.
    pub active_set: u64,
    /// Active-set give-ups: iteration cap.
    pub active_cap: u64,
    /// Active-set give-ups: dependent or singular working set.
    pub active_dependent: u64,
    /// Active-set give-ups: its result failed verification.
    pub active_verify: u64,
    /// Active-set give-ups: the problem is infeasible (certified by the active set).
    pub active_infeasible: u64,
    /// Rungs certified infeasible by a prefix relaxation (counted in `active_infeasible` too).
    pub prefix_infeasible: u64,
    /// Active-set steps (constraints added or dropped), summed.
    pub active_iterations: u64,
    /// Clarabel solves.
    pub clarabel: u64,
    /// KKT factorisations (structure cache misses).
    pub factorisations: u64,
    /// Clarabel solves that were accepted.
    pub clarabel_solved: u64,
    /// Braking fallbacks.
    pub fallback: u64,
}

/// Refines corridors into smooth trajectories; holds cached factorisations and solvers, so keep
/// one per planner (all vehicles can share it).
pub struct Refiner {
    degree: usize,
    options: RefineOptions,
    cache: Vec<Structure>,
    stats: RefineStats,
}

impl std::fmt::Debug for Refiner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Refiner").field("degree", &self.degree).field("options", &self.options).field("cached", &self.cache.len()).finish()
    }
}

/// Cached structures kept at most.
const CACHE_CAP: usize = 24;

/// Active-set iteration cap: base plus per piece.
const ACTIVE_CAP_BASE: usize = 60;
/// See [`ACTIVE_CAP_BASE`].
const ACTIVE_CAP_PER_PIECE: usize = 12;

/// Clarabel-style status text of an infeasibility certified by the active set.
const ACTIVE_SET_INFEASIBLE: &str = "ActiveSetInfeasible";

/// Piece counts of the prefix relaxations tried before the active set on a whole rung.
const PREFIX_PIECES: [usize; 3] = [1, 2, 4];

/// Result of the cheap solvers on one rung.
enum Cheap {
    Solved(Box<Refinement>),
    /// Certified infeasible (for the exact discs).
    Infeasible,
    GaveUp,
}

impl Refiner {
    /// A refiner with `settings.bezier_degree` and `options`.
    pub fn new(settings: &PlannerSettings, options: RefineOptions) -> Result<Self, RefineError> {
        let d = settings.bezier_degree;
        if !(4..=bezier::MAX_DEGREE as u32).contains(&d) {
            return Err(RefineError::BadDegree(d));
        }
        Ok(Self { degree: d as usize, options, cache: Vec::new(), stats: RefineStats::default() })
    }

    /// The options in use.
    pub fn options(&self) -> &RefineOptions { &self.options }

    /// What the solve chain did so far.
    pub fn stats(&self) -> &RefineStats { &self.stats }

    /// Zeroes [`Refiner::stats`].
    pub fn reset_stats(&mut self) { self.stats = RefineStats::default(); }

    /// Changes the options (the caches stay valid).
    pub fn set_options(&mut self, options: RefineOptions) { self.options = options; }

    fn structure(&mut self, key: Key) -> usize {
        if let Some(i) = self.cache.iter().position(|s| s.key == key) {
            return i;
        }
        if self.cache.len() >= CACHE_CAP {
            self.cache.remove(0);
        }
        self.stats.factorisations += 1;
        self.cache.push(Structure::new(key));
        self.cache.len() - 1
    }

    /// Refines `corridor` for a vehicle in `start` with `limits`. Bad input is an error; a QP
    /// that fails gives a braking fallback with [`RefineStatus::Fallback`].
    pub fn refine(&mut self, corridor: &Corridor, start: &StartState, limits: &VehicleLimits) -> Result<Refinement, RefineError> {
        start.check()?;
        limits.validate("limits")?;
        let np = corridor.num_steps();
        if np > MAX_PIECES {
            return Err(RefineError::TooLong(np));
        }
        let step = corridor.step.0;
        if !(step.is_finite() && step > 0.0) {
            return Err(RefineError::BadStep(step));
        }
        let n = self.degree;
        let opts = self.options;
        // the configured problem, then (if allowed) relaxations in order
        let mut ladder: Vec<(EndCondition, f64, Option<Relaxation>)> = vec![(opts.end, 1.0, None)];
        if opts.relax {
            if opts.end != EndCondition::Free {
                ladder.push((EndCondition::Free, 1.0, Some(Relaxation::FreeEnd)));
            }
            for f in STRETCH_FACTORS {
                ladder.push((EndCondition::Free, f, Some(Relaxation::TimeStretch { factor: f })));
            }
        }
        self.stats.calls += 1;
        let rung = |&(end, factor, _): &(EndCondition, f64, Option<Relaxation>)| {
            let t = step * factor;
            (Key { pieces: np, degree: n, step: t, end }, make_bounds(corridor, start, limits, n, t, opts.no_reverse))
        };
        // Pass 1: the cheap solvers (fast path, active set) on every rung; pass 2: Clarabel on
        // every rung the active set did not certify infeasible. A rung that the cheap solvers
        // miss but Clarabel would solve may thus be skipped for a relaxed one — still a valid
        // trajectory, and reported as relaxed — in exchange for not paying Clarabel on the
        // common "start from rest" case.
        let mut certified = vec![false; ladder.len()];
        let mut prefixes: Vec<(f64, bool)> = Vec::new();
        if opts.fast_path {
            for (ri, r) in ladder.iter().enumerate() {
                let (key, bounds) = rung(r);
                match self.cheap(key, corridor, &bounds, start.pos, &mut prefixes) {
                    Cheap::Solved(mut res) => {
                        res.relaxed = r.2;
                        return Ok(*res);
                    }
                    Cheap::Infeasible => certified[ri] = true,
                    Cheap::GaveUp => {}
                }
            }
        }
        let mut first: Option<(FallbackReason, Option<QpDump>)> = None;
        for (ri, r) in ladder.iter().enumerate() {
            if certified[ri] {
                continue;
            }
            let (key, bounds) = rung(r);
            match self.clarabel(key, corridor, &bounds, start.pos) {
                Ok(mut res) => {
                    res.relaxed = r.2;
                    return Ok(res);
                }
                Err(e) => {
                    if first.is_none() {
                        first = Some(e);
                    }
                }
            }
        }
        self.stats.fallback += 1;
        let (reason, dump) = match first {
            Some(f) if !certified[0] => f,
            _ => {
                // the configured problem was certified infeasible by the active set
                let reason = FallbackReason::Infeasible { status: ACTIVE_SET_INFEASIBLE.into() };
                let (key, bounds) = rung(&ladder[0]);
                let dump = self.dump(key, &bounds, start.pos, &reason);
                (reason, Some(dump))
            }
        };
        Ok(fallback(corridor, start, limits, n, reason, dump.into_iter().collect()))
    }

    /// The cheap solvers on the structure `key`: the fast path, then the active set.
    fn cheap(&mut self, key: Key, corridor: &Corridor, bounds: &Bounds, origin: Point2, prefixes: &mut Vec<(f64, bool)>) -> Cheap {
        let opts = self.options;
        self.stats.rungs += 1;
        let si = self.structure(key);
        let st = &self.cache[si];
        // Fast path: equality-constrained optimum.
        let Some(z) = eq_optimum(st, bounds) else { return Cheap::GaveUp };
        if violation(&z, bounds, key, FAST_TOL * bounds.scale, FAST_TOL * bounds.v_rad).is_none() {
            self.stats.fast_path += 1;
            return Cheap::Solved(Box::new(finish(corridor, key, &st.hess, &z, origin, RefineStatus::FastPath)));
        }
        if !opts.active_set {
            return Cheap::GaveUp;
        }
        // Prefix relaxations (once per piece duration): infeasible there → infeasible here.
        let pre = match prefixes.iter().find(|(t, _)| *t == key.step) {
            Some(&(_, p)) => p,
            None => {
                let p = self.prefix_infeasible(key, bounds);
                prefixes.push((key.step, p));
                p
            }
        };
        if pre {
            self.stats.prefix_infeasible += 1;
            self.stats.active_infeasible += 1;
            return Cheap::Infeasible;
        }
        let si = self.structure(key);
        let st = &self.cache[si];
        let stats = &mut self.stats;
        let Some(m) = &st.m_inv else { return Cheap::GaveUp };
        let z0: Vec<f64> = z[0].iter().chain(z[1].iter()).copied().collect();
        let cap = ACTIVE_CAP_BASE + ACTIVE_CAP_PER_PIECE * key.pieces;
        let mut outcome = active::solve(&z0, m, st.nv, bounds, key, active::inscribed(), cap);
        if let active::Outcome::Infeasible { polygon: true, iterations } = outcome {
            stats.active_iterations += iterations as u64;
            // the inscribed polygons are a restriction: confirm with circumscribed ones
            outcome = match active::solve(&z0, m, st.nv, bounds, key, 1.0, cap) {
                o @ active::Outcome::Infeasible { .. } => o,
                _ => active::Outcome::GaveUp(active::GiveUp::InscribedPolygonsOnly),
            };
        }
        match outcome {
            active::Outcome::Optimal(zz, iterations) => {
                stats.active_iterations += iterations as u64;
                let z = [zz[..st.nv].to_vec(), zz[st.nv..].to_vec()];
                // positions and discs strictly (the solver kept a margin), the no-reversing sign
                // bounds (shape, not safety; at 0 they have no margin) like Clarabel's
                let tol = FAST_TOL * bounds.scale;
                if violation(&z, bounds, key, tol, SIGN_TOL * bounds.v_rad).is_none() && eq_violation(&st.eq, &z, bounds, VERIFY_TOL * bounds.scale).is_none() {
                    stats.active_set += 1;
                    return Cheap::Solved(Box::new(finish(corridor, key, &st.hess, &z, origin, RefineStatus::ActiveSet { iterations })));
                }
                stats.active_verify += 1;
                Cheap::GaveUp
            }
            active::Outcome::Infeasible { iterations, .. } => {
                stats.active_iterations += iterations as u64;
                stats.active_infeasible += 1;
                Cheap::Infeasible
            }
            active::Outcome::GaveUp(why) => {
                if why == active::GiveUp::IterationCap {
                    stats.active_cap += 1;
                } else {
                    stats.active_dependent += 1;
                }
                Cheap::GaveUp
            }
        }
    }

    /// Whether the free-end problem on the first `k` pieces ([`PREFIX_PIECES`], fewer than the
    /// corridor's) is certified infeasible by the active set: it is a relaxation of every
    /// rung with the same piece duration (fewer constraints), so they are all infeasible then.
    /// This catches the common "too fast to stay in the reserved cell" case with a few small
    /// problems instead of the whole one.
    fn prefix_infeasible(&mut self, key: Key, bounds: &Bounds) -> bool {
        for k in PREFIX_PIECES {
            if k >= key.pieces {
                break;
            }
            let pkey = Key { pieces: k, end: EndCondition::Free, ..key };
            let si = self.structure(pkey);
            let st = &self.cache[si];
            let (Some(z), Some(m)) = (eq_optimum(st, bounds), &st.m_inv) else { continue };
            if violation(&z, bounds, pkey, FAST_TOL * bounds.scale, FAST_TOL * bounds.v_rad).is_none() {
                continue;
            }
            let z0: Vec<f64> = z[0].iter().chain(z[1].iter()).copied().collect();
            let cap = ACTIVE_CAP_BASE + ACTIVE_CAP_PER_PIECE * k;
            let out = match active::solve(&z0, m, st.nv, bounds, pkey, active::inscribed(), cap) {
                active::Outcome::Infeasible { polygon: true, iterations } => {
                    self.stats.active_iterations += iterations as u64;
                    active::solve(&z0, m, st.nv, bounds, pkey, 1.0, cap)
                }
                o => o,
            };
            match out {
                active::Outcome::Infeasible { iterations, .. } => {
                    self.stats.active_iterations += iterations as u64;
                    return true;
                }
                active::Outcome::Optimal(_, iterations) => self.stats.active_iterations += iterations as u64,
                active::Outcome::GaveUp(_) => {}
            }
        }
        false
    }

    /// The Clarabel data of `key`'s structure (built once), the equality rows, the Hessian and
    /// the number of variables per axis.
    fn clarabel_data(&mut self, key: Key) -> (&mut ClarabelData, &[(Row, Rhs)], &[f64], usize) {
        let si = self.structure(key);
        let Structure { qp, eq, hess, nv, key, .. } = &mut self.cache[si];
        let qp = qp.get_or_insert_with(|| Structure::build_clarabel(*key, *nv, eq, hess));
        (qp, eq, hess, *nv)
    }

    /// The problem `key` with `bounds` as Clarabel JSON.
    fn dump(&mut self, key: Key, bounds: &Bounds, origin: Point2, reason: &FallbackReason) -> QpDump {
        let (qp, eq, _, nv) = self.clarabel_data(key);
        let b = clarabel_b(qp.layout, eq, nv, key, bounds);
        make_dump(qp, &vec![0.0; 2 * nv], &b, origin, reason)
    }

    /// Clarabel on the full QP of the structure `key`. On failure the reason and the dump of the
    /// problem.
    fn clarabel(&mut self, key: Key, corridor: &Corridor, bounds: &Bounds, origin: Point2) -> Result<Refinement, (FallbackReason, Option<QpDump>)> {
        let opts = self.options;
        self.stats.clarabel += 1;
        let (qp, eq, hess, nv) = self.clarabel_data(key);
        let b = clarabel_b(qp.layout, eq, nv, key, bounds);
        let q = vec![0.0; 2 * nv];
        if opts.reuse_solver {
            if let Some(s) = qp.solver.as_mut() {
                if s.update_b(&b).is_err() {
                    qp.solver = None;
                }
            }
        } else {
            qp.solver = None;
        }
        if qp.solver.is_none() {
            match DefaultSolver::new(&qp.p, &q, &qp.a, &b, &qp.cones, clarabel_settings()) {
                Ok(s) => qp.solver = Some(s),
                Err(e) => {
                    let reason = FallbackReason::SetupFailed { detail: e.to_string() };
                    let dump = make_dump(qp, &q, &b, origin, &reason);
                    return Err((reason, Some(dump)));
                }
            }
        }
        let Some(solver) = qp.solver.as_mut() else {
            return Err((FallbackReason::SetupFailed { detail: "no solver".into() }, None));
        };
        solver.solve();
        let status = solver.solution.status;
        let iterations = solver.solution.iterations;
        let reason = match status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let x = &solver.solution.x;
                let z = [x[..nv].to_vec(), x[nv..2 * nv].to_vec()];
                let tol = VERIFY_TOL * bounds.scale;
                match violation(&z, bounds, key, tol, SIGN_TOL * bounds.v_rad).or_else(|| eq_violation(eq, &z, bounds, tol)) {
                    None => {
                        let status = RefineStatus::Optimal { iterations };
                        let res = finish(corridor, key, hess, &z, origin, status);
                        self.stats.clarabel_solved += 1;
                        return Ok(res);
                    }
                    Some(detail) => FallbackReason::Verification { detail: format!("{detail} (Clarabel {status:?})") },
                }
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => FallbackReason::Infeasible { status: format!("{status:?}") },
            other => FallbackReason::SolverFailed { status: format!("{other:?}") },
        };
        let dump = make_dump(qp, &q, &b, origin, &reason);
        Err((reason, Some(dump)))
    }
}

/// The equality-only optimum of `st` for the data in `bounds` (x and y control points).
fn eq_optimum(st: &Structure, bounds: &Bounds) -> Option<[Vec<f64>; 2]> {
    let cols = st.fast_cols.as_ref()?;
    let mut z = [vec![0.0; st.nv], vec![0.0; st.nv]];
    for (rhs, col) in cols {
        for (axis, za) in z.iter_mut().enumerate() {
            let v = rhs_value(*rhs, bounds, axis);
            if v != 0.0 {
                for (zi, ci) in za.iter_mut().zip(col) {
                    *zi += v * ci;
                }
            }
        }
    }
    Some(z)
}

/// The Clarabel settings the refiner solves with (quiet, no presolve, 100 iterations, 1e-10
/// tolerances); re-solving a [`QpDump`] with them reproduces the refiner's verdict.
pub fn clarabel_settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        presolve_enable: false,
        max_iter: 100,
        tol_gap_abs: CLARABEL_TOL,
        tol_gap_rel: CLARABEL_TOL,
        tol_feas: CLARABEL_TOL,
        ..DefaultSettings::default()
    }
}

/// Clarabel's gap and feasibility tolerances.
const CLARABEL_TOL: f64 = 1e-10;

fn make_bounds(corridor: &Corridor, start: &StartState, limits: &VehicleLimits, n: usize, t: f64, no_reverse: bool) -> Bounds {
    let o = start.pos;
    let nf = n as f64;
    let v_rad = limits.max_speed_mps.0 * t / nf;
    let a_lim = limits.max_accel_mps2.0.min(limits.max_decel_mps2.0);
    let a_rad = a_lim * t * t / (nf * (nf - 1.0));
    let np = corridor.num_steps();
    let mut rect = Vec::with_capacity(np);
    let mut vbox = Vec::with_capacity(np);
    let mut scale: f64 = 0.0;
    for k in 0..np {
        let si = corridor.segment_of_step(k).unwrap_or(0);
        let seg = &corridor.segments[si];
        let r = local_rect(&seg.rect, o);
        scale = scale.max(r[1] - r[0]).max(r[3] - r[2]);
        rect.push(r);
        let mut vb = [[-v_rad, v_rad]; 2];
        if no_reverse && seg.kind == SegmentKind::Move {
            let dx = (seg.to.x - seg.from.x).signum();
            let dy = (seg.to.y - seg.from.y).signum();
            for (axis, d) in [dx, dy].into_iter().enumerate() {
                if d > 0 {
                    vb[axis][0] = 0.0;
                } else if d < 0 {
                    vb[axis][1] = 0.0;
                }
            }
        }
        vbox.push(vb);
    }
    let ep = corridor.end_point;
    Bounds {
        rect,
        vbox,
        v_rad,
        a_rad,
        start_vel: [start.vel_x.0 * t / nf, start.vel_y.0 * t / nf],
        start_acc: [start.acc_x.0 * t * t / (nf * (nf - 1.0)), start.acc_y.0 * t * t / (nf * (nf - 1.0))],
        end_pos: [ep.x.0 - o.x.0, ep.y.0 - o.y.0],
        scale: scale.max(1e-3),
    }
}

/// The velocity-box bounds of piece `i`, point `j`, axis `axis`, widened for the exempt
/// (start-determined) points to admit their fixed values.
fn vbox_bounds(b: &Bounds, i: usize, j: usize, axis: usize) -> (f64, f64) {
    let [lo, hi] = b.vbox[i][axis];
    if is_exempt_vel(i, j) {
        let v = if j == 0 { b.start_vel[axis] } else { b.start_vel[axis] + b.start_acc[axis] };
        let m = 1e-6 * (b.v_rad + v.abs());
        return (lo.min(v - m), hi.max(v + m));
    }
    (lo, hi)
}

/// First constraint violated by more than `tol`, as text.
fn violation(z: &[Vec<f64>; 2], b: &Bounds, key: Key, tol: f64, sign_tol: f64) -> Option<String> {
    let n1 = key.degree + 1;
    let n = key.degree;
    for i in 0..key.pieces {
        let r = b.rect[i];
        for j in 0..n1 {
            let (x, y) = (z[0][i * n1 + j], z[1][i * n1 + j]);
            if x < r[0] - tol || x > r[1] + tol || y < r[2] - tol || y > r[3] + tol {
                return Some(format!("piece {i} control point {j} outside its rectangle"));
            }
        }
        for j in 0..n {
            let d = [z[0][i * n1 + j + 1] - z[0][i * n1 + j], z[1][i * n1 + j + 1] - z[1][i * n1 + j]];
            for (axis, dv) in d.iter().enumerate() {
                let (lo, hi) = vbox_bounds(b, i, j, axis);
                let (tlo, thi) = (if lo == 0.0 { sign_tol } else { tol }, if hi == 0.0 { sign_tol } else { tol });
                if *dv < lo - tlo || *dv > hi + thi {
                    return Some(format!("piece {i} velocity point {j} axis {axis} outside [{lo}, {hi}]"));
                }
            }
            if !is_exempt_vel(i, j) && d[0].hypot(d[1]) > b.v_rad + tol {
                return Some(format!("piece {i} velocity point {j} above the speed limit"));
            }
        }
        for j in 0..n - 1 {
            if is_exempt_acc(i, j) {
                continue;
            }
            let dd = |a: usize| z[a][i * n1 + j + 2] - 2.0 * z[a][i * n1 + j + 1] + z[a][i * n1 + j];
            if dd(0).hypot(dd(1)) > b.a_rad + tol {
                return Some(format!("piece {i} acceleration point {j} above the limit"));
            }
        }
    }
    None
}

fn rhs_value(rhs: Rhs, b: &Bounds, axis: usize) -> f64 {
    match rhs {
        Rhs::Zero => 0.0,
        Rhs::StartVel => b.start_vel[axis],
        Rhs::StartAcc => b.start_acc[axis],
        Rhs::EndPos => b.end_pos[axis],
    }
}

fn eq_violation(eq: &[(Row, Rhs)], z: &[Vec<f64>; 2], b: &Bounds, tol: f64) -> Option<String> {
    for (axis, za) in z.iter().enumerate() {
        for (r, (row, rhs)) in eq.iter().enumerate() {
            let v: f64 = row.iter().map(|&(c, w)| w * za[c]).sum();
            let e = (v - rhs_value(*rhs, b, axis)).abs();
            if e > tol {
                return Some(format!("equality row {r} axis {axis} off by {e:e}"));
            }
        }
    }
    None
}

fn clarabel_b(l: Layout, eq: &[(Row, Rhs)], nv: usize, key: Key, b: &Bounds) -> Vec<f64> {
    let n = key.degree;
    let n1 = n + 1;
    let mut out = vec![0.0; l.rows];
    let m_eq = l.m_eq;
    for axis in 0..2 {
        for (r, (_, rhs)) in eq.iter().enumerate() {
            out[axis * m_eq + r] = rhs_value(*rhs, b, axis);
        }
    }
    let dp = TIGHTEN * b.scale;
    for axis in 0..2 {
        for c in 0..nv {
            let i = c / n1;
            let r = b.rect[i];
            let (lo, hi) = (r[2 * axis] + dp, r[2 * axis + 1] - dp);
            let row = l.pos0 + 2 * (axis * nv + c);
            out[row] = hi;
            out[row + 1] = -lo;
        }
    }
    let dv = TIGHTEN * b.v_rad;
    for axis in 0..2 {
        for i in 0..key.pieces {
            for j in 0..n {
                let (lo, hi) = vbox_bounds(b, i, j, axis);
                let row = l.vbox0 + 2 * ((axis * key.pieces + i) * n + j);
                // a sign bound at 0 is tightened too (strictly forward), widened exempt rows not
                // sign bounds (0, no reversing) are not tightened: a rest-at-end must stay
                // feasible; they are verified with a looser tolerance (shape, not safety)
                let tight = |v: f64, d: f64| if is_exempt_vel(i, j) || v == 0.0 { v } else { v + d };
                out[row] = tight(hi, -dv);
                out[row + 1] = -tight(lo, dv);
            }
        }
    }
    for k in 0..l.n_vsoc {
        out[l.vsoc0 + 3 * k] = b.v_rad * (1.0 - TIGHTEN);
    }
    for k in 0..l.n_asoc {
        out[l.asoc0 + 3 * k] = b.a_rad * (1.0 - TIGHTEN);
    }
    out
}

#[cfg(test)]
#[derive(Serialize)]
#[allow(non_snake_case)]
struct ClarabelJson<'a> {
    P: &'a CscMatrix<f64>,
    q: &'a [f64],
    A: &'a CscMatrix<f64>,
    b: &'a [f64],
    cones: &'a [SupportedConeT<f64>],
}

/// Clarabel's JSON problem (as `serde_json` writes the whole problem struct), with the constant parts
/// serialised once per structure.
fn make_dump(qp: &mut ClarabelData, q: &[f64], b: &[f64], origin: Point2, reason: &FallbackReason) -> QpDump {
    let ser = |v: Result<String, serde_json::Error>| v.unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"));
    let [p, a, cones] = qp.json.get_or_insert_with(|| [ser(serde_json::to_string(&qp.p)), ser(serde_json::to_string(&qp.a)), ser(serde_json::to_string(&qp.cones))]);
    let (qj, bj) = (ser(serde_json::to_string(q)), ser(serde_json::to_string(b)));
    let clarabel_json = format!("{{\"P\":{p},\"q\":{qj},\"A\":{a},\"b\":{bj},\"cones\":{cones}}}");
    QpDump { reason: reason.to_string(), origin, clarabel_json }
}

fn jerk_cost(hess: &[f64], z: &[Vec<f64>; 2], key: Key) -> f64 {
    let n1 = key.degree + 1;
    let c = falling(key.degree, 3).powi(2) / key.step.powi(5);
    let mut s = 0.0;
    for za in z {
        for i in 0..key.pieces {
            let p = &za[i * n1..(i + 1) * n1];
            for a in 0..n1 {
                for bb in 0..n1 {
                    s += p[a] * hess[a * n1 + bb] * p[bb];
                }
            }
        }
    }
    (c * s).max(0.0)
}

fn finish(corridor: &Corridor, key: Key, hess: &[f64], z: &[Vec<f64>; 2], origin: Point2, status: RefineStatus) -> Refinement {
    let n1 = key.degree + 1;
    let pieces = (0..key.pieces)
        .map(|i| BezierPiece {
            start_time: Seconds(key.step * i as f64),
            duration: Seconds(key.step),
            segment: corridor.segment_of_step(i),
            x: z[0][i * n1..(i + 1) * n1].iter().map(|v| v + origin.x.0).collect(),
            y: z[1][i * n1..(i + 1) * n1].iter().map(|v| v + origin.y.0).collect(),
        })
        .collect();
    Refinement {
        corridor: corridor.clone(),
        trajectory: RefinedTrajectory { degree: key.degree as u32, pieces },
        status,
        jerk_cost: jerk_cost(hess, z, key),
        dumps: Vec::new(),
        relaxed: None,
    }
}

/// The braking fallback: decelerate at `max_decel` along the current velocity from the real
/// start, then stand still until the corridor's end.
fn fallback(corridor: &Corridor, start: &StartState, limits: &VehicleLimits, n: usize, reason: FallbackReason, dumps: Vec<QpDump>) -> Refinement {
    let total = corridor.duration().0;
    let v = start.speed().0;
    let p0 = start.pos;
    let d = limits.max_decel_mps2.0;
    let (ux, uy) = if v > 1e-12 { (start.vel_x.0 / v, start.vel_y.0 / v) } else { (0.0, 0.0) };
    let t_stop = if v > 1e-12 { v / d } else { 0.0 };
    let tb = t_stop.min(total);
    let mut pieces = Vec::new();
    let mut end = p0;
    if tb > 1e-12 {
        // s(t) = v t − d t²/2 along u, as a quadratic Bézier, elevated to degree n.
        let s_end = v * tb - 0.5 * d * tb * tb;
        let q1 = v * tb / 2.0;
        let xs = elevate(&[p0.x.0, p0.x.0 + ux * q1, p0.x.0 + ux * s_end], n);
        let ys = elevate(&[p0.y.0, p0.y.0 + uy * q1, p0.y.0 + uy * s_end], n);
        end = Point2::new(p0.x.0 + ux * s_end, p0.y.0 + uy * s_end);
        pieces.push(BezierPiece { start_time: Seconds(0.0), duration: Seconds(tb), segment: None, x: xs, y: ys });
    }
    if total - tb > 1e-12 || pieces.is_empty() {
        let dur = (total - tb).max(1e-9);
        pieces.push(BezierPiece {
            start_time: Seconds(tb),
            duration: Seconds(dur),
            segment: None,
            x: vec![end.x.0; n + 1],
            y: vec![end.y.0; n + 1],
        });
    }
    let cell = corridor.start_cell;
    let stays_in_cell = cell.contains(p0, Meters(0.0)) && cell.contains(end, Meters(0.0));
    Refinement {
        corridor: corridor.clone(),
        trajectory: RefinedTrajectory { degree: n as u32, pieces },
        status: RefineStatus::Fallback { reason, stays_in_cell },
        jerk_cost: 0.0,
        dumps,
        relaxed: None,
    }
}

/// Convenience: the analytic quintic with given boundary states on one axis over `[0, T]`, as
/// Bézier control points of degree 5 (used to cross-check the QP).
pub fn quintic_bezier(p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64, t: f64) -> [f64; 6] {
    let n = 5.0;
    let c1 = t / n;
    let c2 = t * t / (n * (n - 1.0));
    [p0, p0 + v0 * c1, p0 + 2.0 * v0 * c1 + a0 * c2, p1 - 2.0 * v1 * c1 + a1 * c2, p1 - v1 * c1, p1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dump_equals_serde_of_the_whole_problem() {
        let key = Key { pieces: 3, degree: 5, step: 0.6, end: EndCondition::CellCentre };
        let st = Structure::new(key);
        let mut qp = Structure::build_clarabel(key, st.nv, &st.eq, &st.hess);
        let b: Vec<f64> = (0..qp.layout.rows).map(|i| (i as f64 * 0.37).sin()).collect();
        let q = vec![0.0; 2 * st.nv];
        let want = serde_json::to_string(&ClarabelJson { P: &qp.p, q: &q, A: &qp.a, b: &b, cones: &qp.cones }).unwrap();
        let reason = FallbackReason::Infeasible { status: "x".into() };
        for _ in 0..2 {
            let d = make_dump(&mut qp, &q, &b, Point2::new(0.0, 0.0), &reason);
            assert_eq!(d.clarabel_json, want);
        }
    }
}
