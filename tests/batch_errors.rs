//! Real-SUMO batch failure handling: a run whose SUMO is killed (SIGKILL from outside) becomes a
//! row with status `error` and the message, and the other runs complete.

mod support;
use support::{root};
use ceim::experiments::batch::read_dir;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Pids of the processes named `name` whose parent is `ppid` (Linux /proc).
fn children_named(ppid: u32, name: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else { continue };
        // pid (comm) state ppid ...
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else { continue };
        let comm = &stat[open + 1..close];
        let rest: Vec<&str> = stat[close + 1..].split_whitespace().collect();
        if comm == name && rest.get(1).and_then(|p| p.parse::<u32>().ok()) == Some(ppid) {
            out.push(pid);
        }
    }
    out
}

#[test]
fn killed_sumo_is_an_error_row_and_the_batch_goes_on() {
    let dir = std::env::temp_dir().join(format!("ceim-test-{}-errors", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut child = Command::new(env!("CARGO_BIN_EXE_ceim"))
        .current_dir(root())
        .args(["batch", "scenarios/road/burst-32.toml", "--runs", "3", "--seed", "2", "--jobs", "1", "--out"])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill the first SUMO the batch starts (a run of this scenario lasts about 2 s of wall time,
    // so 100 ms after its SUMO appears it is mid-run; the paper two-vehicle run became too short).
    let t0 = Instant::now();
    let victim = loop {
        if let Some(p) = children_named(child.id(), "sumo").first() {
            break *p;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "no SUMO child seen");
        assert!(child.try_wait().unwrap().is_none(), "batch ended before its SUMO could be killed");
        std::thread::sleep(Duration::from_millis(2));
    };
    std::thread::sleep(Duration::from_millis(100));
    assert!(Command::new("kill").args(["-9", &victim.to_string()]).status().unwrap().success());
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    let (_, rows) = read_dir(&dir).unwrap();
    assert_eq!(rows.len(), 3, "{text}");
    let errors: Vec<_> = rows.iter().filter(|r| !r.ok).collect();
    assert_eq!(errors.len(), 1, "{rows:?}");
    assert_eq!(errors[0].run_id, 0);
    assert!(errors[0].message.starts_with("sumo_died") || errors[0].message.starts_with("launch_failed"), "{}", errors[0].message);
    assert!(rows.iter().filter(|r| r.ok).all(|r| r.brakes_total.is_some() && r.d_min_m.is_some()));
    assert!(text.contains("1 error"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}
