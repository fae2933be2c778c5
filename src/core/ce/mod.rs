//! The IM's CE recommendation problem (paper eqs. 6–12) in the `ce-instance/1` form of
//! `shared/formats/ce-instance.md`, and its solution `ce-solution/1`.
//!
//! These types are the contract between the risk-point builder (`core::risk`), the solver and the
//! `solve-ce` CLI. Field names and meaning follow the format document exactly.
//!
//! # Solver ([`CeSolver`])
//!
//! The problem is non-convex: the objective `sum_m prod_i p^{i,m}` is multilinear, and each CE
//! constraint `g_i >= 0` is *reverse convex* in the vehicle's own block (`sum q log q` is convex),
//! multilinear in the others. For fixed other vehicles the objective is linear in `p^i`, so over
//! the product of (floored) simplices good points sit at pure(-ish) profiles whenever the CE
//! constraints leave room (regime "s in cells"); when they bind (regime "s in metres") the optimum
//! is mixed. The solver therefore runs, and keeps the best *verified* point of:
//!
//! 1. **Pure-profile local search** ([`pure`]): coordinate descent in which a vehicle jumps to the
//!    vertex `1 - (k-1) eps` of one trajectory, best objective change first (computed in
//!    `O(|V_i|)` from the member sums), accepted only if every CE slack stays `>= 0`; then pair
//!    moves of two vehicles that share a risk point. Starts: `p0` with vehicles visited in
//!    several priority orders (index, reverse, by number of risk points, seeded shuffles), and
//!    "leaders keep their favourite trajectory" profiles. Evaluation is incremental: a move only
//!    recomputes the moved vehicle's risk points and (lazily) its neighbours' CE slacks.
//!    Then **partial vertex moves** from the best pure result ([`pure::PureSearch::line_descend`]):
//!    a vehicle moves part of the way to a better vertex, as far as the CE constraints allow
//!    (the other vehicles' slacks are linear along the line, so their limits are closed-form from
//!    two evaluations; only the mover's own convex slack is bisected, on an `O(k)` function).
//!    In the slack regime this is
//!    where the optimum sits when a full vertex move would break the mover's own constraint; on
//!    the planner's instances it matches or beats what the interior-point polish found.
//! 2. **Certificate**: if the best pure or partial-move result is within `CeOptions::skip_gap` (1e-3) times
//!    `f(p0)` of the floor lower bound ([`Problem::objective_lower_bound`]: every member sum at
//!    its floor), it is kept and the interior-point phase is skipped. This is the usual case for
//!    the planner's own instances (the pure result leaves ~1e-3 of the risk at `p0`, the rest is
//!    floor mass), where the IPM cost ~90% of the solve.
//!    Otherwise, the **vertex certificate** ([`bound`], `CeOptions::certify_nodes`): without
//!    the CE constraints the objective (affine in each vehicle's row) is minimised at a vertex
//!    of the product of floored simplices, so if a branch and bound over those vertices finds
//!    none below the pure result, that result is a global minimum and the interior-point phase
//!    is skipped too. On the planner's small instances (2-4 vehicles x 13) this takes ~2-20
//!    nodes and removes the interior-point runs that used to be ~70 % of the CE stage; on the
//!    dense instances it is refuted after one dive (one node per vehicle).
//! 3. **Primal-dual interior-point method** ([`ipm`]) with the exact Hessian, inertia correction
//!    by regularised Cholesky, fraction-to-the-boundary rule and an l1-merit line search, from
//!    `p0`, from the pure-profile result and, if that polish improved on the pure phase (binding
//!    regime), from the next-best distinct pure-profile local minima (`CeOptions::extra_polish`,
//!    default 3): other basins, which the binding regime needs on 16-vehicle instances (e.g. `metres_n16_k13`: 23.458 against Ipopt's 23.468; the best
//!    basin alone gave 24.107). The extra polishes start part of the way back to `p0`,
//!    `a p0 + (1 - a) x` with `a = CeOptions::polish_mix` (0.1) for the pure local minimum `x`:
//!    a pure profile sits on the floor of all trajectories but one, the worst start for an
//!    interior-point method; the mixed start is interior and keeps the basin's orientation
//!    (`metres_n16_k34`: 16.679 against 16.716 from the pure profiles and Ipopt's 16.701;
//!    `metres_n16_k89`: 9.157 against 9.307). The run from `p0` uses the Newton matrix
//!    without the CE constraints' own-entropy curvature (`CeOptions::p0_own_curvature` 0, see
//!    `IpmOptions::own_curvature`): the KKT conditions, merit and stopping test are the same,
//!    only the direction changes, and it converges in about a third fewer iterations
//!    (`metres_n32_k13`: 40 instead of 63, to 51.20 instead of 51.68). The polishes keep the
//!    exact Hessian: with the convex part they are faster too, but miss the basins above
//!    (`metres_n16_k34` stays at 16.716).
//! 4. **Verification**: simplex and floor to 1e-9, CE slack >= -1e-7; otherwise fall back to the
//!    best verified point, at worst `p0` (status `fallback_p0`).
//!
//! **Work budget** (`CeOptions::work_budget`, anytime mode; the planner's `[planner] ce_budget`):
//! every phase counts its work in evaluations (one candidate point of the pure search; an
//! interior-point iteration counts [`solver::ipm_iteration_cost`], `1 + (dim - nv)^3 / 6000`),
//! deterministically. When the budget runs out the remaining phases are cut or skipped and the
//! best verified point is returned with status [`CeStatus::Budget`] (never worse than `p0`,
//! never infeasible). Components share the budget in proportion to their reduced size.
//!
//! Before all this, the vehicles are split into connected components of the vehicle–risk-point
//! graph (each solved on its own; vehicles without risk points keep `p0`), and each component is
//! reduced exactly: trajectories of a vehicle with the same risk-point membership only matter
//! through their total, and for a given total the vehicle's CE constraint is best served by
//! putting it on the group's largest-`s` trajectory (see [`Problem::reduce`]). Generated
//! 89-trajectory libraries shrink to ~8 variables per vehicle, 13 to ~5 (the planner's own
//! libraries much less: ~10 of 13, ~55-70 of 89).
//!
//! The interior-point method runs from `p0` with the initial barrier parameter `ipm.mu0`
//! (default Ipopt's 0.1; any other value adds a second run with 0.1) and, capped, from the
//! pure-profile results; afterwards vertex moves are tried from
//! the best point. Each Newton step eliminates the simplex rows by a null-space basis (each
//! vehicle's last entry is the row total minus the others) and factorises the dense
//! `(dim - nv) x (dim - nv)` reduced matrix (no Schur complement on the simplex rows). The full
//! `K = W + Sigma_x + J^T Sigma_t J` is never formed: the rank-`nv` CE term enters the reduced
//! matrix directly as `(J Z)^T Sigma_t (J Z)`, row by row over each CE row's nonzero range, and
//! `Z^T (W + Sigma_x) Z` is read off by contiguous vehicle blocks; per iteration the cost is the
//! Cholesky (`nz^3 / 6`) plus `nv nz^2 / 2` for the CE term (`nz = dim - nv`). Polishes from
//! pure-profile starts stop once the barrier parameter is at most `ipm::STOP_MU` (1e-5) while
//! their objective is still 1 % above the incumbent (the last barrier stages move it by well
//! under 1 %, so such a run cannot win). On x86-64 CPUs with AVX2 the method runs compiled for
//! AVX2 (runtime check; no fused multiply-add, so bit-identical to the portable path). It is dense, so it is
//! skipped above `CeOptions::ipm_max_dim` (160) reduced variables.
//!
//! Where the time goes on the largest dense instance the IPM runs on (`metres_n32_k13`, one
//! component of 32 vehicles reduced to 134 variables, nz = 102; measured with timers and `perf`
//! when `p0_own_curvature` was added): the pure-profile phase (about 2000 evaluations) ~10 ms,
//! the vertex certificate is refuted after 32 nodes (~0.1 ms), and the five interior-point runs
//! (from `p0`, the polish, three extra polishes; ~240 iterations, ~0.18 ms each) the rest. Per
//! iteration: the Cholesky factorisations (about 1.4 per iteration with the inertia
//! correction) ~30 %, forming the reduced matrix (mostly the CE term) ~23 %, objective, slacks,
//! gradient and Jacobian ~17 %, the Hessian ~9 %, the solves and steps ~6 %, the line search
//! ~5 %. Since then: the accepted trial point's terms are reused at the next iteration, the
//! CE term is added four rows at a time, the iterates that cannot be a run's best are not
//! verified, and the pure search sums its objective only when it reads it (all bit-identical);
//! about 65 -> 55 ms CPU on that instance with the convex-part run from `p0`. The dense kernels
//! run at a few GFlop/s already, so what remains is the number of
//! iterations and runs: stopping a run early by comparing it with the incumbent at the same
//! barrier parameter (racing, at mu <= 3e-3 with margins of 0.5-5 %), or by a duality-gap
//! estimate, was measured on the dense table and a sweep of generated instances: both would
//! have stopped runs that went on to win (by up to 15 %; a run's objective can still drop by
//! 20 times its complementarity gap), so neither is done.
//!
//! At every line-search trial point the CE slacks `t` are set to their merit-optimal value
//! `t = g(x)` (where `g > 0`), so the linearisation error of the curved CE constraints does not
//! enter the merit; this removed the tiny-step stalls of the plain l1-merit line search.
//!
//! Differences from the paper: the paper solved eqs. (6)-(11) with Ipopt from `p0` only; we use
//! our own interior-point method plus structure-aware pure-profile starts, which finds much lower
//! objectives on instances with many vehicles (Ipopt stops at the first local optimum). The
//! problem statement itself is the format document's, unchanged.

pub mod bound;
pub mod efficient;
pub mod gen;
pub mod ipm;
pub mod problem;
pub mod pure;
pub mod solver;

pub use problem::{CeError, Problem, Reduction, Work};
pub use solver::{ipm_iteration_cost, CeOptions, CeSolver, SIMPLEX_TOL, SLACK_TOL};

use serde::{Deserialize, Serialize};

/// One vehicle of a CE instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CeVehicle {
    /// The vehicle's id (informational).
    pub id: String,
    /// Original MNL preference probabilities `p_{n,o}`, one per trajectory; sum 1, each >= epsilon.
    pub p0: Vec<f64>,
    /// Efficiency term `s_n` per trajectory (unit: the producer's `efficiency_unit`).
    pub s: Vec<f64>,
}

/// One member of a risk point: a vehicle and its trajectories through the cell.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CeMember {
    /// Index into `vehicles`.
    pub vehicle: usize,
    /// `I_m^i`: indices of the vehicle's trajectories through the cell (sorted, distinct).
    pub trajectories: Vec<usize>,
    /// Grid distance of the vehicle to the risk point (eq. 12), in cells.
    pub d: u32,
}

/// A risk point: a space-time cell shared by the libraries of two or more vehicles.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CeRiskPoint {
    /// `[x, y, t]` of the space-time cell (informational).
    pub cell: [i64; 3],
    /// One entry per vehicle in `I_m` (at least two).
    pub members: Vec<CeMember>,
}

/// A whole `ce-instance/1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CeInstance {
    /// Must be `"ce-instance/1"`.
    pub format: String,
    /// Probability floor of eq. (11).
    pub epsilon: f64,
    /// Threshold of eq. (12), in cells.
    pub d_tor: u32,
    /// The vehicles.
    pub vehicles: Vec<CeVehicle>,
    /// The risk points.
    pub risk_points: Vec<CeRiskPoint>,
}

/// What the solver reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CeStatus {
    /// Local optimum to tolerance.
    Optimal,
    /// Stopped early at a feasible point better than `p0`.
    Feasible,
    /// No better feasible point found; `p` is `p0`.
    #[serde(rename = "fallback_p0")]
    FallbackP0,
    /// The work budget (`CeOptions::work_budget`) ran out: `p` is the best verified point found
    /// until then (feasible, never worse than `p0`; `p0` itself if nothing better was found).
    Budget,
}

/// A `ce-solution/1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CeSolution {
    /// Must be `"ce-solution/1"`.
    pub format: String,
    /// What the solver reached.
    pub status: CeStatus,
    /// Recommended probabilities, one vector per vehicle.
    pub p: Vec<Vec<f64>>,
    /// Objective `sum_m p^m` at `p`.
    pub objective: f64,
    /// Objective at `p0`.
    pub objective_at_p0: f64,
    /// `U_i(p^i, p^-i) - U_i(p0^i, p^-i)` per vehicle (>= -1e-7).
    pub ce_slack: Vec<f64>,
    /// Solver iterations (all phases).
    pub iterations: u64,
    /// Wall time of the solve in seconds (filled by the caller that owns a clock; 0 in the core).
    pub solve_seconds: f64,
}
