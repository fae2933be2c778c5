//! The CE solver's work budget (`CeOptions::work_budget`, `[planner] ce_budget`): when it runs
//! out the solver returns a verified point (feasible, never worse than `p0`) with status
//! `budget`, deterministically; without it the status is never `budget`.

use ceim::core::ce::gen::{generate, GenParams, Regime};
use ceim::core::ce::{CeInstance, CeOptions, CeSolution, CeSolver, CeStatus};
use ceim::core::settings::PlannerSettings;

fn dense(n: usize, k: usize) -> CeInstance {
    generate(&GenParams { vehicles: n, trajectories: k, regime: Regime::Metres, seed: 1000 + n as u64 * 10 + k as u64 })
}

fn solve(inst: &CeInstance, budget: u64) -> (CeSolution, u64) {
    let mut s = CeSolver::new(CeOptions { work_budget: budget, ..CeOptions::default() }).unwrap();
    let sol = s.solve(inst, None).unwrap();
    (sol, s.last_work())
}

fn assert_feasible(inst: &CeInstance, sol: &CeSolution) {
    for (i, row) in sol.p.iter().enumerate() {
        let s: f64 = row.iter().sum();
        assert!((s - 1.0).abs() <= 1e-9, "vehicle {i} sums to {s}");
        assert!(row.iter().all(|&q| q >= inst.epsilon - 1e-9), "vehicle {i} below the floor");
    }
    assert!(sol.ce_slack.iter().all(|&g| g >= -1e-7), "slacks {:?}", sol.ce_slack);
    assert!(sol.objective <= sol.objective_at_p0, "{} > p0's {}", sol.objective, sol.objective_at_p0);
}

#[test]
fn exhausted_budget_returns_a_feasible_point_and_says_so() {
    let inst = dense(16, 13);
    let (full, full_work) = solve(&inst, u64::MAX);
    assert_ne!(full.status, CeStatus::Budget);
    assert!(full_work > 400, "the full solve did only {full_work} evaluations");
    for budget in [1u64, 10, 100, 400, full_work / 2] {
        let (sol, work) = solve(&inst, budget);
        assert_eq!(sol.status, CeStatus::Budget, "budget {budget}");
        assert_feasible(&inst, &sol);
        // The budget is respected up to the one search step or interior-point iteration that
        // crosses it.
        assert!(work <= budget + 2000, "budget {budget}: {work} evaluations");
        if budget >= 400 {
            assert!(sol.objective < sol.objective_at_p0, "budget {budget}: no gain over p0");
        }
    }
    // A budget the solve does not reach changes nothing.
    let (same, _) = solve(&inst, full_work + 1);
    assert_eq!(same, full);
    // The JSON name of the status.
    assert_eq!(serde_json::to_string(&CeStatus::Budget).unwrap(), "\"budget\"");
}

#[test]
fn budgeted_solves_are_deterministic() {
    for (n, k) in [(8usize, 34usize), (16, 13), (32, 13)] {
        let inst = dense(n, k);
        let (a, wa) = solve(&inst, 700);
        let (b, wb) = solve(&inst, 700);
        assert_eq!(a, b, "{n} x {k}");
        assert_eq!(wa, wb);
        // A reused solver gives the same as a fresh one.
        let mut s = CeSolver::new(CeOptions { work_budget: 700, ..CeOptions::default() }).unwrap();
        let _ = s.solve(&dense(4, 13), None).unwrap();
        assert_eq!(s.solve(&inst, None).unwrap(), a, "{n} x {k}, reused solver");
        assert_feasible(&inst, &a);
    }
}

#[test]
fn zero_budget_is_rejected_and_the_planner_setting_is_checked() {
    let e = CeSolver::new(CeOptions { work_budget: 0, ..CeOptions::default() }).unwrap_err();
    assert!(e.to_string().contains("work_budget"), "{e}");
    let bad = PlannerSettings { ce_budget: 50, ..PlannerSettings::default() };
    let e = bad.validate("planner").unwrap_err();
    assert!(e.to_string().contains("planner.ce_budget"), "{e}");
    assert!(PlannerSettings { ce_budget: 0, ..PlannerSettings::default() }.validate("planner").is_ok());
    assert!(PlannerSettings::default().validate("planner").is_ok());
}
