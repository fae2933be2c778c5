//! The rosbridge link's backoff and the binaries' exits: a server that accepts the WebSocket
//! handshake and closes at once does not get a reconnect storm (the backoff starts over only
//! after a connection stayed up for `link.stable_after_s`); `ceim-bridge` exits non-zero when
//! it never connected; config errors are one line.

use ceim::bridge::link::{Backoff, Link, LinkEvent, LinkSetup};
use std::net::TcpListener;
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A WebSocket server on 127.0.0.1 that accepts every handshake, keeps the connection for
/// `hold`, then closes it. Returns its port and the count of accepted handshakes.
fn flaky_server(hold: Duration, stop: Arc<AtomicBool>) -> (u16, Arc<AtomicU32>, std::thread::JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    listener.set_nonblocking(true).expect("nonblocking");
    let port = listener.local_addr().expect("addr").port();
    let n = Arc::new(AtomicU32::new(0));
    let n2 = n.clone();
    let h = std::thread::spawn(move || {
        while !stop.load(Ordering::SeqCst) {
            match listener.accept() {
                Ok((s, _)) => {
                    s.set_nonblocking(false).expect("blocking");
                    if let Ok(mut ws) = tungstenite::accept(s) {
                        n2.fetch_add(1, Ordering::SeqCst);
                        std::thread::sleep(hold);
                        let _ = ws.close(None);
                        let _ = ws.flush();
                    }
                }
                Err(_) => std::thread::sleep(Duration::from_millis(1)),
            }
        }
    });
    (port, n, h)
}

fn poll_for(link: &mut Link, d: Duration) -> Vec<LinkEvent> {
    let mut out = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < d {
        link.poll(&mut out);
        std::thread::sleep(Duration::from_millis(1));
    }
    out
}

#[test]
fn a_server_that_accepts_and_closes_gets_no_reconnect_storm() {
    let stop = Arc::new(AtomicBool::new(false));
    let (port, accepted, h) = flaky_server(Duration::ZERO, stop.clone());
    let backoff = Backoff::new(Duration::from_millis(100), 2.0, Duration::from_secs(2));
    let mut link = Link::new(&format!("ws://127.0.0.1:{port}"), LinkSetup::default(), backoff, Duration::from_secs(1), Duration::from_secs(2));
    let ev = poll_for(&mut link, Duration::from_secs(2));
    stop.store(true, Ordering::SeqCst);
    let _ = h.join();
    let connects = ev.iter().filter(|e| matches!(e, LinkEvent::Connected { .. })).count();
    let losses = ev.iter().filter(|e| matches!(e, LinkEvent::Disconnected { was_up: true, .. })).count();
    eprintln!("accept-and-close server: {connects} connects ({} handshakes accepted) in 2 s", accepted.load(Ordering::SeqCst));
    // Delays 0.1, 0.2, 0.4, 0.8 s: 5 connects in 2 s (20 when the backoff reset on every handshake).
    assert!(connects >= 3, "{connects} connects: the link gave up?");
    assert!(connects <= 6, "{connects} connects in 2 s: the backoff restarts on every handshake");
    assert!(losses + 1 >= connects, "{losses} losses for {connects} connects");
}

#[test]
fn a_connection_that_stays_up_resets_the_backoff() {
    let stop = Arc::new(AtomicBool::new(false));
    let (port, _accepted, h) = flaky_server(Duration::from_millis(600), stop.clone());
    let backoff = Backoff::new(Duration::from_millis(100), 2.0, Duration::from_secs(2));
    let mut link = Link::new(&format!("ws://127.0.0.1:{port}"), LinkSetup::default(), backoff, Duration::from_secs(1), Duration::from_millis(300));
    let _ = poll_for(&mut link, Duration::from_millis(450));
    assert!(link.is_connected());
    assert_eq!(link.backoff_failures(), 0, "stable after 0.3 s");
    // The server closes at 0.6 s: the next attempt comes after the initial 0.1 s again.
    let ev = poll_for(&mut link, Duration::from_millis(400));
    stop.store(true, Ordering::SeqCst);
    let _ = h.join();
    assert!(ev.iter().any(|e| matches!(e, LinkEvent::Disconnected { was_up: true, .. })), "{ev:?}");
    assert_eq!(link.backoff_failures(), 1, "{ev:?}");
}

fn config() -> &'static str { concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/lab/two-vehicle.toml") }

#[test]
fn bridge_exits_non_zero_when_it_never_connected() {
    // A port nobody listens on (bound, then released).
    let port = TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port();
    let out = Command::new(env!("CARGO_BIN_EXE_ceim-bridge")).args([config(), "--url", &format!("ws://127.0.0.1:{port}"), "--duration", "1"]).output().expect("run ceim-bridge");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let last = err.lines().last().unwrap_or("");
    assert!(last.starts_with("ceim-bridge: never connected to ws://127.0.0.1:") && last.contains("refused"), "{err}");
}

#[test]
fn config_errors_are_one_line() {
    let dir = std::env::temp_dir().join(format!("ceim-bridge-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let bad = dir.join("bad.toml");
    let text = std::fs::read_to_string(config()).expect("read").replace("pose_timeout_s = 0.2", "pose_timeout_s = -1.0");
    std::fs::write(&bad, text).expect("write");
    let typo = dir.join("typo.toml");
    std::fs::write(&typo, "rosbridge_url = \"ws://127.0.0.1:9090\"\nspeeed = 1\n").expect("write");
    for (bin, file, field) in [
        (env!("CARGO_BIN_EXE_ceim-bridge"), &bad, "pose_timeout_s"),
        (env!("CARGO_BIN_EXE_ceim-labsim"), &bad, "pose_timeout_s"),
        (env!("CARGO_BIN_EXE_ceim-bridge"), &typo, "speeed"),
        (env!("CARGO_BIN_EXE_ceim-bridge"), &dir.join("missing.toml"), "No such file"),
    ] {
        let out = Command::new(bin).arg(file).output().expect("run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bin}: {err}");
        assert_eq!(err.lines().count(), 1, "{bin}: not one line: {err}");
        assert!(err.contains(&file.display().to_string()) && err.contains(field) && !err.contains("Caused by"), "{bin}: {err}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_ceim-bridge")).args([config(), "--url", "http://x"]).output().expect("run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!((out.status.code(), err.lines().count()), (Some(2), 1), "{err}");
    assert!(err.contains("--url") && err.contains("rosbridge_url"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
