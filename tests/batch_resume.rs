//! Real-SUMO batch reliability: SIGKILL mid-batch leaves no SUMO process behind; a torn last row, then `--resume` gives
//! exactly N well-formed rows with ids 0..N once each; `merge` catches missing and doubled ids;
//! `histogram.csv` counts equal `runs.csv`.

mod support;
use support::{root, tmp_dir};
use ceim::experiments::batch::{merge, read_dir, BatchError, RUNS_CSV};
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const N: u64 = 5;

fn cmd(out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ceim"));
    c.current_dir(root())
        .args(["batch", "scenarios/paper/two-vehicle.toml", "--runs", &N.to_string(), "--seed", "5", "--jobs", "1", "--out"])
        .arg(out)
        .args(extra);
    c
}

/// Pids of the `sumo` processes whose command line mentions `dir` (Linux /proc).
fn sumos_in(dir: &Path) -> Vec<u32> {
    let needle = dir.to_string_lossy().into_owned();
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else { continue };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if cmd.split(' ').next().is_some_and(|b| b.ends_with("/sumo")) && cmd.contains(&needle) {
            out.push(pid);
        }
    }
    out
}

fn data_lines(f: &Path) -> usize {
    std::fs::read_to_string(f).map_or(0, |t| t.lines().count().saturating_sub(1))
}

#[test]
fn kill_then_resume_gives_every_row_once() {
    let base = tmp_dir("resume");
    let dir = base.join("b");
    let csv = dir.join(RUNS_CSV);
    let mut child = cmd(&dir, &[]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let t0 = Instant::now();
    while data_lines(&csv) < 2 {
        assert!(t0.elapsed() < Duration::from_secs(120), "no rows after 120 s");
        assert!(child.try_wait().unwrap().is_none(), "batch finished before it could be killed");
        std::thread::sleep(Duration::from_millis(20));
    }
    // The batch's SUMO is running now (a run is under way), on this batch's folder.
    let t1 = Instant::now();
    while sumos_in(&dir).is_empty() && t1.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let running = sumos_in(&dir);
    assert!(!running.is_empty(), "no SUMO of the batch seen running");
    child.kill().unwrap(); // SIGKILL: no handler runs, SUMO must die with its parent
    child.wait().unwrap();
    // The kernel kills the children of a dead `ceim` (PR_SET_PDEATHSIG): none is left.
    let t2 = Instant::now();
    while !sumos_in(&dir).is_empty() && t2.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let left = sumos_in(&dir);
    for p in &left {
        let _ = Command::new("kill").args(["-9", &p.to_string()]).status();
    }
    assert!(left.is_empty(), "SUMO processes {left:?} outlived the SIGKILLed batch (running before the kill: {running:?})");
    let before = data_lines(&csv);
    assert!(before >= 2 && (before as u64) < N, "{before} rows at the kill");
    // Simulate a kill in the middle of a write: half of a row, no newline.
    let text = std::fs::read_to_string(&csv).unwrap();
    let last = text.lines().last().unwrap().to_string();
    std::fs::OpenOptions::new().append(true).open(&csv).unwrap().write_all(last[..last.len() / 2].as_bytes()).unwrap();
    // Without --resume the folder is refused.
    let o = cmd(&dir, &[]).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--resume"));
    // A resume with other parameters is refused too.
    let o = cmd(&dir, &["--resume", "--sigma-beta", "0.1"]).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("sigma_beta"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = cmd(&dir, &["--resume"]).output().unwrap();
    let so = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{so}{}", String::from_utf8_lossy(&o.stderr));
    assert!(so.contains(&format!("{} resumed rows kept", before)), "{so}");

    // Exactly N well-formed rows, ids 0..N once each (read_dir parses every field).
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.ends_with('\n'));
    let (spec, rows) = read_dir(&dir).unwrap();
    let ids: Vec<u64> = rows.iter().map(|r| r.run_id).collect();
    assert_eq!(ids, (0..N).collect::<Vec<_>>(), "{text}");
    assert_eq!(text.lines().count() as u64, N + 1);
    assert!(rows.iter().all(|r| r.ok), "{text}");

    // histogram.csv counts equal runs.csv.
    let hist = std::fs::read_to_string(dir.join("histogram.csv")).unwrap();
    let mut total = 0;
    for line in hist.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let k: u32 = f[0].parse().unwrap();
        let c: usize = f[1].parse().unwrap();
        assert_eq!(c, rows.iter().filter(|r| r.brakes_total == Some(k)).count(), "bin {k}: {hist}");
        total += c;
    }
    assert_eq!(total as u64, N);
    assert!(std::fs::read_to_string(dir.join("histogram.svg")).unwrap().contains("</svg>"));

    // merge: the folder twice → every id doubled; a folder missing a row → that id missing.
    match merge(&[dir.clone(), dir.clone()], &base.join("m1")) {
        Err(BatchError::Ids { missing, doubled }) => {
            assert!(missing.is_empty());
            assert_eq!(doubled, (0..N).collect::<Vec<_>>());
        }
        other => panic!("expected doubled ids, got {other:?}"),
    }
    let gap = base.join("gap");
    std::fs::create_dir_all(&gap).unwrap();
    std::fs::copy(dir.join("batch.json"), gap.join("batch.json")).unwrap();
    let kept: Vec<&str> = text.lines().filter(|l| !l.starts_with("3,")).collect();
    std::fs::write(gap.join(RUNS_CSV), kept.join("\n") + "\n").unwrap();
    match merge(&[gap.clone()], &base.join("m2")) {
        Err(e @ BatchError::Ids { .. }) => {
            assert!(e.to_string().contains("1 run id(s) missing [3]"), "{e}");
        }
        other => panic!("expected a missing id, got {other:?}"),
    }
    // And the complete folder merges.
    let (_, merged) = merge(&[dir.clone()], &base.join("m3")).unwrap();
    assert_eq!(merged.len() as u64, N);
    assert_eq!(spec.runs, N);
    let _ = std::fs::remove_dir_all(&base);
}
