//! Batch input hygiene (issue 20), with the real `ceim` binary and real SUMO runs:
//! - a `--runs` beyond `MAX_RUNS` fails at once with one line naming `--runs` and the bound;
//! - `--resume` after the scenario file was edited in place is refused, naming the scenario file;
//!   so is a folder written by another ceim version; the unedited file resumes;
//! - `ceim merge` refuses shards of the same ids and parameters whose scenario content differs;
//! - `ceim batch-status` counts the rows per shard and lists the shards without a folder;
//! - a batch whose runs all failed exits non-zero, one that has ok runs exits 0;
//! - `--emit-sbatch K` prints a submit script with the batch's arguments and runs nothing (the
//!   script is run on a real Slurm by `scripts/test-slurm`).

mod support;
use support::{root, fresh_dir as tmp_dir};
use ceim::experiments::batch::{BatchSpec, MAX_RUNS};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn ceim(args: &[&str]) -> Output { Command::new(env!("CARGO_BIN_EXE_ceim")).current_dir(root()).args(args).output().unwrap() }

fn text(o: &Output) -> String { format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)) }

/// The paper's two-vehicle scenario copied to `dir/name` (net path made absolute), with `extra`
/// appended to its `[sumo]` table.
fn scenario_copy(dir: &Path, name: &str, sumo_extra: &str) -> PathBuf {
    let src = std::fs::read_to_string(root().join("scenarios/paper/two-vehicle.toml")).unwrap();
    let net = root().join("sumo-nets/lab/crossroad.net.xml");
    let old = "net = \"../../sumo-nets/lab/crossroad.net.xml\"";
    assert!(src.contains(old), "two-vehicle.toml changed its net line");
    let text = src.replace(old, &format!("net = {:?}\n{sumo_extra}", net.to_str().unwrap()));
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    f
}

#[test]
fn runs_beyond_the_bound_fail_fast() {
    let out = tmp_dir("huge");
    let o = out.join("b");
    for runs in [u64::MAX.to_string(), (MAX_RUNS + 1).to_string(), "0".to_string()] {
        let t0 = Instant::now();
        let r = ceim(&["batch", "scenarios/paper/two-vehicle.toml", "--runs", &runs, "--out", o.to_str().unwrap()]);
        let t = text(&r);
        assert!(t0.elapsed() < Duration::from_secs(5), "--runs {runs} took {:?}", t0.elapsed());
        assert_eq!(r.status.code(), Some(1), "--runs {runs}: {t}");
        assert!(t.contains(&format!("--runs {runs}")) && t.contains(&MAX_RUNS.to_string()), "{t}");
        assert_eq!(t.trim().lines().count(), 1, "one line: {t}");
        assert!(!o.exists(), "--runs {runs} created the result folder");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn edited_scenario_is_refused_by_resume_and_merge() {
    let dir = tmp_dir("edited");
    let scen = scenario_copy(&dir, "s.toml", "");
    let s = scen.to_str().unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    let shard = |out: &Path, i: &str, resume: bool| {
        let mut args = vec!["batch", s, "--runs", "2", "--seed", "3", "--jobs", "1", "--shard", i, "--out", out.to_str().unwrap()];
        if resume {
            args.push("--resume");
        }
        ceim(&args)
    };
    let r = shard(&a, "1/2", false);
    assert!(r.status.success(), "{}", text(&r));
    let spec = BatchSpec::read(&a).unwrap();
    assert_eq!(spec.scenario_sha1.len(), 40, "{spec:?}");
    assert_eq!(spec.net_sha1.len(), 40, "{spec:?}");
    assert_eq!(spec.ceim_version, env!("CARGO_PKG_VERSION"));
    // The unedited file resumes (the shard is complete: nothing to run).
    let r = shard(&a, "1/2", true);
    assert!(r.status.success(), "{}", text(&r));
    // Edit the file in place: the noise means change (the first vehicle's alpha).
    let original = std::fs::read_to_string(&scen).unwrap();
    let edited = original.replacen("start_offset_m = 0.45", "start_offset_m = 0.45\nalpha = 0.5", 1);
    assert_ne!(edited, original);
    std::fs::write(&scen, &edited).unwrap();
    let r = shard(&a, "1/2", true);
    let t = text(&r);
    assert!(!r.status.success(), "resume after an edit succeeded: {t}");
    assert!(t.contains(&format!("scenario file {s} changed")), "{t}");
    assert_eq!(t.lines().filter(|l| l.starts_with("ceim:")).count(), 1, "one error line: {t}");
    // The other shard, run with the edited file: same ids, parameters and vehicles, other content.
    let r = shard(&b, "2/2", false);
    assert!(r.status.success(), "{}", text(&r));
    let merged = dir.join("m");
    let r = ceim(&["merge", a.to_str().unwrap(), b.to_str().unwrap(), "--out", merged.to_str().unwrap()]);
    let t = text(&r);
    assert!(!r.status.success(), "merge of shards of two scenario contents succeeded: {t}");
    assert!(t.contains("holds another batch") && t.contains("changed: content SHA-1"), "{t}");
    assert!(!merged.join("runs.csv").exists());
    // batch-status refuses the mix too.
    let r = ceim(&["batch-status", dir.to_str().unwrap()]);
    assert!(!r.status.success() && text(&r).contains("another batch"), "{}", text(&r));
    // Restored: resume works again; another ceim version is refused, naming it.
    std::fs::write(&scen, &original).unwrap();
    let r = shard(&a, "1/2", true);
    assert!(r.status.success(), "{}", text(&r));
    let json = a.join("batch.json");
    let j = std::fs::read_to_string(&json).unwrap();
    std::fs::write(&json, j.replace(&format!("\"ceim_version\": \"{}\"", env!("CARGO_PKG_VERSION")), "\"ceim_version\": \"0.0.1\"")).unwrap();
    let r = shard(&a, "1/2", true);
    let t = text(&r);
    assert!(!r.status.success() && t.contains("ceim version 0.0.1 there"), "{t}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn batch_status_counts_rows_per_shard() {
    let dir = tmp_dir("status");
    let shards = dir.join("shards");
    for i in ["1/3", "3/3"] {
        let out = shards.join(format!("shard-{}", &i[..1]));
        let r = ceim(&["batch", "scenarios/paper/two-vehicle.toml", "--runs", "5", "--seed", "4", "--jobs", "1", "--shard", i, "--out", out.to_str().unwrap()]);
        assert!(r.status.success(), "{}", text(&r));
    }
    // Shard 1/3 has ids 0 and 3, shard 3/3 has id 2; shard 2/3 has no folder.
    let st = ceim::experiments::batch::status(std::slice::from_ref(&shards)).unwrap();
    assert_eq!(st.folders.iter().map(|f| (f.rows, f.expected)).collect::<Vec<_>>(), [(2, 2), (1, 1)]);
    assert_eq!(st.not_started, [2]);
    assert_eq!((st.rows(), st.expected(), st.complete()), (3, 5, false));
    // A torn last line (a shard being written) is not counted.
    let csv = shards.join("shard-1").join("runs.csv");
    let t = std::fs::read_to_string(&csv).unwrap();
    let last = t.lines().last().unwrap().to_string();
    let kept: Vec<&str> = t.lines().take(2).collect();
    std::fs::write(&csv, kept.join("\n") + "\n" + &last[..last.len() / 2]).unwrap();
    let r = ceim(&["batch-status", shards.to_str().unwrap()]);
    let t = text(&r);
    assert!(r.status.success(), "{t}");
    assert!(t.contains("shard 1/3: 1/2 rows (1 ok, 0 error)"), "{t}");
    assert!(t.contains("shard 2/3: no folder found"), "{t}");
    assert!(t.contains("shard 3/3: 1/1 rows (1 ok, 0 error), complete"), "{t}");
    assert!(t.trim_end().ends_with("total: 2/5 rows (2 ok, 0 error)"), "{t}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_batch_whose_runs_all_failed_exits_non_zero() {
    let dir = tmp_dir("allfail");
    // 0.5 s of simulated time is too short for either vehicle to cross: every run times out.
    let scen = scenario_copy(&dir, "short.toml", "max_sim_time_s = 0.5");
    let out = dir.join("b");
    let r = ceim(&["batch", scen.to_str().unwrap(), "--runs", "2", "--jobs", "1", "--out", out.to_str().unwrap()]);
    let t = text(&r);
    assert_eq!(r.status.code(), Some(1), "{t}");
    assert!(t.contains("all 2 runs failed (run 0: timeout"), "{t}");
    let (_, rows) = ceim::experiments::batch::read_dir(&out).unwrap();
    assert_eq!(rows.len(), 2);
    assert!(rows.iter().all(|r| !r.ok));
    // The same batch with the scenario's own time limit: ok runs, exit 0.
    let out2 = dir.join("ok");
    let r = ceim(&["batch", "scenarios/paper/two-vehicle.toml", "--runs", "1", "--jobs", "1", "--out", out2.to_str().unwrap()]);
    assert!(r.status.success(), "{}", text(&r));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn emit_sbatch_writes_a_submit_script_and_runs_nothing() {
    let dir = tmp_dir("emit");
    let out = dir.join("mc out");
    let o = out.to_str().unwrap();
    let r = ceim(&["batch", "scenarios/paper/two-vehicle.toml", "--runs", "10", "--seed", "7", "--no-guard", "--jobs", "2", "--out", o, "--emit-sbatch", "3"]);
    let script = String::from_utf8_lossy(&r.stdout).into_owned();
    assert!(r.status.success(), "{}", text(&r));
    assert!(!out.exists(), "--emit-sbatch ran the batch");
    let (q, logs) = (format!("'{o}'"), format!("'{o}/logs'"));
    for want in [
        format!("jid=$(sbatch --parsable --array=1-3 --cpus-per-task=2 --output={logs}/%x-%A_%a.out \"$@\" \\"),
        format!("    scripts/slurm/ceim-batch.sbatch 3 {q} scenarios/paper/two-vehicle.toml --runs 10 --seed 7 --sigma-alpha 0.5 --sigma-beta 0.5 --method ce --no-guard)"),
        format!("mjid=$(sbatch --parsable --dependency=afterok:\"$jid\" --output={logs}/%x-%j.out \"$@\" \\"),
        format!("    scripts/slurm/ceim-merge.sbatch 3 {q})"),
        format!("cd {}", root().display()),
    ] {
        assert!(script.lines().any(|l| l == want), "missing line {want:?} in:\n{script}");
    }
    let f = dir.join("submit.sh");
    std::fs::write(&f, &script).unwrap();
    let syntax = Command::new("bash").arg("-n").arg(&f).output().unwrap();
    assert!(syntax.status.success(), "{}", text(&syntax));
    // More shards than runs, or --shard with it, is refused.
    let r = ceim(&["batch", "scenarios/paper/two-vehicle.toml", "--runs", "2", "--out", o, "--emit-sbatch", "3"]);
    assert!(!r.status.success() && text(&r).contains("--emit-sbatch 3: the number of shards must be in 1..=2"), "{}", text(&r));
    let r = ceim(&["batch", "scenarios/paper/two-vehicle.toml", "--runs", "2", "--shard", "1/2", "--emit-sbatch", "2"]);
    assert!(!r.status.success(), "{}", text(&r));
    let _ = std::fs::remove_dir_all(&dir);
}
