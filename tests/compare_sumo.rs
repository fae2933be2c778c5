//! `ceim compare` against the real SUMO binary of the project venv: every method completes the
//! paper's two-vehicle scenario; SUMO's own controls and FCFS give zero collisions on all paper
//! scenarios; `--jobs 2` gives the same rows as `--jobs 1` apart from the timing column (a row
//! depends only on scenario, method and seed: no planner stage reads the clock, and every run
//! has its own SUMO on a port no other live run of the process holds, checked to be that SUMO).

mod support;
use support::{root};
use ceim::experiments::compare::runner::{compare, CompareOptions};
use ceim::experiments::compare::CompareRow;
use ceim::sumo::method::MethodId;

fn opts(name: &str, scenarios: &[&str], methods: &[&str], seeds: u32, jobs: usize) -> CompareOptions {
    let out = std::env::temp_dir().join(format!("ceim-compare-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    CompareOptions {
        scenarios: scenarios.iter().map(|s| root().join("scenarios/paper").join(format!("{s}.toml"))).collect(),
        methods: methods.iter().map(|s| s.parse().expect("method")).collect(),
        seeds,
        out,
        jobs,
        command: format!("test {name}"),
        interrupt: None,
        guard: None,
    }
}

fn show(rows: &[CompareRow]) -> String {
    rows.iter().map(|r| format!("{}/{}/{}: {} t={:?} d={:?} coll={}", r.scenario, r.method, r.seed, r.status, r.t_total_s, r.d_min_m, r.collisions)).collect::<Vec<_>>().join("\n")
}

#[test]
fn every_method_completes_the_two_vehicle_scenario() {
    let all: Vec<&str> = MethodId::ALL.iter().map(|m| m.name()).collect();
    let o = opts("all", &["two-vehicle"], &all, 1, 2);
    let rows = compare(&o).expect("compare");
    assert_eq!(rows.len(), MethodId::ALL.len());
    for r in &rows {
        assert_eq!(r.status, "ok", "{}", show(&rows));
        assert!(r.t_total_s.is_some_and(|t| t > 0.0) && r.d_min_m.is_some(), "{}", show(&rows));
        assert!(r.mean_delay_s.is_some(), "tripinfo delay missing: {}", show(&rows));
        if r.method.starts_with("sumo-") {
            assert_eq!(r.planning_hz, 0.0);
        } else {
            assert!(r.planning_hz > 0.0);
        }
    }
    // The outputs exist and the CSV has the contract's header.
    let csv = std::fs::read_to_string(o.out.join("compare.csv")).unwrap();
    assert!(csv.starts_with("scenario,method,seed,status,t_total_s,d_min_m,brakes_total,collisions,planner_capacity_hz,mean_delay_s,overlaps,guard,guard_interventions,deadlock_breaks,max_jerk_mps3,occupancy_violations\n"), "{csv}");
    let table = std::fs::read_to_string(o.out.join("table.md")).unwrap();
    assert!(table.contains("| t_total (s) |") && table.contains("| w_s |"));
    for f in ["weights.svg", "metrics.svg", "space_time/two-vehicle-ne.svg", "space_time/two-vehicle-sumo-tls-static.svg"] {
        assert!(o.out.join(f).exists(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&o.out);
}

#[test]
fn sumo_controls_and_fcfs_never_collide_on_the_paper_scenarios() {
    let methods = ["fcfs", "sumo-priority", "sumo-right-before-left", "sumo-allway-stop", "sumo-tls-static", "sumo-tls-actuated"];
    let scen = ["two-vehicle", "four-vehicle-1", "four-vehicle-2", "four-vehicle-3", "four-vehicle-4"];
    let o = opts("safe", &scen, &methods, 1, 2);
    let rows = compare(&o).expect("compare");
    assert_eq!(rows.len(), methods.len() * scen.len());
    for r in &rows {
        assert_eq!((r.status.as_str(), r.collisions), ("ok", 0), "{}", show(&rows));
    }
    let _ = std::fs::remove_dir_all(&o.out);
}

#[test]
fn two_jobs_give_the_rows_of_one_job() {
    let methods = ["ce", "fcfs", "ne", "mpc", "sumo-priority"];
    let strip = |rows: Vec<CompareRow>| rows.into_iter().map(|mut r| { r.planning_hz = 0.0; r }).collect::<Vec<_>>();
    let a = opts("jobs1", &["two-vehicle"], &methods, 2, 1);
    let b = opts("jobs2", &["two-vehicle"], &methods, 2, 2);
    let ra = strip(compare(&a).expect("jobs 1"));
    let rb = strip(compare(&b).expect("jobs 2"));
    assert_eq!(ra.len(), 10);
    // On a mismatch, name the runs that differ (and keep both folders for a look).
    let diff: Vec<String> = ra.iter().zip(&rb).filter(|(x, y)| x != y).map(|(x, y)| format!("jobs 1: {x:?}\njobs 2: {y:?}")).collect();
    assert!(diff.is_empty(), "rows differ (folders {} and {} kept):\n{}", a.out.display(), b.out.display(), diff.join("\n"));
    assert_eq!(ra, rb);
    let _ = std::fs::remove_dir_all(&a.out);
    let _ = std::fs::remove_dir_all(&b.out);
}
