//! Finding and launching SUMO, connecting the TraCI client, and never leaving an orphan process.
//!
//! Binary search order: `SUMO_BINARY`; the venv named by `CEIM_SUMO_VENV`; the checkout's own
//! `.venv-sumo` (found from the current directory upwards and from the crate's build directory);
//! `PATH`. The `eclipse-sumo` wheel puts a *Python wrapper* at `.venv-sumo/bin/sumo` which starts
//! the real binary as a child process (`subprocess.call`); killing the wrapper would orphan SUMO
//! and Python start-up costs time, so the launcher resolves and spawns the real binary
//! (`…/site-packages/sumo/bin/sumo`) and sets `SUMO_HOME` for it.
//!
//! Every spawned SUMO is killed when its [`SumoProcess`] is dropped or launching fails; for
//! Ctrl-C, binaries call [`kill_all`] from their signal handler (e.g. with the `ctrlc` crate); and
//! on Linux the kernel kills it when its parent dies, even by SIGKILL (`PR_SET_PDEATHSIG`).

use crate::traci::{Client, TraciError};
use std::ffi::OsString;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::net::{Ipv4Addr, SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex, Weak};
use std::time::{Duration, Instant};

/// How to install SUMO, for error messages.
pub const INSTALL_HINT: &str =
    "install it with `bash scripts/setup-sumo` (pip eclipse-sumo==1.28.0 into .venv-sumo of the checkout), or set SUMO_BINARY to a sumo 1.28 binary";

/// Errors of finding, starting and connecting to SUMO.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// No SUMO binary was found.
    #[error("no `{name}` binary found (searched: {searched}); {hint}", hint = INSTALL_HINT)]
    NotFound {
        /// The binary looked for (`sumo` or `sumo-gui`).
        name: &'static str,
        /// Where the launcher looked.
        searched: String,
    },
    /// The binary could not be started.
    #[error("cannot start {binary}: {source}")]
    Spawn {
        /// The binary.
        binary: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The log file could not be created.
    #[error("cannot create SUMO log file {path}: {source}")]
    Log {
        /// The log path.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// No free TCP port could be reserved.
    #[error("cannot find a free TCP port: {0}")]
    Port(#[source] std::io::Error),
    /// SUMO exited before accepting the TraCI connection.
    #[error("SUMO exited early ({status}) before accepting the TraCI connection; last lines of {log}:\n{tail}")]
    EarlyExit {
        /// Exit status.
        status: String,
        /// The log file.
        log: PathBuf,
        /// Its last lines.
        tail: String,
    },
    /// The TraCI connection reached another process (another SUMO that took the port, or the
    /// client itself by TCP self-connect), not the SUMO this launch started.
    #[error("the TraCI connection on port {port} did not reach the SUMO started (pid {pid})")]
    WrongPeer {
        /// The port.
        port: u16,
        /// The SUMO started.
        pid: u32,
    },
    /// SUMO did not accept the connection in time.
    #[error("SUMO did not accept a TraCI connection on port {port} within {after:?}; last lines of {log}:\n{tail}")]
    ConnectTimeout {
        /// The port.
        port: u16,
        /// How long the launcher tried.
        after: Duration,
        /// The log file.
        log: PathBuf,
        /// Its last lines.
        tail: String,
    },
    /// A TraCI error during start-up or close (e.g. a version mismatch).
    #[error("{source}; last lines of {log}:\n{tail}")]
    Traci {
        /// The client error.
        #[source]
        source: TraciError,
        /// The log file.
        log: PathBuf,
        /// Its last lines.
        tail: String,
    },
}

// Repeats only in shape (a list of typed fields, one per column or option, like the other row and summary types): declarations, no logic to share.
/// What to launch.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// An explicit binary; `None` searches (see the module docs).
    pub binary: Option<PathBuf>,
    /// Launch `sumo-gui` instead of `sumo`.
    pub gui: bool,
    /// Arguments for SUMO (`-n net.xml -r routes.xml`, `-c x.sumocfg`, `--seed`, `--step-length`,
    /// `--collision.check-junctions`, ...). The launcher adds `--remote-port <port>` itself.
    pub args: Vec<OsString>,
    /// File receiving SUMO's stdout and stderr (created or truncated).
    pub log_path: PathBuf,
    /// How long to keep retrying the TraCI connection.
    pub connect_timeout: Duration,
    /// Socket timeout for every later TraCI read and write.
    pub io_timeout: Duration,
}

impl LaunchOptions {
    /// Options with the given SUMO arguments and log file, searched binary and default timeouts
    /// (30 s to connect, 60 s per TraCI reply).
    pub fn new<I, S>(args: I, log_path: impl Into<PathBuf>) -> Self
    where
        I: IntoIterator<Item = S>,
        S: Into<OsString>,
    {
        Self {
            binary: None,
            gui: false,
            args: args.into_iter().map(Into::into).collect(),
            log_path: log_path.into(),
            connect_timeout: Duration::from_secs(30),
            io_timeout: Duration::from_secs(60),
        }
    }
}

type SharedChild = Arc<Mutex<Option<Child>>>;

/// Every live SUMO child of this process, for [`kill_all`].
static REGISTRY: Mutex<Vec<Weak<Mutex<Option<Child>>>>> = Mutex::new(Vec::new());

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The Ctrl-C handler could not be installed (one per process).
#[derive(Debug, thiserror::Error)]
#[error("installing the Ctrl-C handler: {0}")]
pub struct InterruptError(#[from] ctrlc::Error);

/// The one Ctrl-C handling of every binary (also SIGTERM and SIGHUP: the `ctrlc` crate's
/// `termination` feature): the first sets the returned flag (the running work stops at its next
/// check and writes what it has; `message` is printed), the second kills every SUMO of the
/// process ([`kill_all`]; none in the bridge and the simulated lab) and exits with 130.
pub fn interrupt_flag(message: Option<&'static str>) -> Result<Arc<std::sync::atomic::AtomicBool>, InterruptError> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let interrupt = Arc::new(AtomicBool::new(false));
    let flag = interrupt.clone();
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            kill_all();
            std::process::exit(130);
        }
        if let Some(m) = message {
            eprintln!("\n{m}");
        }
    })?;
    Ok(interrupt)
}

/// Kills every SUMO started by this process that is still running. Safe to call from a Ctrl-C
/// handler thread ([`interrupt_flag`] does, on the second Ctrl-C).
/// Returns how many processes were killed.
pub fn kill_all() -> usize {
    let mut reg = lock(&REGISTRY);
    let mut n = 0;
    for w in reg.drain(..) {
        if let Some(child) = w.upgrade() {
            if let Some(ch) = lock(&child).as_mut() {
                if matches!(ch.try_wait(), Ok(None)) && ch.kill().is_ok() {
                    n += 1;
                }
                let _ = ch.wait();
            }
        }
    }
    n
}

/// A running SUMO process, killed (and reaped) on drop.
#[derive(Debug)]
pub struct SumoProcess {
    child: SharedChild,
    pid: u32,
    port: u16,
    binary: PathBuf,
    log_path: PathBuf,
    _lease: PortLease,
}

impl SumoProcess {
    /// The OS process id.
    pub fn pid(&self) -> u32 {
        self.pid
    }
    /// The TraCI port.
    pub fn port(&self) -> u16 {
        self.port
    }
    /// The binary that runs.
    pub fn binary(&self) -> &Path {
        &self.binary
    }
    /// SUMO's log file.
    pub fn log_path(&self) -> &Path {
        &self.log_path
    }
    /// The exit status if SUMO has exited.
    pub fn try_wait(&self) -> Option<ExitStatus> {
        lock(&self.child).as_mut().and_then(|c| c.try_wait().ok().flatten())
    }
    /// Whether SUMO still runs.
    pub fn is_running(&self) -> bool {
        lock(&self.child).is_some() && self.try_wait().is_none()
    }
    /// Kills SUMO (if running) and reaps it.
    pub fn kill(&self) {
        if let Some(mut c) = lock(&self.child).take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
    /// Waits up to `timeout` for SUMO to exit by itself; returns its status, or `None` if it
    /// still runs.
    pub fn wait_timeout(&self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.try_wait() {
                return Some(s);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    /// The last `n` lines of SUMO's log.
    pub fn log_tail(&self, n: usize) -> String {
        log_tail(&self.log_path, n)
    }
}

impl Drop for SumoProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A launched SUMO with its connected, version-checked TraCI client.
#[derive(Debug)]
pub struct Sumo {
    /// The TraCI client.
    pub client: Client,
    /// The process (killed when dropped).
    pub process: SumoProcess,
    /// SUMO's identifier string from getVersion, e.g. "SUMO 1.28.0".
    pub identifier: String,
}

impl Sumo {
    /// Finds the binary, picks a free port, spawns SUMO with `opts.args` and `--remote-port`,
    /// retries the connection until `opts.connect_timeout`, and checks the TraCI version.
    /// Retries with a new port (up to 3 times) when the port was taken meanwhile or the
    /// connection reached another process. On Linux SUMO is killed when the calling *thread*
    /// exits (`PR_SET_PDEATHSIG`): launch on the thread that steps and drops it.
    pub fn launch(opts: &LaunchOptions) -> Result<Sumo, LaunchError> {
        let binary = match &opts.binary {
            Some(b) => resolve_wrapper(b),
            None => find_sumo(opts.gui)?,
        };
        let mut attempt = 0;
        loop {
            attempt += 1;
            match launch_once(&binary, opts) {
                Err(e) if attempt < 3 && retryable(&e) => continue,
                r => return r,
            }
        }
    }

    /// Sends close (SUMO then writes its outputs and exits), waits up to 10 s for the exit and
    /// kills SUMO if it is still running.
    pub fn close(self) -> Result<(), LaunchError> {
        let Sumo { client, process, .. } = self;
        let res = client.close();
        let exited = process.wait_timeout(Duration::from_secs(10));
        let tail = process.log_tail(10);
        let log = process.log_path.clone();
        process.kill();
        match res {
            Ok(()) => Ok(()),
            // SUMO may close the socket right after answering; if it exited cleanly that is fine
            Err(TraciError::Closed(_)) if exited.map(|s| s.success()).unwrap_or(false) => Ok(()),
            Err(source) => Err(LaunchError::Traci { source, log, tail }),
        }
    }

    /// Wraps a client error with SUMO's last log lines (and whether it still runs).
    pub fn annotate(&self, source: TraciError) -> LaunchError {
        LaunchError::Traci { source, log: self.process.log_path.clone(), tail: self.process.log_tail(10) }
    }
}

fn port_clash(tail: &str) -> bool {
    let t = tail.to_ascii_lowercase();
    t.contains("address already in use")
}

/// Whether a failed launch is worth another try on a new port: the port was taken meanwhile
/// (SUMO could not bind it), the connection reached another process, or the connection broke
/// during the handshake (SUMO's first client was a connection already gone: SUMO then quits
/// with "peer shutdown"). A SUMO that cannot start (bad input, wrong version) is not retried.
fn retryable(e: &LaunchError) -> bool {
    match e {
        LaunchError::EarlyExit { tail, .. } => port_clash(tail) || tail.contains("peer shutdown"),
        LaunchError::WrongPeer { .. } => true,
        LaunchError::Traci { source: TraciError::Closed(_) | TraciError::Io { .. }, .. } => true,
        _ => false,
    }
}

fn launch_once(binary: &Path, opts: &LaunchOptions) -> Result<Sumo, LaunchError> {
    let port = PortLease::new().map_err(LaunchError::Port)?;
    let log = File::create(&opts.log_path).map_err(|source| LaunchError::Log { path: opts.log_path.clone(), source })?;
    let log2 = log.try_clone().map_err(|source| LaunchError::Log { path: opts.log_path.clone(), source })?;
    let mut cmd = Command::new(binary);
    cmd.args(&opts.args)
        .arg("--remote-port")
        .arg(port.0.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::from(log))
        .stderr(Stdio::from(log2));
    if std::env::var_os("SUMO_HOME").is_none() {
        if let Some(home) = sumo_home_of(binary) {
            cmd.env("SUMO_HOME", home);
        }
    }
    die_with_parent(&mut cmd);
    let child = cmd.spawn().map_err(|source| LaunchError::Spawn { binary: binary.to_path_buf(), source })?;
    let pid = child.id();
    let shared: SharedChild = Arc::new(Mutex::new(Some(child)));
    {
        let mut reg = lock(&REGISTRY);
        reg.retain(|w| w.strong_count() > 0);
        reg.push(Arc::downgrade(&shared));
    }
    // from here on, dropping `process` kills SUMO: every error path below is covered
    let process = SumoProcess { child: shared, pid, port: port.0, binary: binary.to_path_buf(), log_path: opts.log_path.clone(), _lease: port };
    let port = process.port;
    let start = Instant::now();
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, port));
    let stream = loop {
        if let Some(status) = process.try_wait() {
            // give the log a moment to be complete
            return Err(LaunchError::EarlyExit {
                status: status.to_string(),
                log: opts.log_path.clone(),
                tail: process.log_tail(15),
            });
        }
        // A generous connect timeout: on loopback a connect is answered at once (refused or
        // established), and giving up on an established connection would make it SUMO's first
        // (dead) client.
        match TcpStream::connect_timeout(&addr, Duration::from_secs(2)) {
            // TCP self-connect: with nobody listening yet, the client's own ephemeral port can
            // be the target port; that socket talks to itself. Try again.
            Ok(s) if s.local_addr().ok() == s.peer_addr().ok() => std::thread::sleep(Duration::from_millis(10)),
            // Another process may hold a listener on the port (another SUMO that took it after
            // `free_port` released it): the connection counts only once SUMO accepted it.
            Ok(s) => match accepted_by(&s, pid, || process.try_wait().is_some(), start + opts.connect_timeout) {
                Peer::Ours => break s,
                // The listener was not SUMO's and is gone (the connection was reset) or SUMO
                // exited (the next round reports it): connect again.
                Peer::Reset | Peer::Exited => std::thread::sleep(Duration::from_millis(10)),
                Peer::Foreign => return Err(LaunchError::WrongPeer { port, pid }),
            },
            Err(_) if start.elapsed() < opts.connect_timeout => std::thread::sleep(Duration::from_millis(10)),
            Err(_) => {
                return Err(LaunchError::ConnectTimeout {
                    port,
                    after: opts.connect_timeout,
                    log: opts.log_path.clone(),
                    tail: process.log_tail(15),
                })
            }
        }
    };
    // SUMO accepts the connection before loading its inputs: when the handshake fails, wait a
    // little for the exit so the error shows SUMO's own message
    let traci = |source: TraciError, p: &SumoProcess| match p.wait_timeout(Duration::from_secs(3)) {
        Some(status) => LaunchError::EarlyExit { status: status.to_string(), log: p.log_path.clone(), tail: p.log_tail(15) },
        None => LaunchError::Traci { source, log: p.log_path.clone(), tail: p.log_tail(15) },
    };
    let mut client = match Client::from_stream(stream, opts.io_timeout) {
        Ok(c) => c,
        Err(e) => return Err(traci(e, &process)),
    };
    let identifier = match client.check_version() {
        Ok(id) => id,
        Err(e) => return Err(traci(e, &process)),
    };
    Ok(Sumo { client, process, identifier })
}

/// Makes the child die with this process: on Linux the kernel sends it SIGKILL when the thread
/// that spawned it exits (`prctl(PR_SET_PDEATHSIG)`), so even a SIGKILLed `ceim` leaves no SUMO
/// behind. SUMO is always spawned, stepped and dropped on one thread (a run's), so that thread
/// outlives it. If the parent died between `fork` and the `prctl`, the child exits at once.
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn die_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: getpid is async-signal-safe.
    let parent = unsafe { libc::getpid() };
    // SAFETY: the closure runs in the forked child before exec and only calls async-signal-safe
    // functions (prctl, getppid); it allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong, 0, 0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn die_with_parent(_cmd: &mut Command) {}

/// Ports of the live SUMOs started by this process: [`PortLease`] never hands one out twice.
static PORTS: Mutex<Vec<u16>> = Mutex::new(Vec::new());

/// A free local port, reserved in this process until dropped (with its [`SumoProcess`]).
#[derive(Debug)]
struct PortLease(u16);

impl PortLease {
    fn new() -> std::io::Result<PortLease> {
        for _ in 0..100 {
            let p = free_port()?;
            let mut used = lock(&PORTS);
            if !used.contains(&p) {
                used.push(p);
                return Ok(PortLease(p));
            }
        }
        Err(std::io::Error::new(std::io::ErrorKind::AddrInUse, "100 ports in a row were in use"))
    }
}

impl Drop for PortLease {
    fn drop(&mut self) {
        lock(&PORTS).retain(|&p| p != self.0);
    }
}

/// Where a fresh TraCI connection stands ([`accepted_by`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Peer {
    /// The SUMO started here accepted it.
    Ours,
    /// Another process accepted it, or nobody did in time.
    Foreign,
    /// It was reset before anyone accepted it (a listener of another process that went away).
    Reset,
    /// The SUMO started here exited.
    Exited,
}

/// Waits (until `deadline`) until the server side of the local TCP connection `s` is accepted,
/// and says by whom: it counts as SUMO's only when that accepted socket is among the open files
/// of process `pid` (Linux `/proc`; elsewhere always [`Peer::Ours`]); `exited` says whether that
/// process has exited.
///
/// A listening socket on the port is no proof: a listener that another process held when the
/// connection was made (e.g. a copy inherited by a child forked while this process probed a
/// port, until that child's `exec`) can be gone a moment later and SUMO's own listener in its
/// place; the connection, queued on the old listener, is then reset and SUMO never sees it.
fn accepted_by(s: &TcpStream, pid: u32, exited: impl Fn() -> bool, deadline: Instant) -> Peer {
    #[cfg(target_os = "linux")]
    {
        let (Ok(local), Ok(peer)) = (s.local_addr(), s.peer_addr()) else { return Peer::Reset };
        // An accepted socket not among the process's files is another's only if it stays so: the
        // two `/proc` reads are not atomic (the process may accept just after its files were
        // read, or close the socket, e.g. SUMO quitting on a bad input, just before).
        let mut foreign_since: Option<Instant> = None;
        loop {
            let inodes = socket_inodes(pid);
            match accepted_socket(local.port(), peer.port()) {
                // Our own end is gone or no longer established: reset (or closed by SUMO).
                None => return Peer::Reset,
                Some(Some(inode)) if inodes.contains(&inode) => return Peer::Ours,
                Some(Some(_)) => {
                    if foreign_since.get_or_insert_with(Instant::now).elapsed() > Duration::from_millis(200) {
                        return Peer::Foreign;
                    }
                }
                Some(None) => foreign_since = None,
            }
            if exited() {
                return Peer::Exited;
            }
            if Instant::now() >= deadline {
                return Peer::Foreign;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = (s, pid, exited, deadline);
        Peer::Ours
    }
}

/// The local TCP connection from `local` to `peer` (ports on 127.0.0.1) in `/proc/net/tcp`:
/// `None` if the client end is not established (reset or closed); else the inode of the
/// accepted server end, `None` while it waits in the listener's queue (inode 0).
#[cfg(target_os = "linux")]
fn accepted_socket(local: u16, peer: u16) -> Option<Option<String>> {
    let tcp = std::fs::read_to_string("/proc/net/tcp").unwrap_or_default();
    let port_of = |a: &str| a.rsplit(':').next().and_then(|h| u16::from_str_radix(h, 16).ok());
    let mut client = false;
    let mut server = None;
    for line in tcp.lines().skip(1) {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 10 {
            continue;
        }
        let (lp, rp, state, inode) = (port_of(f[1]), port_of(f[2]), f[3], f[9]);
        // 01: ESTABLISHED (the server end may already be in CLOSE_WAIT if SUMO closed it).
        if lp == Some(local) && rp == Some(peer) && state == "01" {
            client = true;
        }
        if lp == Some(peer) && rp == Some(local) && inode != "0" {
            server = Some(inode.to_string());
        }
    }
    client.then_some(server)
}

/// The socket inodes among the open files of `pid` (`/proc/<pid>/fd/* -> socket:[inode]`).
#[cfg(target_os = "linux")]
fn socket_inodes(pid: u32) -> Vec<String> {
    let Ok(rd) = std::fs::read_dir(format!("/proc/{pid}/fd")) else { return Vec::new() };
    rd.flatten()
        .filter_map(|e| std::fs::read_link(e.path()).ok())
        .filter_map(|l| l.to_str().and_then(|s| s.strip_prefix("socket:[")).and_then(|s| s.strip_suffix(']')).map(str::to_string))
        .collect()
}

/// Finds a free local TCP port (bind to port 0, read it, release it).
///
/// On Linux the socket is bound but never listens: a child forked by another thread meanwhile
/// holds a copy of it until its `exec`, and a listening copy would accept (and then drop) the
/// TraCI connection of a SUMO started on that port; a bound one only refuses it.
pub fn free_port() -> std::io::Result<u16> {
    #[cfg(target_os = "linux")]
    {
        bound_socket().map(|(_socket, port)| port)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let l = std::net::TcpListener::bind((Ipv4Addr::LOCALHOST, 0))?;
        Ok(l.local_addr()?.port())
    }
}

/// A TCP socket bound to 127.0.0.1 port 0 (close-on-exec, not listening) and its port.
#[cfg(target_os = "linux")]
#[allow(unsafe_code)]
fn bound_socket() -> std::io::Result<(std::os::fd::OwnedFd, u16)> {
    use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
    // SAFETY: plain socket calls on a descriptor this function owns (closed by `OwnedFd`); the
    // address structs are fully initialised and their sizes passed along.
    unsafe {
        let raw = libc::socket(libc::AF_INET, libc::SOCK_STREAM | libc::SOCK_CLOEXEC, 0);
        if raw < 0 {
            return Err(std::io::Error::last_os_error());
        }
        let fd = OwnedFd::from_raw_fd(raw);
        let mut addr: libc::sockaddr_in = std::mem::zeroed();
        addr.sin_family = libc::AF_INET as libc::sa_family_t;
        addr.sin_addr.s_addr = u32::from(Ipv4Addr::LOCALHOST).to_be();
        let len = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
        if libc::bind(fd.as_raw_fd(), (&addr as *const libc::sockaddr_in).cast(), len) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        let mut got: libc::sockaddr_in = std::mem::zeroed();
        let mut got_len = len;
        if libc::getsockname(fd.as_raw_fd(), (&mut got as *mut libc::sockaddr_in).cast(), &mut got_len) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok((fd, u16::from_be(got.sin_port)))
    }
}

/// The last `n` lines of a log file (at most its last 64 KiB), or a note when unreadable.
pub fn log_tail(path: &Path, n: usize) -> String {
    let mut f = match File::open(path) {
        Ok(f) => f,
        Err(e) => return format!("(cannot read {}: {e})", path.display()),
    };
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let _ = f.seek(SeekFrom::Start(len.saturating_sub(64 * 1024)));
    let mut buf = Vec::new();
    let _ = f.read_to_end(&mut buf);
    let text = String::from_utf8_lossy(&buf);
    let lines: Vec<&str> = text.lines().collect();
    let tail = lines[lines.len().saturating_sub(n)..].join("\n");
    if tail.trim().is_empty() {
        "(log is empty)".to_string()
    } else {
        tail
    }
}

// ---- binary search -------------------------------------------------------------------------

/// Finds the `sumo` (or `sumo-gui`) binary; see the module docs for the order.
pub fn find_sumo(gui: bool) -> Result<PathBuf, LaunchError> {
    let name: &'static str = if gui { "sumo-gui" } else { "sumo" };
    let mut searched = Vec::new();
    if let Some(b) = std::env::var_os("SUMO_BINARY") {
        let p = PathBuf::from(b);
        if p.is_file() {
            return Ok(resolve_wrapper(&p));
        }
        searched.push(format!("SUMO_BINARY={} (not a file)", p.display()));
    } else {
        searched.push("SUMO_BINARY (unset)".to_string());
    }
    for venv in candidate_venvs() {
        if let Some(p) = venv_binary(&venv, name) {
            return Ok(p);
        }
        searched.push(venv.display().to_string());
    }
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            let p = dir.join(name);
            if p.is_file() {
                return Ok(resolve_wrapper(&p));
            }
        }
    }
    searched.push("PATH".to_string());
    Err(LaunchError::NotFound { name, searched: searched.join(", ") })
}

/// Venvs to look in: `CEIM_SUMO_VENV`, then `.venv-sumo` in the current directory and its
/// ancestors, then in the checkout this crate was built from.
fn candidate_venvs() -> Vec<PathBuf> {
    let mut v = Vec::new();
    if let Some(p) = std::env::var_os("CEIM_SUMO_VENV") {
        v.push(PathBuf::from(p));
    }
    if let Ok(cwd) = std::env::current_dir() {
        for a in cwd.ancestors() {
            v.push(a.join(".venv-sumo"));
        }
    }
    v.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv-sumo"));
    let mut seen = std::collections::HashSet::new();
    v.retain(|p| seen.insert(p.clone()));
    v
}

/// The real binary inside a venv with the `eclipse-sumo` wheel.
fn venv_binary(venv: &Path, name: &str) -> Option<PathBuf> {
    let lib = venv.join("lib");
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&lib)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("python")))
        .collect();
    dirs.sort();
    for d in dirs {
        let p = d.join("site-packages").join("sumo").join("bin").join(name);
        if p.is_file() {
            return Some(p);
        }
    }
    let w = venv.join("bin").join(name);
    w.is_file().then(|| resolve_wrapper(&w))
}

/// If `p` is the wheel's Python wrapper script, the real binary it would start; else `p`.
pub fn resolve_wrapper(p: &Path) -> PathBuf {
    let mut head = [0u8; 512];
    let n = File::open(p).and_then(|mut f| f.read(&mut head)).unwrap_or(0);
    let head = &head[..n];
    const MARK: &[u8] = b"from sumo import";
    if !(head.starts_with(b"#!") && head.windows(MARK.len()).any(|w| w == MARK)) {
        return p.to_path_buf();
    }
    let name = p.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    // venv layout: <venv>/bin/sumo -> <venv>/lib/python3.*/site-packages/sumo/bin/sumo
    if let Some(venv) = p.parent().and_then(Path::parent) {
        if let Some(real) = venv_binary_real(venv, &name) {
            return real;
        }
    }
    p.to_path_buf()
}

fn venv_binary_real(venv: &Path, name: &std::ffi::OsStr) -> Option<PathBuf> {
    let lib = venv.join("lib");
    for e in std::fs::read_dir(lib).ok()?.flatten() {
        let p = e.path().join("site-packages").join("sumo").join("bin").join(name);
        if p.is_file() {
            return Some(p);
        }
    }
    None
}

/// What `ceim sumo-info` prints: the binaries the launcher would use, their version and venv.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SumoInfo {
    /// The `sumo` binary ([`find_sumo`]).
    pub binary: PathBuf,
    /// The first line of `sumo --version` (e.g. `Eclipse SUMO sumo Version 1.28.0`).
    pub version: String,
    /// `SUMO_HOME` as the launcher sets it (the environment's, else the wheel's folder).
    pub sumo_home: Option<PathBuf>,
    /// The venv the binary comes from (`<venv>/lib/python3.*/site-packages/sumo/bin/sumo`), if any.
    pub venv: Option<PathBuf>,
    /// The `sumo-gui` binary, or why there is none.
    pub gui: Result<PathBuf, String>,
}

/// Find `sumo` and `sumo-gui` as [`Sumo::launch`] would, and ask `sumo --version`.
pub fn sumo_info() -> Result<SumoInfo, LaunchError> {
    let binary = find_sumo(false)?;
    let sumo_home = std::env::var_os("SUMO_HOME").map(PathBuf::from).or_else(|| sumo_home_of(&binary));
    let mut cmd = Command::new(&binary);
    cmd.arg("--version").stdin(Stdio::null());
    if std::env::var_os("SUMO_HOME").is_none() {
        if let Some(h) = &sumo_home {
            cmd.env("SUMO_HOME", h);
        }
    }
    let out = cmd.output().map_err(|source| LaunchError::Spawn { binary: binary.clone(), source })?;
    let version = String::from_utf8_lossy(&out.stdout).lines().find(|l| !l.trim().is_empty()).unwrap_or("").trim().to_string();
    // <venv>/lib/python3.x/site-packages/sumo/bin/sumo: five folders up.
    let venv = binary.ancestors().nth(6).filter(|v| v.join("pyvenv.cfg").is_file()).map(Path::to_path_buf);
    let gui = find_sumo(true).map_err(|e| e.to_string());
    Ok(SumoInfo { binary, version, sumo_home, venv, gui })
}

/// `SUMO_HOME` for a binary inside the wheel (`…/sumo/bin/sumo` → `…/sumo`).
fn sumo_home_of(binary: &Path) -> Option<PathBuf> {
    let home = binary.parent()?.parent()?;
    home.join("data").is_dir().then(|| home.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    #[test]
    fn port_leases_are_unique_while_held_and_released_on_drop() {
        let leases: Vec<PortLease> = (0..50).map(|_| PortLease::new().unwrap()).collect();
        let mut ports: Vec<u16> = leases.iter().map(|l| l.0).collect();
        ports.sort_unstable();
        ports.dedup();
        assert_eq!(ports.len(), 50, "a port was leased twice");
        let held = leases[0].0;
        assert!(lock(&PORTS).contains(&held));
        drop(leases);
        assert!(!lock(&PORTS).contains(&held));
    }

    fn soon() -> Instant { Instant::now() + Duration::from_secs(2) }

    #[test]
    fn a_connection_counts_only_once_the_process_accepted_it() {
        let l = TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
        let s = TcpStream::connect(l.local_addr().unwrap()).unwrap();
        // Queued, not accepted: nobody's yet (and the wait ends when the process exits).
        assert_eq!(accepted_by(&s, std::process::id(), || true, soon()), Peer::Exited);
        assert_eq!(accepted_by(&s, std::process::id(), || false, Instant::now()), Peer::Foreign);
        let (_server, _) = l.accept().unwrap();
        assert_eq!(accepted_by(&s, std::process::id(), || false, soon()), Peer::Ours);
        #[cfg(target_os = "linux")]
        assert_eq!(accepted_by(&s, 1, || false, soon()), Peer::Foreign);
    }

    /// One way to the launch flake of `ceim compare` (a run `launch_failed`: "SUMO closed the
    /// TraCI connection while getting the version"): a connection queued on a listener that
    /// went away, with SUMO's own listener on the same port a moment later, passed for SUMO's.
    /// A listener on the port is no proof; only the accepted socket is.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_connection_queued_on_a_listener_that_went_away_is_reset_not_ours() {
        let old = TcpListener::bind((Ipv4Addr::LOCALHOST, 0)).unwrap();
        let port = old.local_addr().unwrap().port();
        let s = TcpStream::connect((Ipv4Addr::LOCALHOST, port)).unwrap();
        drop(old); // the queued connection is reset
        let new = TcpListener::bind((Ipv4Addr::LOCALHOST, port)).unwrap();
        assert_eq!(accepted_by(&s, std::process::id(), || false, soon()), Peer::Reset);
        drop(new);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn the_free_port_probe_refuses_connections() {
        // While the probe socket lives (in this process or a copy in a forked child) a
        // connection to its port is refused, not queued.
        let (socket, p) = bound_socket().unwrap();
        assert_eq!(TcpStream::connect((Ipv4Addr::LOCALHOST, p)).unwrap_err().kind(), std::io::ErrorKind::ConnectionRefused);
        drop(socket);
        TcpListener::bind((Ipv4Addr::LOCALHOST, p)).unwrap();
    }

    #[test]
    fn free_port_is_nonzero() {
        assert_ne!(free_port().unwrap(), 0);
    }

    #[test]
    fn log_tail_of_missing_file_says_so() {
        assert!(log_tail(Path::new("/nonexistent/ceim.log"), 3).contains("cannot read"));
    }
}
