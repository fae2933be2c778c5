//! The trajectory library (paper Alg. 1) and the MNL preference probabilities (eq. 5).
//!
//! # Library
//! From the vehicle's current path index `l`, a trajectory is a sequence of `N` path indices
//! (`t = 0` is now, at `p_l`); each path point is held for 1..=`m` consecutive steps ("each
//! vehicle stays at each path point at most m time steps", Sect. III-A — the paper's pseudo-code
//! pushes one point too many in its last branch; we implement the text). The last run may be cut
//! by the horizon. A vehicle that reaches the last path point `L` parks there for the rest of the
//! horizon (no `m` limit at the goal). Without parking the library has the m-bonacci number of
//! trajectories: the number of compositions of `N` into parts `1..=m` (m = 2, N = 6 → 13;
//! m = 2, N = 10 → 89; m = 3, N = 8 → 81).
//!
//! Order: depth first, "advance" before "stay", so trajectory 0 is the fastest (one cell per
//! step) and the last one the slowest. Storage is flat: `N` path indices (absolute, `u32`) per
//! trajectory; the generator is iterative and reuses its buffers.
//!
//! # Preferences (eq. 5)
//! For trajectory `n` with path indices `x_0..x_{N-1}`:
//! - comfort `A_n` = mean over `t = 1..N-2` of `|x_{t+1} - 2 x_t + x_{t-1}|`, the second difference
//!   of the position **along the path index**, in cells per step² (0 when `N < 3`);
//! - efficiency `S_n` = the distance advanced, `x_{N-1} - x_0` cells, or that times the cell size
//!   in metres when `efficiency_unit = meters`; the same value is the `s_n` of the CE problem;
//! - cost `P_n = A_n - S_n`.
//!
//! The paper's utility `V_n = -(alpha + beta·P_n)` makes a constant `alpha` cancel in the softmax.
//! We read `alpha` as an *extra weight on comfort*: `V_n = -(alpha·A_n + beta·P_n)`
//! `= -((alpha + beta)·A_n - beta·S_n)`. At the paper's values (alpha = 0, beta = 1) this is
//! exactly eq. (5); alpha > 0 makes a vehicle prefer smooth trajectories, alpha < 0 the reverse.
//!
//! `p0 = softmax(V)` is then floored at `epsilon` (eq. 11 requires `p0 ≥ epsilon` too): entries
//! below the floor are set to `epsilon` and the others rescaled to fill the remaining mass,
//! repeated until no rescaled entry falls below the floor. If no entry is below `epsilon`, p0 is
//! the plain softmax.

use super::settings::{EfficiencyUnit, Preference};
use super::units::Meters;

/// Largest library the planner accepts (trajectories per vehicle).
pub const MAX_LIBRARY: u64 = 1 << 20;

/// Why a library or its preferences could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LibraryError {
    /// `m` or `N` is zero.
    #[error("library: m and horizon must be >= 1 (m = {m}, N = {n})")]
    BadParameters {
        /// Maximal stay.
        m: u32,
        /// Horizon.
        n: u32,
    },
    /// The start index lies past the path's end.
    #[error("library: start index {l} beyond the last path index {last}")]
    StartPastEnd {
        /// Start index.
        l: usize,
        /// Last path index.
        last: usize,
    },
    /// `k * epsilon >= 1`: no distribution over the library respects the floor.
    #[error("library of {k} trajectories is too large for epsilon = {epsilon}")]
    FloorInfeasible {
        /// Library size.
        k: usize,
        /// Floor.
        epsilon: f64,
    },
    /// A preference parameter is not finite.
    #[error("preference alpha/beta must be finite")]
    BadPreference,
}

/// The m-bonacci count of compositions of `n` into parts `1..=m` (the library size without
/// parking), saturating at `u64::MAX`.
pub fn library_size_bound(m: u32, n: u32) -> u64 {
    let n = n as usize;
    let mut c = vec![0u64; n + 1];
    c[0] = 1;
    for i in 1..=n {
        let mut acc = 0u64;
        for j in 1..=(m as usize).min(i) {
            acc = acc.saturating_add(c[i - j]);
        }
        c[i] = acc;
    }
    c[n]
}

/// A vehicle's trajectory library: `len()` trajectories of `horizon()` absolute path indices.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrajectoryLibrary {
    horizon: usize,
    start: usize,
    idx: Vec<u32>,
    // Generator scratch.
    run: Vec<u32>,
    stay: Vec<bool>,
    pos: Vec<u32>,
}

impl TrajectoryLibrary {
    /// Generate the library from path index `l` on a path whose last index is `last`, with
    /// maximal stay `m` and horizon `n` steps.
    pub fn generate(l: usize, last: usize, m: u32, n: u32) -> Result<TrajectoryLibrary, LibraryError> {
        let mut lib = TrajectoryLibrary::default();
        lib.regenerate(l, last, m, n)?;
        Ok(lib)
    }

    /// Regenerate in place, reusing the buffers.
    pub fn regenerate(&mut self, l: usize, last: usize, m: u32, n: u32) -> Result<(), LibraryError> {
        if m == 0 || n == 0 {
            return Err(LibraryError::BadParameters { m, n });
        }
        if l > last {
            return Err(LibraryError::StartPastEnd { l, last });
        }
        let n = n as usize;
        self.horizon = n;
        self.start = l;
        self.idx.clear();
        self.run.clear();
        self.run.resize(n, 0);
        self.stay.clear();
        self.stay.resize(n, false);
        self.pos.clear();
        self.pos.resize(n, 0);
        let pos = &mut self.pos;
        pos[0] = l as u32;
        self.run[0] = 1;
        // Iterative DFS over the decisions at t = 1..n-1: advance (first) or stay.
        // `t` is the next step to decide; `self.stay[t]` records the branch taken at t.
        let last = last as u32;
        let mut t = 1usize;
        let mut descending = true;
        loop {
            if descending {
                if t == n {
                    self.idx.extend_from_slice(pos);
                    // Backtrack.
                    descending = false;
                    t -= 1;
                    continue;
                }
                let p = pos[t - 1];
                if p == last {
                    // Parked: stay to the end, no alternative.
                    for q in pos.iter_mut().skip(t) {
                        *q = last;
                    }
                    self.idx.extend_from_slice(pos);
                    descending = false;
                    t -= 1;
                    continue;
                }
                // Advance first.
                pos[t] = p + 1;
                self.run[t] = 1;
                self.stay[t] = false;
                t += 1;
            } else {
                // Coming back to decision t: if we advanced here, try staying.
                if t == 0 {
                    break;
                }
                let p = pos[t - 1];
                if !self.stay[t] && p != last && self.run[t - 1] < m {
                    pos[t] = p;
                    self.run[t] = self.run[t - 1] + 1;
                    self.stay[t] = true;
                    t += 1;
                    descending = true;
                } else {
                    t -= 1;
                }
            }
        }
        Ok(())
    }

    /// Number of trajectories.
    pub fn len(&self) -> usize { self.idx.len().checked_div(self.horizon).unwrap_or(0) }

    /// Whether the library is empty.
    pub fn is_empty(&self) -> bool { self.len() == 0 }

    /// Horizon `N` (points per trajectory).
    pub fn horizon(&self) -> usize { self.horizon }

    /// The start index `l`.
    pub fn start(&self) -> usize { self.start }

    /// Trajectory `k` as absolute path indices.
    pub fn trajectory(&self, k: usize) -> &[u32] { &self.idx[k * self.horizon..(k + 1) * self.horizon] }

    /// All path indices, trajectory after trajectory.
    pub fn flat(&self) -> &[u32] { &self.idx }

    /// Keep only the trajectories for which `keep` is true (order preserved); returns how many
    /// are left.
    pub fn retain(&mut self, mut keep: impl FnMut(&[u32]) -> bool) -> usize {
        let n = self.horizon.max(1);
        let mut w = 0;
        for k in 0..self.len() {
            let (a, b) = (k * n, (k + 1) * n);
            if keep(&self.idx[a..b]) {
                self.idx.copy_within(a..b, w * n);
                w += 1;
            }
        }
        self.idx.truncate(w * n);
        w
    }

    /// Iterate over the trajectories.
    pub fn iter(&self) -> impl Iterator<Item = &[u32]> + '_ { self.idx.chunks_exact(self.horizon.max(1)) }

    /// Continue every trajectory by `extra` points (beyond the paper, `planner.clear_box`): one
    /// whose last point `p` lies in `from..clear` (the vehicle's body would stand in the junction
    /// box there) advances one index per point until it reaches `clear` (never past `last`) and
    /// stays there; every other one stays at its last point. The horizon grows by `extra`; the
    /// number of trajectories and their first `horizon()` points do not change.
    pub fn extend_through(&mut self, extra: usize, from: u32, clear: u32, last: u32) {
        let n = self.horizon;
        if extra == 0 || n == 0 {
            return;
        }
        let k = self.len();
        let m = n + extra;
        self.idx.resize(k * m, 0);
        // Back to front, so that no trajectory is overwritten before it is moved.
        for t in (0..k).rev() {
            self.idx.copy_within(t * n..(t + 1) * n, t * m);
            let p = self.idx[t * m + n - 1];
            let through = (from..clear).contains(&p);
            let mut q = p;
            for x in &mut self.idx[t * m + n..(t + 1) * m] {
                if through && q < clear.min(last) {
                    q += 1;
                }
                *x = q;
            }
        }
        self.horizon = m;
    }
}

/// Comfort, efficiency, cost and MNL probabilities of a library (see the module doc).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct Preferences {
    /// `A_n`: mean |second difference| along the path, cells per step².
    pub comfort: Vec<f64>,
    /// `S_n` = `s_n`: distance advanced, in the efficiency unit.
    pub efficiency: Vec<f64>,
    /// `P_n = A_n - S_n`.
    pub cost: Vec<f64>,
    /// The floored MNL probabilities `p0`.
    pub p0: Vec<f64>,
}

/// Comfort `A_n` of one trajectory (path indices).
pub fn comfort(traj: &[u32]) -> f64 {
    if traj.len() < 3 {
        return 0.0;
    }
    let mut acc = 0.0;
    for w in traj.windows(3) {
        acc += (w[2] as f64 - 2.0 * w[1] as f64 + w[0] as f64).abs();
    }
    acc / (traj.len() - 2) as f64
}

/// Compute the preferences of a library for a vehicle with MNL parameters `pref`.
pub fn preferences(
    lib: &TrajectoryLibrary,
    pref: Preference,
    unit: EfficiencyUnit,
    cell_size: Meters,
    epsilon: f64,
) -> Result<Preferences, LibraryError> {
    let mut out = Preferences::default();
    preferences_into(lib, pref, unit, cell_size, epsilon, &mut out)?;
    Ok(out)
}

/// As [`preferences`], into reused buffers.
pub fn preferences_into(
    lib: &TrajectoryLibrary,
    pref: Preference,
    unit: EfficiencyUnit,
    cell_size: Meters,
    epsilon: f64,
    out: &mut Preferences,
) -> Result<(), LibraryError> {
    if !(pref.alpha.is_finite() && pref.beta.is_finite()) {
        return Err(LibraryError::BadPreference);
    }
    let k = lib.len();
    if k as f64 * epsilon >= 1.0 && k > 1 {
        return Err(LibraryError::FloorInfeasible { k, epsilon });
    }
    let scale = match unit {
        EfficiencyUnit::Cells => 1.0,
        EfficiencyUnit::Meters => cell_size.0,
    };
    out.comfort.clear();
    out.efficiency.clear();
    out.cost.clear();
    out.p0.clear();
    for tr in lib.iter() {
        let a = comfort(tr);
        let s = (tr[tr.len() - 1] - tr[0]) as f64 * scale;
        out.comfort.push(a);
        out.efficiency.push(s);
        out.cost.push(a - s);
    }
    // V_n = -(alpha A_n + beta P_n); softmax with max shift.
    out.p0.extend(out.comfort.iter().zip(&out.cost).map(|(a, p)| -(pref.alpha * a + pref.beta * p)));
    let vmax = out.p0.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let mut z = 0.0;
    for v in out.p0.iter_mut() {
        *v = (*v - vmax).exp();
        z += *v;
    }
    for v in out.p0.iter_mut() {
        *v /= z;
    }
    floor_probabilities(&mut out.p0, epsilon);
    Ok(())
}

/// Floor a probability vector at `epsilon` (clip and renormalise the rest, repeatedly; see the
/// module doc). Requires `len * epsilon < 1` (or a single entry).
pub fn floor_probabilities(p: &mut [f64], epsilon: f64) {
    if p.len() <= 1 {
        p.iter_mut().for_each(|x| *x = 1.0);
        return;
    }
    let mut clipped = vec![false; p.len()];
    loop {
        let mut n_clip = 0usize;
        let mut free_mass = 0.0;
        for (x, c) in p.iter().zip(&clipped) {
            if *c {
                n_clip += 1;
            } else {
                free_mass += *x;
            }
        }
        let target = 1.0 - n_clip as f64 * epsilon;
        let f = if free_mass > 0.0 { target / free_mass } else { 0.0 };
        let mut changed = false;
        for (x, c) in p.iter_mut().zip(clipped.iter_mut()) {
            if *c {
                *x = epsilon;
            } else {
                *x *= f;
                if *x < epsilon {
                    *c = true;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_are_m_bonacci() {
        for (m, n, k) in [(2, 6, 13), (2, 10, 89), (3, 8, 81), (1, 5, 1), (2, 1, 1), (2, 2, 2), (3, 3, 4)] {
            assert_eq!(library_size_bound(m, n), k);
            assert_eq!(TrajectoryLibrary::generate(0, 100, m, n).unwrap().len() as u64, k, "m={m} n={n}");
        }
    }

    #[test]
    fn floor_respects_epsilon() {
        let mut p = vec![1.0 - 3e-9, 1e-9, 1e-9, 1e-9];
        floor_probabilities(&mut p, 1e-4);
        assert!(p.iter().all(|&x| x >= 1e-4 - 1e-15));
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn extend_through_carries_only_box_enders_out_of_the_box() {
        // From index 3, 4 points: the box is entered at 5 and left (body clear) at 7.
        let mut lib = TrajectoryLibrary::generate(3, 20, 2, 4).unwrap();
        let before: Vec<Vec<u32>> = lib.iter().map(<[u32]>::to_vec).collect();
        lib.extend_through(3, 5, 7, 20);
        assert_eq!(lib.horizon(), 7);
        assert_eq!(lib.len(), before.len());
        for (old, new) in before.iter().zip(lib.iter()) {
            assert_eq!(&new[..4], &old[..]);
            let p = old[3];
            let tail: Vec<u32> = new[4..].to_vec();
            match p {
                5 => assert_eq!(tail, vec![6, 7, 7]),
                6 => assert_eq!(tail, vec![7, 7, 7]),
                _ => assert_eq!(tail, vec![p; 3], "ends at {p}: stays"),
            }
        }
        // The path's end caps the run-through.
        let mut lib = TrajectoryLibrary::generate(4, 6, 2, 2).unwrap();
        lib.extend_through(3, 5, 9, 6);
        assert!(lib.iter().any(|t| t == [4, 5, 6, 6, 6]));
    }
}
