//! Property tests of the CE solver on random small instances: never worse than p0, always
//! feasible to the format's tolerances, deterministic, and warm starts are safe.

use ceim::core::ce::gen::{generate, GenParams, Regime};
use ceim::core::ce::{CeInstance, CeOptions, CeSolution, CeSolver, CeStatus};
use proptest::prelude::*;

fn check(inst: &CeInstance, sol: &CeSolution) {
    assert!(sol.objective <= sol.objective_at_p0 + 1e-15);
    for (i, row) in sol.p.iter().enumerate() {
        assert_eq!(row.len(), inst.vehicles[i].p0.len());
        let s: f64 = row.iter().sum();
        assert!((s - 1.0).abs() <= 1e-9, "vehicle {i} sums to {s}");
        assert!(row.iter().all(|&q| q >= inst.epsilon - 1e-9));
    }
    assert!(sol.ce_slack.iter().all(|&g| g >= -1e-7), "{:?}", sol.ce_slack);
    if sol.status == CeStatus::FallbackP0 {
        assert_eq!(sol.p.iter().flatten().cloned().collect::<Vec<_>>(),
                   inst.vehicles.iter().flat_map(|v| v.p0.clone()).collect::<Vec<_>>());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    #[test]
    fn feasible_never_worse_deterministic(n in 1usize..6, k in 1usize..9, metres in any::<bool>(), seed in 0u64..10_000, eps_exp in 3i32..7) {
        let mut inst = generate(&GenParams { vehicles: n, trajectories: k, regime: if metres { Regime::Metres } else { Regime::Cells }, seed });
        // Random floor below the generated p0's minimum.
        inst.epsilon = 10f64.powi(-eps_exp).min(inst.epsilon);
        let mut solver = CeSolver::new(CeOptions::default()).unwrap();
        let a = solver.solve(&inst, None).unwrap();
        check(&inst, &a);
        // Same answer from a fresh solver and from the reused one.
        let b = CeSolver::new(CeOptions::default()).unwrap().solve(&inst, None).unwrap();
        prop_assert_eq!(&a, &b);
        let c = solver.solve(&inst, None).unwrap();
        prop_assert_eq!(&a, &c);
        // A warm start (even a bad one) never hurts feasibility.
        let warm: Vec<Vec<f64>> = inst.vehicles.iter().map(|v| { let mut r = vec![inst.epsilon; v.p0.len()]; r[0] = 1.0 - (v.p0.len() as f64 - 1.0) * inst.epsilon; r }).collect();
        let d = solver.solve(&inst, Some(&warm)).unwrap();
        check(&inst, &d);
        let e = solver.solve(&inst, Some(&a.p)).unwrap();
        check(&inst, &e);
        prop_assert!(e.objective <= a.objective + 1e-12);
        // An iteration budget keeps the guarantees; a zero budget is the pure search alone.
        for budget in [0usize, 7] {
            let opt = CeOptions { ipm_iteration_budget: budget, ..CeOptions::default() };
            let f = CeSolver::new(opt).unwrap().solve(&inst, None).unwrap();
            check(&inst, &f);
            if budget == 0 {
                let g = CeSolver::new(CeOptions { use_ipm: false, ..CeOptions::default() }).unwrap().solve(&inst, None).unwrap();
                prop_assert_eq!(&f, &g);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, .. ProptestConfig::default() })]
    /// Skipping the interior-point phase on a certified pure result (`skip_gap`) loses at most
    /// `skip_gap * f(p0)` against always running it.
    #[test]
    fn gap_skip_is_certified(n in 2usize..7, k in 3usize..14, metres in any::<bool>(), seed in 0u64..10_000) {
        let inst = generate(&GenParams { vehicles: n, trajectories: k, regime: if metres { Regime::Metres } else { Regime::Cells }, seed });
        let opt = CeOptions::default();
        let a = CeSolver::new(opt).unwrap().solve(&inst, None).unwrap();
        let b = CeSolver::new(CeOptions { skip_gap: 0.0, ..opt }).unwrap().solve(&inst, None).unwrap();
        check(&inst, &a);
        check(&inst, &b);
        prop_assert!(a.objective <= b.objective + opt.skip_gap * a.objective_at_p0 + 1e-12, "{} vs {}", a.objective, b.objective);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    /// The vertex certificate (`certify_nodes`) skips the interior-point phase only at a global
    /// minimum: the objective never exceeds the one of a solve without it (beyond rounding), and
    /// a certified solve is `optimal`.
    #[test]
    fn vertex_certificate_loses_nothing(n in 2usize..6, k in 2usize..14, metres in any::<bool>(), seed in 0u64..10_000) {
        let inst = generate(&GenParams { vehicles: n, trajectories: k, regime: if metres { Regime::Metres } else { Regime::Cells }, seed });
        let a = CeSolver::new(CeOptions::default()).unwrap().solve(&inst, None).unwrap();
        let b = CeSolver::new(CeOptions { certify_nodes: 0, ..CeOptions::default() }).unwrap().solve(&inst, None).unwrap();
        check(&inst, &a);
        check(&inst, &b);
        prop_assert!(a.objective <= b.objective + 1e-11 * b.objective.abs(), "{} vs {}", a.objective, b.objective);
    }
}
