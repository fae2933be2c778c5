//! A small dual active-set QP solver on top of the cached KKT inverse.
//!
//! Starting from the equality-constrained optimum `z0`, it adds the most violated inequality to
//! a working set `W`, solves for the multipliers with the Schur complement
//! `S = G_W M G_Wᵀ` (`M` = top-left block of the KKT inverse, so every iterate satisfies the
//! equalities exactly), drops a constraint whose multiplier turns negative, and stops when no
//! inequality is violated and all multipliers are non-negative — the KKT conditions, so the
//! result is optimal. It gives up (and Clarabel takes over) on an iteration cap or a
//! numerically dependent working set.
//!
//! The speed and acceleration discs are replaced by inscribed regular polygons of
//! [`POLYGON_SIDES`] sides (inside the discs, so the bounds stay sound; `cos(π/32)` ≈ 0.9952 of
//! the limit is usable). Only the side facing a violating point is ever added.

use super::{is_exempt_acc, is_exempt_vel, Bounds, Key};
use nalgebra::{Cholesky, DMatrix, DVector};

/// Sides of the polygons that replace the speed and acceleration discs.
pub const POLYGON_SIDES: usize = 32;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Con {
    Pos { axis: usize, var: usize, upper: bool },
    Sign { axis: usize, piece: usize, j: usize, upper: bool },
    Vel { piece: usize, j: usize, k: usize },
    Acc { piece: usize, j: usize, k: usize },
}

struct Active {
    con: Con,
    g: Vec<(usize, f64)>,
    h: f64,
    /// `M g` over both axes (length `2 nv`)
    c: Vec<f64>,
}

fn side_normal(k: usize) -> (f64, f64) {
    let phi = (k as f64 + 0.5) * std::f64::consts::TAU / POLYGON_SIDES as f64;
    (phi.cos(), phi.sin())
}

fn side_of(dx: f64, dy: f64) -> usize {
    let th = dy.atan2(dx).rem_euclid(std::f64::consts::TAU);
    ((th / (std::f64::consts::TAU / POLYGON_SIDES as f64)).floor() as usize).min(POLYGON_SIDES - 1)
}

fn apothem() -> f64 { (std::f64::consts::PI / POLYGON_SIDES as f64).cos() }

/// The row `g` and bound `h` (`g·z ≤ h`) of a constraint; z = [x vars, y vars].
fn row(con: Con, b: &Bounds, key: Key, nv: usize) -> (Vec<(usize, f64)>, f64) {
    let n1 = key.degree + 1;
    match con {
        Con::Pos { axis, var, upper } => {
            let r = b.rect[var / n1];
            if upper { (vec![(axis * nv + var, 1.0)], r[2 * axis + 1]) } else { (vec![(axis * nv + var, -1.0)], -r[2 * axis]) }
        }
        Con::Sign { axis, piece, j, upper } => {
            let v = axis * nv + piece * n1 + j;
            let s = if upper { 1.0 } else { -1.0 };
            (vec![(v + 1, s), (v, -s)], 0.0)
        }
        Con::Vel { piece, j, k } => {
            let (nx, ny) = side_normal(k);
            let v = piece * n1 + j;
            (vec![(v + 1, nx), (v, -nx), (nv + v + 1, ny), (nv + v, -ny)], b.v_rad * apothem())
        }
        Con::Acc { piece, j, k } => {
            let (nx, ny) = side_normal(k);
            let v = piece * n1 + j;
            (
                vec![(v + 2, nx), (v + 1, -2.0 * nx), (v, nx), (nv + v + 2, ny), (nv + v + 1, -2.0 * ny), (nv + v, ny)],
                b.a_rad * apothem(),
            )
        }
    }
}

/// The most violated constraint (normalised violation > `tol`) not in `skip`.
fn most_violated(z: &[f64], b: &Bounds, key: Key, nv: usize, skip: &[Con], tol: f64) -> Option<Con> {
    let n = key.degree;
    let n1 = n + 1;
    let mut best: Option<(f64, Con)> = None;
    let mut consider = |viol: f64, con: Con| {
        if viol > tol && best.is_none_or(|(v, _)| viol > v) && !skip.contains(&con) {
            best = Some((viol, con));
        }
    };
    for axis in 0..2 {
        for var in 0..nv {
            let r = b.rect[var / n1];
            let x = z[axis * nv + var];
            consider((x - r[2 * axis + 1]) / b.scale, Con::Pos { axis, var, upper: true });
            consider((r[2 * axis] - x) / b.scale, Con::Pos { axis, var, upper: false });
        }
    }
    let ap = apothem();
    for piece in 0..key.pieces {
        for j in 0..n {
            if is_exempt_vel(piece, j) {
                continue;
            }
            let d = [z[piece * n1 + j + 1] - z[piece * n1 + j], z[nv + piece * n1 + j + 1] - z[nv + piece * n1 + j]];
            for (axis, dv) in d.iter().enumerate() {
                let [lo, hi] = b.vbox[piece][axis];
                if lo == 0.0 {
                    consider(-dv / b.v_rad, Con::Sign { axis, piece, j, upper: false });
                }
                if hi == 0.0 {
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
            if is_exempt_acc(piece, j) {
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

/// Solves the QP from the equality optimum `z0` (x then y, `2 nv`). `m` is the column-major
/// `nv × nv` top-left block of the KKT inverse. Returns the optimum and the iteration count.
pub(super) fn solve(z0: &[f64], m: &[f64], nv: usize, b: &Bounds, key: Key, max_iter: usize) -> Result<(Vec<f64>, u32), &'static str> {
    let tol = 1e-12;
    let mut work: Vec<Active> = Vec::new();
    let mut z = z0.to_vec();
    let mut skip: Vec<Con> = Vec::new();
    let mut mu: Vec<f64>;
    for it in 0..max_iter {
        let Some(con) = most_violated(&z, b, key, nv, &skip, tol) else {
            if most_violated(&z, b, key, nv, &[], tol).is_some() {
                return Err("a violated constraint depends on the working set");
            }
            return Ok((z, it as u32));
        };
        let (g, h) = row(con, b, key, nv);
        let mut c = vec![0.0; 2 * nv];
        for &(gi, w) in &g {
            let (axis, var) = (gi / nv, gi % nv);
            let col = &m[var * nv..(var + 1) * nv];
            for (ci, mi) in c[axis * nv..(axis + 1) * nv].iter_mut().zip(col) {
                *ci += w * mi;
            }
        }
        work.push(Active { con, g, h, c });
        // solve for multipliers, dropping negative ones
        loop {
            match multipliers(&work, z0) {
                None => {
                    // dependent on the working set: do not use it (for now)
                    if let Some(a) = work.pop() {
                        skip.push(a.con);
                    }
                    match multipliers(&work, z0) {
                        Some(v) => mu = v,
                        None => return Err("singular working set"),
                    }
                    break;
                }
                Some(v) => {
                    let scale = v.iter().fold(0.0f64, |a, x| a.max(x.abs())).max(1e-300);
                    let (imin, vmin) = v.iter().enumerate().fold((0, f64::INFINITY), |(i0, v0), (i, x)| if *x < v0 { (i, *x) } else { (i0, v0) });
                    if vmin < -1e-10 * scale {
                        work.remove(imin);
                        skip.clear();
                        continue;
                    }
                    mu = v;
                    break;
                }
            }
        }
        z.copy_from_slice(z0);
        for (a, mj) in work.iter().zip(&mu) {
            for (zi, ci) in z.iter_mut().zip(&a.c) {
                *zi -= mj * ci;
            }
        }
    }
    Err("active-set iteration cap")
}

/// `S μ = G_W z0 − h_W` with `S = G_W M G_Wᵀ`; `None` if `S` is (nearly) singular.
fn multipliers(work: &[Active], z0: &[f64]) -> Option<Vec<f64>> {
    let k = work.len();
    if k == 0 {
        return Some(Vec::new());
    }
    let mut s = DMatrix::<f64>::zeros(k, k);
    let mut r = DVector::<f64>::zeros(k);
    for (i, a) in work.iter().enumerate() {
        for (j, bj) in work.iter().enumerate().skip(i) {
            let v: f64 = a.g.iter().map(|&(gi, w)| w * bj.c[gi]).sum();
            s[(i, j)] = v;
            s[(j, i)] = v;
        }
        r[i] = a.g.iter().map(|&(gi, w)| w * z0[gi]).sum::<f64>() - a.h;
    }
    let dmax = (0..k).map(|i| s[(i, i)]).fold(0.0f64, f64::max);
    let ch = Cholesky::new(s)?;
    let l = ch.l_dirty();
    let lmin = (0..k).map(|i| l[(i, i)]).fold(f64::INFINITY, f64::min);
    if lmin.is_nan() || lmin * lmin <= 1e-10 * dmax {
        return None;
    }
    let x = ch.solve(&r);
    if x.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(x.as_slice().to_vec())
}
