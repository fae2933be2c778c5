use super::*;
use crate::config::Scenario;
use crate::sumo::method::MethodId;

fn base() -> Scenario {
    let mut s = Scenario::default();
    for id in ["a", "b"] {
        s.vehicles.push(crate::config::VehicleSpec {
            id: id.into(),
            approach: crate::core::settings::Approach::West,
            turn: crate::core::settings::Turn::Straight,
            lane: 0,
            start_offset_m: crate::core::units::Meters(0.5),
            depart_s: Default::default(),
            depart_speed_mps: Default::default(),
            alpha: 0.0,
            beta: 1.0,
            vtype: "car".into(),
        });
    }
    s
}

#[test]
fn draws_depend_on_seed_and_id_only() {
    let n = Noise::new(0.5, 0.5).unwrap();
    let b = base();
    assert_eq!(draw(&b, 7, 3, n), draw(&b, 7, 3, n));
    assert_ne!(draw(&b, 7, 3, n), draw(&b, 7, 4, n));
    assert_ne!(draw(&b, 8, 3, n), draw(&b, 7, 3, n));
    for i in 0..500 {
        let d = draw(&b, 1, i, n);
        assert!(d.prefs.iter().all(|p| p.beta >= 0.0 && p.alpha.is_finite()));
        assert!(d.seed < (1 << 31));
    }
    let zero = draw(&b, 1, 0, Noise::new(0.0, 0.0).unwrap());
    assert!(zero.prefs.iter().all(|p| p.alpha == 0.0 && p.beta == 1.0));
}

#[test]
fn noise_has_the_asked_spread() {
    let b = base();
    let n = Noise::new(0.5, 0.0).unwrap();
    let xs: Vec<f64> = (0..4000).map(|i| draw(&b, 3, i, n).prefs[0].alpha).collect();
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
    assert!(m.abs() < 0.03 && (sd - 0.5).abs() < 0.03, "mean {m} sd {sd}");
}

#[test]
fn shards_partition_the_ids() {
    let s: Shard = "2/3".parse().unwrap();
    assert_eq!((0..9).filter(|i| s.contains(*i)).collect::<Vec<_>>(), vec![1, 4, 7]);
    for bad in ["0/2", "3/2", "1/0", "x", "1/2/3"] {
        assert!(bad.parse::<Shard>().is_err(), "{bad}");
    }
}

#[test]
fn shard_ids_are_computed_not_listed() {
    let opts = |runs: u64, shard: Option<Shard>| BatchOptions {
        scenario: PathBuf::from("x.toml"),
        runs,
        noise: Noise::new(0.5, 0.5).unwrap(),
        method: MethodId::Ce,
        seed: 1,
        jobs: 1,
        out: PathBuf::from("unused"),
        resume: false,
        shard,
        no_safety_layer: false,
        no_guard: false,
        keep_runs: false,
        interrupt: None,
    };
    let b = base();
    for runs in [1u64, 2, 7, 8, 9] {
        for k in 1..=5u64 {
            for i in 1..=k {
                let spec = spec_for(&opts(runs, Some(Shard { index: i, count: k })), &b);
                let brute: Vec<u64> = (0..runs).filter(|id| id % k == i - 1).collect();
                assert_eq!(spec.ids().collect::<Vec<_>>(), brute, "{runs} runs, shard {i}/{k}");
                assert_eq!(spec.len(), brute.len() as u64);
                assert_eq!(spec.nth_id(spec.len()), None);
                assert!((0..runs + 3).all(|id| spec.contains(id) == brute.contains(&id)));
            }
        }
    }
    // The bound: MAX_RUNS passes the check, one more does not, and neither builds an id list.
    assert!(opts(MAX_RUNS, None).validate().is_ok());
    for bad in [0, MAX_RUNS + 1, u64::MAX] {
        let e = opts(bad, None).validate().unwrap_err().to_string();
        assert!(e.starts_with(&format!("--runs {bad}: must be in 1..={MAX_RUNS}")), "{e}");
    }
    let big = spec_for(&opts(MAX_RUNS, Some(Shard { index: 3, count: 4 })), &b);
    assert_eq!((big.len(), big.nth_id(big.len() - 1)), (MAX_RUNS / 4, Some(MAX_RUNS - 2)));
}

#[test]
fn spec_diff_names_the_changed_scenario_content() {
    let opts = BatchOptions {
        scenario: PathBuf::from("s.toml"),
        runs: 4,
        noise: Noise::new(0.5, 0.5).unwrap(),
        method: MethodId::Ce,
        seed: 1,
        jobs: 1,
        out: PathBuf::from("unused"),
        resume: false,
        shard: None,
        no_safety_layer: false,
        no_guard: false,
        keep_runs: false,
        interrupt: None,
    };
    let a = BatchSpec { scenario_sha1: "a".repeat(40), net_sha1: "c".repeat(40), ..spec_for(&opts, &base()) };
    let b = BatchSpec { scenario_sha1: "b".repeat(40), ..a.clone() };
    assert!(!a.same_batch(&b));
    assert_eq!(diff(&a, &b), "scenario file s.toml changed: content SHA-1 aaaaaaaaaaaa there, bbbbbbbbbbbb here");
    let old = BatchSpec { scenario_sha1: String::new(), ..a.clone() };
    assert!(diff(&old, &a).contains("not recorded there"));
    let v = BatchSpec { ceim_version: "9.9.9".into(), ..a.clone() };
    assert_eq!(diff(&v, &a), format!("ceim version 9.9.9 there, {} here", env!("CARGO_PKG_VERSION")));
    assert!(a.same_batch(&BatchSpec { shard: Some(Shard { index: 1, count: 2 }), ..a.clone() }));
}

#[test]
fn record_round_trips_through_csv() {
    let r = RunRecord {
        run_id: 4,
        seed: 123,
        method: "ce".into(),
        ok: false,
        t_total_s: Some(6.25),
        d_min_m: None,
        brakes_total: Some(3),
        collisions: 1,
        overlaps: 0,
        planner_capacity_hz: 12.5,
        wall_s: 0.1 + 0.2,
        guard: false,
        guard_interventions: 7,
        deadlock_breaks: 1,
        max_jerk_mps3: 0.0,
        vehicles: vec![VehicleRecord { alpha: -0.1, beta: 1.0000000000000002, brakes: Some(1) }, VehicleRecord { alpha: 0.0, beta: 0.5, brakes: None }],
        message: "sumo_died: x, \"y\"\nlast line".into(),
    };
    let line = csv_line(&r.fields());
    assert_eq!(line.iter().filter(|b| **b == b'\n').count(), 1);
    let mut rd = csv::ReaderBuilder::new().has_headers(false).from_reader(&line[..]);
    let rec = rd.records().next().unwrap().unwrap();
    let back = RunRecord::parse(&rec, 2).unwrap();
    assert_eq!(back.message, "sumo_died: x, \"y\" | last line");
    assert_eq!(RunRecord { message: back.message.clone(), ..r }, back);
}

#[test]
fn finished_runs_file_is_in_run_id_order() {
    let dir = std::env::temp_dir().join(format!("ceim-batch-sorted-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let b = base();
    let opts = BatchOptions {
        scenario: PathBuf::from("x.toml"),
        runs: 3,
        noise: Noise::new(0.5, 0.5).unwrap(),
        method: MethodId::Ce,
        seed: 1,
        jobs: 2,
        out: dir.clone(),
        resume: false,
        shard: None,
        no_safety_layer: false,
        no_guard: false,
        keep_runs: false,
        interrupt: None,
    };
    let spec = spec_for(&opts, &b);
    let (mut f, _) = RunsFile::open(&dir, &spec, false).unwrap();
    let rec = |id: u64| RunRecord {
        run_id: id,
        seed: id,
        method: "ce".into(),
        ok: true,
        t_total_s: Some(1.0),
        d_min_m: Some(0.5),
        brakes_total: Some(0),
        collisions: 0,
        overlaps: 0,
        planner_capacity_hz: 1.0,
        wall_s: 1.0,
        guard: true,
        guard_interventions: 0,
        deadlock_breaks: 0,
        max_jerk_mps3: 0.0,
        vehicles: vec![VehicleRecord { alpha: 0.0, beta: 1.0, brakes: Some(0) }; 2],
        message: String::new(),
    };
    // Completion order of two workers.
    let recs = [rec(2), rec(0), rec(1)];
    for r in &recs {
        f.append(r).unwrap();
    }
    f.finish_sorted(&spec, &recs).unwrap();
    let text = std::fs::read_to_string(dir.join(RUNS_CSV)).unwrap();
    let ids: Vec<&str> = text.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(ids, ["0", "1", "2"]);
    let (rows, _) = read_runs(&dir.join(RUNS_CSV), &spec).unwrap();
    assert_eq!(rows, [rec(0), rec(1), rec(2)]);
    assert!(!dir.join("runs.csv.tmp").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn histogram_shares() {
    let mk = |b: u32, ok: bool| RunRecord {
        run_id: 0,
        seed: 0,
        method: "ce".into(),
        ok,
        t_total_s: None,
        d_min_m: None,
        brakes_total: Some(b),
        collisions: 0,
        overlaps: 0,
        planner_capacity_hz: 0.0,
        wall_s: 0.0,
        guard: true,
        guard_interventions: 0,
        deadlock_breaks: 0,
        max_jerk_mps3: 0.0,
        vehicles: vec![],
        message: String::new(),
    };
    let rs = vec![mk(0, true), mk(1, true), mk(2, true), mk(5, true), mk(0, false)];
    let h = Histogram::of(&rs);
    assert_eq!(h.counts, vec![1, 1, 1, 0, 0, 1]);
    assert_eq!(h.shares(), [0.25, 0.5, 0.25]);
}
