//! Exact certificate that a point is a global minimum: no vertex of the product of (floored)
//! simplices has a lower objective.
//!
//! The objective `sum_m prod_{e in m} P_e` is affine in each vehicle's row (every risk point
//! holds a vehicle at most once), so over the product of the vehicles' floored simplices (the
//! feasible set without the CE constraints) its minimum sits at a product of vertices: one
//! trajectory per vehicle at `row_tot - (k-1) eps`, the others at `eps`. If no such vertex lies
//! below a CE-feasible point's objective, that point is a global minimum of the CE problem too,
//! and the interior-point phase cannot improve on it.
//!
//! [`VertexBound::certify`] proves "no vertex below `target`" by depth-first branch and bound
//! over the vehicles: a partial assignment's bound puts every unassigned member sum at its
//! smallest value over the vehicle's simplex (`mem_c + |I| eps`, or the whole row total if the
//! member holds all of the vehicle's trajectories), a valid lower bound because all member sums
//! are non-negative. The search stops at the first vertex below `target` (refuted: the instance
//! needs the other phases) or when its node limit is reached (undecided).

use super::problem::Problem;

/// What [`VertexBound::certify`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Certificate {
    /// Every vertex has an objective `>= target`.
    Proved,
    /// A vertex below `target` exists.
    Refuted,
    /// The node limit was reached first.
    Undecided,
}

/// Storage of the branch and bound, reused between problems.
#[derive(Debug, Clone, Default)]
pub struct VertexBound {
    /// Vehicles in branching order.
    order: Vec<usize>,
    /// Current value of each member sum (assigned, or its smallest value).
    val: Vec<f64>,
    /// Smallest value of each member sum over its vehicle's simplex.
    low: Vec<f64>,
    /// Per depth: the children (vertex, bound) still to visit, best first.
    stack: Vec<Vec<(usize, f64)>>,
    /// Per vehicle at the current node: the sum, over its members holding trajectory `n`,
    /// of the product of the other members' values.
    gain: Vec<f64>,
    /// Nodes expanded by the last call.
    pub nodes: u64,
}

impl VertexBound {
    /// Is every vertex's objective `>= target`? At most `limit` nodes are expanded (one node:
    /// one vehicle's vertices scored given the assignment above it, about one evaluation of
    /// the pure search); [`VertexBound::nodes`] holds the count.
    pub fn certify(&mut self, pb: &Problem, target: f64, limit: u64) -> Certificate {
        self.nodes = 0;
        let nv = pb.nv;
        let ne = pb.n_mem();
        self.low.clear();
        for e in 0..ne {
            let i = pb.mem_vehicle[e];
            let (len, k) = (pb.tr(e).len(), pb.off[i + 1] - pb.off[i]);
            self.low.push(pb.mem_c[e] + if len == k { pb.row_tot[i] } else { len as f64 * pb.eps });
        }
        self.val.clear();
        self.val.extend_from_slice(&self.low);
        let root = self.bound_all(pb);
        if root >= target {
            return Certificate::Proved;
        }
        // Most connected vehicles first: their choice moves the bound most.
        self.order.clear();
        self.order.extend(0..nv);
        self.order.sort_by_key(|&i| (std::cmp::Reverse(pb.vmem(i).len()), i));
        self.stack.resize_with(nv, Vec::new);
        let mut depth = 0usize;
        self.expand(pb, depth, root, target);
        loop {
            // Next child at this depth, or back up.
            let Some((n, b)) = self.stack[depth].pop() else {
                if depth == 0 {
                    return Certificate::Proved;
                }
                depth -= 1;
                let i = self.order[depth];
                for &e in pb.vmem(i) {
                    self.val[e] = self.low[e];
                }
                continue;
            };
            let i = self.order[depth];
            self.assign(pb, i, n);
            if depth + 1 == nv {
                // A vertex below the target (its bound is its objective).
                if b < target {
                    return Certificate::Refuted;
                }
                for &e in pb.vmem(i) {
                    self.val[e] = self.low[e];
                }
                continue;
            }
            if self.nodes >= limit {
                return Certificate::Undecided;
            }
            depth += 1;
            self.expand(pb, depth, b, target);
        }
    }

    /// Objective with every member sum at `val` (from scratch).
    fn bound_all(&self, pb: &Problem) -> f64 {
        (0..pb.n_rp()).map(|m| pb.rp_members(m).map(|e| self.val[e]).product::<f64>()).sum()
    }

    /// Vehicle `i` on vertex `n`: its member sums.
    fn assign(&mut self, pb: &Problem, i: usize, n: usize) {
        let g = pb.off[i] + n;
        let k = pb.off[i + 1] - pb.off[i];
        let big = pb.row_tot[i] - (k - 1) as f64 * pb.eps;
        for &e in pb.vmem(i) {
            let tr = pb.tr(e);
            let len = tr.len() as f64;
            self.val[e] = pb.mem_c[e] + if tr.contains(&g) { big + (len - 1.0) * pb.eps } else { len * pb.eps };
        }
    }

    /// Score the vertices of the vehicle at `depth` (node bound `b`): children below `target`,
    /// pushed so that the best is popped first.
    fn expand(&mut self, pb: &Problem, depth: usize, b: f64, target: f64) {
        self.nodes += 1;
        let i = self.order[depth];
        let (lo, hi) = (pb.off[i], pb.off[i + 1]);
        let k = hi - lo;
        let big = pb.row_tot[i] - (k - 1) as f64 * pb.eps;
        self.gain.clear();
        self.gain.resize(k, 0.0);
        for &e in pb.vmem(i) {
            let tr = pb.tr(e);
            if tr.len() == k {
                continue; // the member sum is the whole row at every vertex
            }
            let rest: f64 = pb.rp_members(pb.mem_rp[e]).filter(|&a| a != e).map(|a| self.val[a]).product();
            for &g in tr {
                self.gain[g - lo] += rest;
            }
        }
        let st = &mut self.stack[depth];
        st.clear();
        for (n, &r) in self.gain.iter().enumerate() {
            let cb = b + (big - pb.eps) * r;
            if cb < target {
                st.push((n, cb));
            }
        }
        // Popped from the back: highest bound first in the vector; ties by index (deterministic).
        st.sort_by(|a, c| c.1.total_cmp(&a.1).then(c.0.cmp(&a.0)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::ce::gen::{generate, GenParams, Regime};
    use crate::core::ce::Work;

    /// The smallest objective over all vertices, by enumeration.
    fn brute_min(pb: &Problem) -> f64 {
        let mut x = pb.p0.clone();
        let mut w = Work::default();
        let ks: Vec<usize> = (0..pb.nv).map(|i| pb.off[i + 1] - pb.off[i]).collect();
        let mut idx = vec![0usize; pb.nv];
        let mut best = f64::INFINITY;
        loop {
            for i in 0..pb.nv {
                pb.set_pure(&mut x, i, idx[i]);
            }
            best = best.min(pb.objective(&x, &mut w));
            let mut c = 0;
            loop {
                if c == pb.nv {
                    return best;
                }
                idx[c] += 1;
                if idx[c] < ks[c] {
                    break;
                }
                idx[c] = 0;
                c += 1;
            }
        }
    }

    #[test]
    fn certifies_exactly_the_vertex_minimum() {
        for seed in 0..12u64 {
            for regime in [Regime::Cells, Regime::Metres] {
                let inst = generate(&GenParams { vehicles: 3 + (seed as usize % 2), trajectories: 5, regime, seed });
                let mut pb = Problem::default();
                pb.compile_from(&inst).unwrap();
                let comps = pb.components();
                let Some(c) = comps.first() else { continue };
                let (r, _) = pb.reduce(c);
                let vmin = brute_min(&r);
                let mut vb = VertexBound::default();
                assert_eq!(vb.certify(&r, vmin * (1.0 - 1e-9), u64::MAX), Certificate::Proved, "seed {seed}");
                assert_eq!(vb.certify(&r, vmin * (1.0 + 1e-9), u64::MAX), Certificate::Refuted, "seed {seed}");
                assert_eq!(vb.certify(&r, vmin * (1.0 + 1e-9), 1), Certificate::Undecided, "seed {seed}");
            }
        }
    }
}
