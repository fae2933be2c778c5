//! Decomposition and trajectory grouping of the CE solver: independent groups of vehicles solve
//! separately, vehicles without risk points keep `p0`, and the exact reduction (one variable per
//! group of trajectories with the same risk-point membership) evaluates like the full problem.

use ceim::core::ce::gen::{generate, GenParams, Regime};
use ceim::core::ce::{CeInstance, CeOptions, CeSolver, CeVehicle, Problem, Work};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `a`, then `b` with shifted vehicle indices, then one vehicle sharing no risk point.
fn disjoint_union(a: &CeInstance, b: &CeInstance) -> CeInstance {
    let mut u = a.clone();
    let off = a.vehicles.len();
    u.vehicles.extend(b.vehicles.iter().cloned());
    for rp in &b.risk_points {
        let mut rp = rp.clone();
        rp.members.iter_mut().for_each(|m| m.vehicle += off);
        u.risk_points.push(rp);
    }
    u.vehicles.push(CeVehicle { id: "alone".into(), p0: vec![0.5, 0.3, 0.2], s: vec![3.0, 2.0, 1.0] });
    u
}

#[test]
fn components_solve_separately_and_isolated_vehicles_keep_p0() {
    for regime in [Regime::Cells, Regime::Metres] {
        let a = generate(&GenParams { vehicles: 3, trajectories: 13, regime, seed: 5 });
        let b = generate(&GenParams { vehicles: 2, trajectories: 21, regime, seed: 6 });
        let u = disjoint_union(&a, &b);
        let mut pb = Problem::default();
        pb.compile_from(&u).unwrap();
        let comps = pb.components();
        assert_eq!(comps, vec![vec![0, 1, 2], vec![3, 4]]);
        let mut solver = CeSolver::new(CeOptions::default()).unwrap();
        let sa = solver.solve(&a, None).unwrap();
        let sb = solver.solve(&b, None).unwrap();
        let su = solver.solve(&u, None).unwrap();
        let f = sa.objective + sb.objective;
        assert!((su.objective - f).abs() <= 1e-12 * f.max(1.0), "{} vs {f}", su.objective);
        assert!((su.objective_at_p0 - sa.objective_at_p0 - sb.objective_at_p0).abs() <= 1e-12);
        let sep: Vec<&Vec<f64>> = sa.p.iter().chain(sb.p.iter()).collect();
        for (i, row) in sep.iter().enumerate() {
            assert_eq!(&su.p[i], *row, "vehicle {i}");
        }
        assert_eq!(su.p[5], u.vehicles[5].p0);
        assert_eq!(su.ce_slack[5], 0.0);
        assert!(su.ce_slack.iter().all(|&g| g >= -1e-7));
    }
}

#[test]
fn reduction_evaluates_like_the_full_problem() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (mut w, mut wr) = (Work::default(), Work::default());
    let (mut g, mut gr) = (Vec::new(), Vec::new());
    for (n, k, seed) in [(2usize, 13usize, 1u64), (4, 89, 2), (5, 21, 3)] {
        let inst = generate(&GenParams { vehicles: n, trajectories: k, regime: Regime::Metres, seed });
        let mut pb = Problem::default();
        pb.compile_from(&inst).unwrap();
        let veh: Vec<usize> = (0..n).collect();
        let (rpb, red) = pb.reduce(&veh);
        assert!(rpb.dim() < pb.dim(), "{} groups for {} trajectories", rpb.dim(), pb.dim());
        // The reduced p0 (group totals on the representatives) is feasible with the same
        // objective and no smaller slacks.
        let f0 = pb.eval(&pb.p0, &mut w, &mut g);
        let fr0 = rpb.eval(&rpb.p0, &mut wr, &mut gr);
        assert!((f0 - fr0).abs() <= 1e-12 * f0.max(1.0));
        assert!(gr.iter().all(|&s| s >= -1e-12), "{gr:?}");
        for _ in 0..5 {
            // Random reduced point on the reduced simplices.
            let mut y = vec![0.0; rpb.dim()];
            for i in 0..rpb.nv {
                let (lo, hi) = (rpb.off[i], rpb.off[i + 1]);
                let room = rpb.row_tot[i] - (hi - lo) as f64 * rpb.eps;
                let r: Vec<f64> = (lo..hi).map(|_| rng.random_range(0.0..1.0f64).powi(3)).collect();
                let t: f64 = r.iter().sum();
                for (g, v) in (lo..hi).zip(r) {
                    y[g] = rpb.eps + room * v / t;
                }
            }
            let mut x = pb.p0.clone();
            red.expand(&y, pb.eps, &mut x);
            for i in 0..n {
                let s: f64 = x[pb.off[i]..pb.off[i + 1]].iter().sum();
                assert!((s - 1.0).abs() < 1e-12);
            }
            let f = pb.eval(&x, &mut w, &mut g);
            let fr = rpb.eval(&y, &mut wr, &mut gr);
            assert!((f - fr).abs() <= 1e-12 * f.max(1.0), "{f} vs {fr}");
            for (a, b) in g.iter().zip(&gr) {
                assert!((a - b).abs() <= 1e-10 * a.abs().max(1.0), "{a} vs {b}");
            }
            // Projecting back gives the same reduced point.
            let mut y2 = Vec::new();
            red.project(&x, pb.eps, &mut y2);
            for (a, b) in y.iter().zip(&y2) {
                assert!((a - b).abs() < 1e-12);
            }
        }
    }
}
