//! The controller's safety-guard switch (`[controller] guard`, `--no-guard`) against the real SUMO
//! binary. In the paper's four-vehicle case 4 (four left turns) the NE baseline's vehicles settle on different
//! equilibria and drive into each other: with the guard off (each method's own safety) SUMO
//! reports the collision and the bodies overlap, the guard never acts and the rows say
//! `guard = false`; with the guard on (the default) the same run is collision-free because the
//! guard stopped vehicles, and the rows say `guard = true`.

mod support;
use support::{root};
use ceim::experiments::compare::runner::{compare, CompareOptions};
use ceim::experiments::compare::CompareRow;
use ceim::report::output::Summary;

fn ne_case4(guard: Option<bool>, name: &str) -> (CompareRow, Summary, String) {
    let out = std::env::temp_dir().join(format!("ceim-guard-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = CompareOptions {
        scenarios: vec![root().join("scenarios/paper/four-vehicle-4.toml")],
        methods: vec![ceim::sumo::method::MethodId::Ne],
        seeds: 1,
        out: out.clone(),
        jobs: 1,
        command: format!("test {name}"),
        interrupt: None,
        guard,
    };
    let rows = compare(&o).expect("compare");
    assert_eq!(rows.len(), 1);
    let run_dir = out.join("runs/paper-four-vehicle-4/ne").join(format!("seed-{}", rows[0].seed));
    let summary = Summary::read(&run_dir).expect("summary.json");
    let csv = std::fs::read_to_string(out.join("compare.csv")).unwrap();
    let _ = std::fs::remove_dir_all(&out);
    (rows.into_iter().next().unwrap(), summary, csv)
}

#[test]
fn guard_off_lets_the_ne_conflict_happen_guard_on_prevents_it() {
    let (off, s_off, csv_off) = ne_case4(Some(false), "off");
    assert_eq!(off.status, "ok", "{off:?}");
    assert!(!off.guard && !s_off.guard, "the flag must be recorded: {off:?}");
    assert_eq!((off.guard_interventions, off.deadlock_breaks), (0, 0), "guard off must never act: {off:?}");
    assert!(off.collisions + off.overlaps >= 1, "NE's vehicles on different equilibria collide without the guard: {off:?}");
    assert!(off.d_min_m.is_some_and(|d| d < 0.3), "{off:?}");
    assert!(csv_off.lines().nth(1).is_some_and(|l| l.contains(",false,0,0")), "{csv_off}");

    let (on, s_on, csv_on) = ne_case4(None, "on");
    assert_eq!(on.status, "ok", "{on:?}");
    assert!(on.guard && s_on.guard, "the default is the scenario's guard = true: {on:?}");
    assert!(on.guard_interventions > 0, "the guard must have stopped someone: {on:?}");
    assert_eq!((on.collisions, on.overlaps), (0, 0), "with the guard the same run is collision-free: {on:?}");
    assert!(on.d_min_m.unwrap() > off.d_min_m.unwrap());
    assert!(csv_on.lines().nth(1).is_some_and(|l| l.contains(",true,")), "{csv_on}");
}
