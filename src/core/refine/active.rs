//! A dual active-set QP solver (Goldfarb–Idnani) on top of the cached KKT inverse.
//!
//! The QP is `min ½ zᵀHz` s.t. the equalities `Az = b` and inequalities `Gz ≤ h`. With `M` the
//! top-left block of the inverse of the equality KKT matrix and `z0` the equality optimum,
//! every primal iterate is `z = z0 − M G_Wᵀ μ_W` for the working set `W`, so the equalities hold
//! exactly (to rounding) throughout. Starting from `z0` (the fast path's solution: a warm start
//! for free), the method repeatedly takes the most violated inequality `p` and raises its
//! multiplier while keeping the working set's constraints active (Schur complement
//! `S = G_W M G_Wᵀ`):
//!
//! * if `p` is independent of `W` (in `M`'s metric), a full step makes `p` active, or a partial
//!   step drops the constraint of `W` whose multiplier reaches 0 first;
//! * if `p` depends on `W` (a pure dual step), a constraint of `W` is dropped — or, if none can
//!   be, the QP is **infeasible**: `p` is a non-negative combination of the working set plus
//!   equality rows, a Farkas certificate.
//!
//! Every working set stays linearly independent, the dual objective never decreases, and the
//! method stops only at a KKT point (optimal) or with an infeasibility certificate; an
//! iteration cap guards against cycling through rounding (then Clarabel takes over).
//!
//! The rectangles are shrunk by a relative `1e-8` (rounding margin, like Clarabel's tightening).
//!
//! Constraints that are the same by continuity (the joint position is the last control point
//! of one piece and the first of the next; likewise the joint's velocity and acceleration
//! points, since all pieces have the same duration) are posed once, with the intersection of
//! both pieces' bounds, so they cannot make the working set dependent.
//!
//! The speed and acceleration discs are replaced by regular polygons of [`POLYGON_SIDES`]
//! sides at distance `ap × radius` from the centre: inscribed (`ap = cos(π/32)` ≈ 0.9952; inside
//! the discs, so a solution is sound) for solving, circumscribed (`ap = 1`; containing the
//! discs, so infeasibility carries over to the discs) to confirm an infeasibility that involved
//! a polygon side. Only the side facing a violating point is ever added.

use super::{is_exempt_acc, is_exempt_vel, Bounds, Key};

/// Sides of the polygons that replace the speed and acceleration discs.
pub const POLYGON_SIDES: usize = 32;

/// Distance of the inscribed polygon's sides from the centre, relative to the radius.
pub(super) fn inscribed() -> f64 { (std::f64::consts::PI / POLYGON_SIDES as f64).cos() }

/// The rectangles are shrunk by this share of the corridor's scale, so that rounding (in the
/// equalities that tie a joint point to both pieces) cannot put an accepted point outside.
const POS_MARGIN: f64 = 1e-8;
/// Violation (normalised) above which a constraint is added.
const ADD_TOL: f64 = 1e-11;
/// `p` depends on `W` when its Schur complement is below this share of `g_p M g_pᵀ`.
const DEP_REL: f64 = 1e-9;
/// ... or when `g_p M g_pᵀ` itself is below this share of `|g_p|² max diag M` (a constraint on
/// variables the equalities fix).
const DEP_ABS: f64 = 1e-12;
/// Ratios `r_j` below this are treated as 0 in the ratio test.
const RATIO_TOL: f64 = 1e-12;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Con {
    Pos { axis: usize, var: usize, upper: bool },
    Sign { axis: usize, piece: usize, j: usize, upper: bool },
    Vel { piece: usize, j: usize, k: usize },
    Acc { piece: usize, j: usize, k: usize },
}

impl Con {
    fn is_polygon(&self) -> bool { matches!(self, Con::Vel { .. } | Con::Acc { .. }) }
}

struct Act {
    con: Con,
    g: Vec<(usize, f64)>,
    h: f64,
    /// `M g` over both axes (length `2 nv`)
    c: Vec<f64>,
    /// Which axes' halves of `c` are nonzero.
    axes: [bool; 2],
    mu: f64,
}

/// How the active-set solver ended.
pub(super) enum Outcome {
    /// A KKT point of the polygonal problem: the optimum, and the number of steps.
    Optimal(Vec<f64>, u32),
    /// Certified infeasible after that many steps; `polygon`: the certificate involved a
    /// polygon side.
    Infeasible { polygon: bool, iterations: u32 },
    /// Gave up (iteration cap or numerical trouble).
    GaveUp(GiveUp),
}

/// Why the active-set solver gave up (the refinement then falls back to Clarabel).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum GiveUp {
    /// The iteration cap was reached.
    IterationCap,
    /// A step was not finite.
    NonFiniteStep,
    /// A multiplier of the working set lost its sign (dual feasibility).
    LostDualFeasibility,
    /// The working set had no constraint left to drop.
    NothingToDrop,
    /// The working set became singular (dependent constraints).
    SingularWorkingSet,
    /// Infeasible only with the inscribed polygons (the round constraints might hold).
    InscribedPolygonsOnly,
}

fn side_normal(k: usize) -> (f64, f64) {
    let phi = (k as f64 + 0.5) * std::f64::consts::TAU / POLYGON_SIDES as f64;
    (phi.cos(), phi.sin())
}

fn side_of(dx: f64, dy: f64) -> usize {
    let th = dy.atan2(dx).rem_euclid(std::f64::consts::TAU);
    ((th / (std::f64::consts::TAU / POLYGON_SIDES as f64)).floor() as usize).min(POLYGON_SIDES - 1)
}

/// Position bounds of variable `var` on `axis`: its piece's rectangle, intersected with the next
/// piece's for a joint point.
fn pos_bounds(b: &Bounds, key: Key, var: usize, axis: usize) -> (f64, f64) {
    let n1 = key.degree + 1;
    let (i, j) = (var / n1, var % n1);
    let r = b.rect[i];
    let (mut lo, mut hi) = (r[2 * axis], r[2 * axis + 1]);
    if j == key.degree && i + 1 < key.pieces {
        let q = b.rect[i + 1];
        lo = lo.max(q[2 * axis]);
        hi = hi.min(q[2 * axis + 1]);
    }
    let m = POS_MARGIN * b.scale;
    (lo + m, hi - m)
}

/// Whether velocity point `j` of `piece` has a sign bound (lower: `Δp ≥ 0`, upper: `Δp ≤ 0`)
/// on `axis`, including the next piece's for the joint point.
fn sign_bounds(b: &Bounds, key: Key, piece: usize, j: usize, axis: usize) -> (bool, bool) {
    let [lo, hi] = b.vbox[piece][axis];
    let (mut l, mut u) = (lo == 0.0, hi == 0.0);
    if j + 1 == key.degree && piece + 1 < key.pieces {
        let [lo2, hi2] = b.vbox[piece + 1][axis];
        l |= lo2 == 0.0;
        u |= hi2 == 0.0;
    }
    (l, u)
}

/// The row `g` and bound `h` (`g·z ≤ h`) of a constraint; z = [x vars, y vars].
fn row(con: Con, b: &Bounds, key: Key, nv: usize, ap: f64) -> (Vec<(usize, f64)>, f64) {
    let n1 = key.degree + 1;
    match con {
        Con::Pos { axis, var, upper } => {
            let (lo, hi) = pos_bounds(b, key, var, axis);
            if upper { (vec![(axis * nv + var, 1.0)], hi) } else { (vec![(axis * nv + var, -1.0)], -lo) }
        }
        Con::Sign { axis, piece, j, upper } => {
            let v = axis * nv + piece * n1 + j;
            let s = if upper { 1.0 } else { -1.0 };
            (vec![(v + 1, s), (v, -s)], 0.0)
        }
        Con::Vel { piece, j, k } => {
            let (nx, ny) = side_normal(k);
            let v = piece * n1 + j;
            (vec![(v + 1, nx), (v, -nx), (nv + v + 1, ny), (nv + v, -ny)], b.v_rad * ap)
        }
        Con::Acc { piece, j, k } => {
            let (nx, ny) = side_normal(k);
            let v = piece * n1 + j;
            (vec![(v + 2, nx), (v + 1, -2.0 * nx), (v, nx), (nv + v + 2, ny), (nv + v + 1, -2.0 * ny), (nv + v, ny)], b.a_rad * ap)
        }
    }
}

/// The most violated constraint (normalised violation > `tol`) not in the working set.
fn most_violated(z: &[f64], b: &Bounds, key: Key, nv: usize, work: &[Act], tol: f64, ap: f64) -> Option<Con> {
    let n = key.degree;
    let n1 = n + 1;
    let mut best: Option<(f64, Con)> = None;
    let mut consider = |viol: f64, con: Con| {
        if viol > tol && best.is_none_or(|(v, _)| viol > v) && !work.iter().any(|a| a.con == con) {
            best = Some((viol, con));
        }
    };
    for axis in 0..2 {
        for var in 0..nv {
            if var % n1 == 0 && var > 0 {
                continue; // = last point of the previous piece
            }
            let (lo, hi) = pos_bounds(b, key, var, axis);
            let x = z[axis * nv + var];
            consider((x - hi) / b.scale, Con::Pos { axis, var, upper: true });
            consider((lo - x) / b.scale, Con::Pos { axis, var, upper: false });
        }
    }
    for piece in 0..key.pieces {
        for j in 0..n {
            if is_exempt_vel(piece, j) || (piece > 0 && j == 0) {
                continue;
            }
            let d = [z[piece * n1 + j + 1] - z[piece * n1 + j], z[nv + piece * n1 + j + 1] - z[nv + piece * n1 + j]];
            for (axis, dv) in d.iter().enumerate() {
                let (l, u) = sign_bounds(b, key, piece, j, axis);
                if l {
                    consider(-dv / b.v_rad, Con::Sign { axis, piece, j, upper: false });
                }
                if u {
                    consider(dv / b.v_rad, Con::Sign { axis, piece, j, upper: true });
                }
            }
            if d[0].hypot(d[1]) > b.v_rad * ap {
                let k = side_of(d[0], d[1]);
                let (nx, ny) = side_normal(k);
                consider((nx * d[0] + ny * d[1] - b.v_rad * ap) / b.v_rad, Con::Vel { piece, j, k });
            }
        }
        for j in 0..n - 1 {
            if is_exempt_acc(piece, j) || (piece > 0 && j == 0) {
                continue;
            }
            let dd = |a: usize| z[a * nv + piece * n1 + j + 2] - 2.0 * z[a * nv + piece * n1 + j + 1] + z[a * nv + piece * n1 + j];
            let (ax, ay) = (dd(0), dd(1));
            if ax.hypot(ay) > b.a_rad * ap {
                let k = side_of(ax, ay);
                let (nx, ny) = side_normal(k);
                consider((nx * ax + ny * ay - b.a_rad * ap) / b.a_rad, Con::Acc { piece, j, k });
            }
        }
    }
    best.map(|(_, c)| c)
}

fn dot_sparse(g: &[(usize, f64)], v: &[f64]) -> f64 { g.iter().map(|&(i, w)| w * v[i]).sum() }

/// Solves `L y = v` (`l`: rows of a lower-triangular matrix).
fn forward(l: &[Vec<f64>], v: &[f64]) -> Vec<f64> {
    let mut y = v.to_vec();
    for (i, li) in l.iter().enumerate() {
        let mut t = y[i];
        for p in 0..i {
            t -= li[p] * y[p];
        }
        y[i] = t / li[i];
    }
    y
}

/// Solves `Lᵀ x = y`.
fn backward(l: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
    let mut x = y.to_vec();
    for i in (0..l.len()).rev() {
        let mut t = x[i];
        for (p, lp) in l.iter().enumerate().skip(i + 1) {
            t -= lp[i] * x[p];
        }
        x[i] = t / l[i][i];
    }
    x
}

/// Cholesky factor of the symmetric matrix with rows `s`; `None` if not numerically positive
/// definite.
fn factor(s: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let mut l: Vec<Vec<f64>> = Vec::with_capacity(s.len());
    for i in 0..s.len() {
        let mut row = vec![0.0; i + 1];
        for j in 0..=i {
            let mut v = s[i][j];
            let lj = if j < i { &l[j][..] } else { &row[..] };
            for p in 0..j {
                v -= row[p] * lj[p];
            }
            if i == j {
                if v.is_nan() || v <= DEP_REL * s[i][i].abs() || !v.is_finite() {
                    return None;
                }
                row[i] = v.sqrt();
            } else {
                row[j] = v / l[j][j];
            }
        }
        l.push(row);
    }
    Some(l)
}

/// Solves the QP from the equality optimum `z0` (x then y, `2 nv`). `m` is the column-major
/// `nv × nv` top-left block of the KKT inverse (the same for both axes); `ap` the polygons'
/// side distance relative to the radius.
pub(super) fn solve(z0: &[f64], m: &[f64], nv: usize, b: &Bounds, key: Key, ap: f64, max_iter: usize) -> Outcome {
    let mdiag = (0..nv).map(|i| m[i * nv + i]).fold(0.0f64, f64::max).max(1e-300);
    let mut work: Vec<Act> = Vec::new();
    // S = G_W M G_Wᵀ (rows) and its Cholesky factor L (rows of the lower triangle)
    let mut s: Vec<Vec<f64>> = Vec::new();
    let mut l: Vec<Vec<f64>> = Vec::new();
    let mut z = z0.to_vec();
    let mut iters = 0usize;
    let make = |con: Con| -> Act {
        let (g, h) = row(con, b, key, nv, ap);
        let mut c = vec![0.0; 2 * nv];
        let mut axes = [false; 2];
        for &(gi, w) in &g {
            let (axis, var) = (gi / nv, gi % nv);
            axes[axis] = true;
            let col = &m[var * nv..(var + 1) * nv];
            for (ci, mi) in c[axis * nv..(axis + 1) * nv].iter_mut().zip(col) {
                *ci += w * mi;
            }
        }
        Act { con, g, h, c, axes, mu: 0.0 }
    };
    let recompute = |z: &mut Vec<f64>, work: &[Act], p: Option<&Act>| {
        z.copy_from_slice(z0);
        for a in work.iter().chain(p) {
            if a.mu != 0.0 {
                for axis in 0..2 {
                    if a.axes[axis] {
                        let r = axis * nv..(axis + 1) * nv;
                        for (zi, ci) in z[r.clone()].iter_mut().zip(&a.c[r]) {
                            *zi -= a.mu * ci;
                        }
                    }
                }
            }
        }
    };
    loop {
        let Some(con) = most_violated(&z, b, key, nv, &work, ADD_TOL, ap) else {
            return Outcome::Optimal(z, iters as u32);
        };
        let mut p = make(con);
        let spp = dot_sparse(&p.g, &p.c);
        let g2: f64 = p.g.iter().map(|&(_, w)| w * w).sum();
        loop {
            iters += 1;
            if iters > max_iter {
                return Outcome::GaveUp(GiveUp::IterationCap);
            }
            let swp: Vec<f64> = work.iter().map(|a| dot_sparse(&a.g, &p.c)).collect();
            // r = S⁻¹ s_Wp; the Schur complement of p is spp − |L⁻¹ s_Wp|²
            let y = forward(&l, &swp);
            let r = backward(&l, &y);
            let schur = spp - y.iter().map(|v| v * v).sum::<f64>();
            // dual ratio test: the first working constraint whose multiplier reaches 0
            let mut t_d = f64::INFINITY;
            let mut drop: Option<usize> = None;
            for (j, (a, rj)) in work.iter().zip(&r).enumerate() {
                if *rj > RATIO_TOL {
                    let t = a.mu.max(0.0) / rj;
                    if t < t_d {
                        t_d = t;
                        drop = Some(j);
                    }
                }
            }
            let dependent = spp <= DEP_ABS * g2 * mdiag || schur <= DEP_REL * spp;
            let (t, full) = if dependent {
                if drop.is_none() {
                    let polygon = p.con.is_polygon() || work.iter().any(|a| a.con.is_polygon());
                    return Outcome::Infeasible { polygon, iterations: iters as u32 };
                }
                (t_d, false)
            } else {
                let viol = dot_sparse(&p.g, &z) - p.h;
                let t_f = viol.max(0.0) / schur;
                if t_f <= t_d { (t_f, true) } else { (t_d, false) }
            };
            if !t.is_finite() {
                return Outcome::GaveUp(GiveUp::NonFiniteStep);
            }
            for (a, rj) in work.iter_mut().zip(&r) {
                a.mu -= t * rj;
            }
            p.mu += t;
            if full {
                // add p to W: extend S and L by a row
                for (si, v) in s.iter_mut().zip(&swp) {
                    si.push(*v);
                }
                let mut srow = swp;
                srow.push(spp);
                s.push(srow);
                let mut lrow = y;
                lrow.push(schur.sqrt());
                l.push(lrow);
                work.push(p);
                // re-solve the multipliers of the new working set exactly (all constraints of W
                // active), so that rounding in the incremental updates cannot accumulate
                let rhs: Vec<f64> = work.iter().map(|a| dot_sparse(&a.g, z0) - a.h).collect();
                let mu = backward(&l, &forward(&l, &rhs));
                let mmax = mu.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                if mu.iter().any(|v| !v.is_finite() || *v < -1e-9 * mmax) {
                    return Outcome::GaveUp(GiveUp::LostDualFeasibility);
                }
                for (a, v) in work.iter_mut().zip(mu) {
                    a.mu = v.max(0.0);
                }
                recompute(&mut z, &work, None);
                break;
            }
            // drop constraint `d` from W
            let Some(d) = drop else {
                return Outcome::GaveUp(GiveUp::NothingToDrop);
            };
            work.remove(d);
            s.remove(d);
            for si in s.iter_mut() {
                si.remove(d);
            }
            l = match factor(&s) {
                Some(l) => l,
                None => return Outcome::GaveUp(GiveUp::SingularWorkingSet),
            };
            recompute(&mut z, &work, Some(&p));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_helpers_solve_spd_systems_and_reject_singular_ones() {
        let s = vec![vec![4.0, 2.0, 0.4], vec![2.0, 3.0, 0.5], vec![0.4, 0.5, 2.0]];
        let l = factor(&s).expect("positive definite");
        let b = [1.0, -2.0, 0.5];
        let x = backward(&l, &forward(&l, &b));
        for (i, row) in s.iter().enumerate() {
            let v: f64 = row.iter().zip(&x).map(|(a, b)| a * b).sum();
            assert!((v - b[i]).abs() < 1e-12, "row {i}: {v} vs {}", b[i]);
        }
        // rank 1: the second row is twice the first
        assert!(factor(&[vec![1.0, 2.0], vec![2.0, 4.0]]).is_none());
    }

    #[test]
    fn polygon_side_of_a_direction_faces_it() {
        for k in 0..POLYGON_SIDES {
            let (nx, ny) = side_normal(k);
            assert_eq!(side_of(nx, ny), k);
        }
        assert!(inscribed() < 1.0 && inscribed() > 0.99);
    }
}
