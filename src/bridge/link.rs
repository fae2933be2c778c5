//! The rosbridge link: a WebSocket client (tungstenite, plain `ws://`) that advertises and
//! subscribes the bridge's topics and reconnects with exponential backoff; the backoff starts
//! again from its initial delay only after a connection has stayed up for `stable_after` (a
//! server that accepts and then closes at once keeps backing off). The setup's `on_connect`
//! frames go out right after subscribing; the bridge sends its stop commands itself on the
//! `Connected` event, before anything else (their stamps and sequence numbers are its own).
//!
//! There is no send queue: [`Link::send`] on a link that is down fails and the frame is dropped,
//! so a command computed before an outage is never delivered after it (no stale replay).
//! Reading is polled: after the handshake the socket is non-blocking and [`Link::poll`] returns
//! whatever frames have arrived.

use super::rosbridge::{Op, ProtocolError};
use std::io::ErrorKind;
use std::net::{TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

/// Why the link failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Not connected (the frame was dropped).
    #[error("rosbridge link is down")]
    NotConnected,
    /// The URL is not a usable `ws://host:port/path`.
    #[error("rosbridge url {url}: {reason}")]
    BadUrl {
        /// The URL.
        url: String,
        /// Why.
        reason: String,
    },
    /// TCP connect failed.
    #[error("connect to {url}: {source}")]
    Connect {
        /// The URL.
        url: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The WebSocket handshake or a frame failed.
    #[error("websocket: {0}")]
    Ws(#[from] tungstenite::Error),
    /// The server closed the connection.
    #[error("server closed the connection")]
    Closed,
}

/// Exponential backoff: `initial · factor^k`, capped at `max`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    /// First delay.
    pub initial: Duration,
    /// Growth factor (≥ 1).
    pub factor: f64,
    /// Largest delay.
    pub max: Duration,
    failures: u32,
}

impl Backoff {
    /// A backoff starting at `initial`.
    pub fn new(initial: Duration, factor: f64, max: Duration) -> Backoff { Backoff { initial, factor: factor.max(1.0), max, failures: 0 } }
    /// The delay before the next attempt, after one more failure.
    pub fn next_delay(&mut self) -> Duration {
        let d = self.initial.as_secs_f64() * self.factor.powi(self.failures.min(64) as i32);
        self.failures = self.failures.saturating_add(1);
        Duration::from_secs_f64(d.min(self.max.as_secs_f64()))
    }
    /// Forget the failures (after a successful connect).
    pub fn reset(&mut self) { self.failures = 0; }
    /// Consecutive failures so far.
    pub fn failures(&self) -> u32 { self.failures }
}

/// What the link does on every connect, in this order: advertise, subscribe, then the
/// `on_connect` frames (the stop commands of every car).
#[derive(Debug, Clone, Default)]
pub struct LinkSetup {
    /// `advertise` operations.
    pub advertise: Vec<Op>,
    /// `subscribe` operations.
    pub subscribe: Vec<Op>,
    /// Frames sent right after subscribing, before the link reports `Connected`.
    pub on_connect: Vec<Op>,
}

/// Something that happened on the link.
#[derive(Debug)]
pub enum LinkEvent {
    /// Connected (or reconnected); the setup frames have been sent. `attempt` counts connects.
    Connected {
        /// 1 for the first connect, 2 for the first reconnect, ...
        attempt: u32,
    },
    /// The link went down (or a connect attempt failed while it was down).
    Disconnected {
        /// Why.
        reason: String,
        /// Whether it was up before (false: a failed attempt).
        was_up: bool,
    },
    /// A frame from the server.
    Frame(Op),
    /// A frame that could not be decoded (the link stays up).
    BadFrame(ProtocolError),
}

type Ws = WebSocket<MaybeTlsStream<TcpStream>>;

/// The rosbridge client (see the module doc).
pub struct Link {
    url: String,
    setup: LinkSetup,
    backoff: Backoff,
    connect_timeout: Duration,
    ws: Option<Ws>,
    next_attempt: Instant,
    connects: u32,
    stable_after: Duration,
    /// When the current connection came up, until it has counted as stable.
    up_since: Option<Instant>,
}

impl Link {
    /// A link to `url` (not connected yet: the first [`poll`](Self::poll) connects); a
    /// connection that stays up for `stable_after` resets the backoff.
    pub fn new(url: &str, setup: LinkSetup, backoff: Backoff, connect_timeout: Duration, stable_after: Duration) -> Link {
        Link { url: url.to_string(), setup, backoff, connect_timeout, ws: None, next_attempt: Instant::now(), connects: 0, stable_after, up_since: None }
    }

    /// The backoff's consecutive failures (connections that did not stay up count too).
    pub fn backoff_failures(&self) -> u32 { self.backoff.failures() }

    /// Whether the link is up.
    pub fn is_connected(&self) -> bool { self.ws.is_some() }

    /// Number of successful connects so far.
    pub fn connects(&self) -> u32 { self.connects }

    fn open(&self) -> Result<Ws, LinkError> {
        let bad = |reason: &str| LinkError::BadUrl { url: self.url.clone(), reason: reason.to_string() };
        let req = self.url.as_str().into_client_request().map_err(|e| bad(&e.to_string()))?;
        let uri = req.uri();
        if uri.scheme_str() != Some("ws") {
            return Err(bad("only ws:// is supported"));
        }
        let host = uri.host().ok_or_else(|| bad("no host"))?.trim_start_matches('[').trim_end_matches(']').to_string();
        let port = uri.port_u16().unwrap_or(80);
        let addrs: Vec<_> = (host.as_str(), port)
            .to_socket_addrs()
            .map_err(|source| LinkError::Connect { url: self.url.clone(), source })?
            .collect();
        let mut last = None;
        let mut stream = None;
        for a in addrs {
            match TcpStream::connect_timeout(&a, self.connect_timeout) {
                Ok(s) => {
                    stream = Some(s);
                    break;
                }
                Err(e) => last = Some(e),
            }
        }
        let stream = stream.ok_or_else(|| LinkError::Connect {
            url: self.url.clone(),
            source: last.unwrap_or_else(|| std::io::Error::new(ErrorKind::NotFound, "no address")),
        })?;
        let io = |source| LinkError::Connect { url: self.url.clone(), source };
        stream.set_nodelay(true).map_err(io)?;
        stream.set_read_timeout(Some(self.connect_timeout)).map_err(io)?;
        stream.set_write_timeout(Some(self.connect_timeout)).map_err(io)?;
        let (ws, _resp) = tungstenite::client(req, MaybeTlsStream::Plain(stream)).map_err(|e| match e {
            tungstenite::HandshakeError::Failure(e) => LinkError::Ws(e),
            tungstenite::HandshakeError::Interrupted(_) => LinkError::Ws(tungstenite::Error::Io(std::io::Error::new(ErrorKind::TimedOut, "handshake timed out"))),
        })?;
        if let MaybeTlsStream::Plain(s) = ws.get_ref() {
            // Non-blocking from here on: `poll` returns as soon as nothing is pending (a read
            // timeout would be rounded up to the kernel's tick, several milliseconds).
            s.set_nonblocking(true).map_err(io)?;
        }
        Ok(ws)
    }

    fn send_on(ws: &mut Ws, op: &Op) -> Result<(), tungstenite::Error> { ws.send(Message::text(op.encode())) }

    fn drop_link(&mut self, reason: String, out: &mut Vec<LinkEvent>) {
        if let Some(mut ws) = self.ws.take() {
            // Best effort: nothing to do if the peer is already gone.
            let _ = ws.close(None);
            let _ = ws.flush();
        }
        self.up_since = None;
        self.next_attempt = Instant::now() + self.backoff.next_delay();
        out.push(LinkEvent::Disconnected { reason, was_up: true });
    }

    /// Connect if down and due; then read every frame that has arrived. Events go to `out`.
    pub fn poll(&mut self, out: &mut Vec<LinkEvent>) {
        let now = Instant::now();
        if self.ws.is_none() {
            if now < self.next_attempt {
                return;
            }
            match self.open() {
                Ok(mut ws) => {
                    let frames = self.setup.advertise.iter().chain(&self.setup.subscribe).chain(&self.setup.on_connect);
                    let mut res = Ok(());
                    for op in frames {
                        res = Self::send_on(&mut ws, op);
                        if res.is_err() {
                            break;
                        }
                    }
                    match res {
                        Ok(()) => {
                            self.ws = Some(ws);
                            self.up_since = Some(now);
                            self.connects += 1;
                            out.push(LinkEvent::Connected { attempt: self.connects });
                        }
                        Err(e) => {
                            self.next_attempt = now + self.backoff.next_delay();
                            out.push(LinkEvent::Disconnected { reason: format!("setup failed: {e}"), was_up: false });
                            return;
                        }
                    }
                }
                Err(e) => {
                    self.next_attempt = now + self.backoff.next_delay();
                    out.push(LinkEvent::Disconnected { reason: e.to_string(), was_up: false });
                    return;
                }
            }
        }
        if self.up_since.is_some_and(|u| now.duration_since(u) >= self.stable_after) {
            self.up_since = None;
            self.backoff.reset();
        }
        // Push out anything a full send buffer held back, then read until nothing is pending
        // (bounded, so a flood cannot starve the control loop).
        if let Some(ws) = self.ws.as_mut() {
            match ws.flush() {
                Ok(()) => {}
                Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => {}
                Err(e) => {
                    self.drop_link(e.to_string(), out);
                    return;
                }
            }
        }
        for _ in 0..10_000 {
            let Some(ws) = self.ws.as_mut() else { return };
            match ws.read() {
                Ok(Message::Text(t)) => match Op::decode(t.as_str()) {
                    Ok(op) => out.push(LinkEvent::Frame(op)),
                    Err(e) => out.push(LinkEvent::BadFrame(e)),
                },
                Ok(Message::Binary(_)) | Ok(Message::Ping(_)) | Ok(Message::Pong(_)) | Ok(Message::Frame(_)) => {}
                Ok(Message::Close(_)) => {
                    self.drop_link("server closed the connection".into(), out);
                    return;
                }
                Err(tungstenite::Error::Io(e)) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => return,
                Err(e) => {
                    self.drop_link(e.to_string(), out);
                    return;
                }
            }
        }
    }

    /// Send one frame now. Fails (and drops the frame) when the link is down; an I/O error takes
    /// the link down (reported as `Disconnected` in `out`).
    pub fn send(&mut self, op: &Op, out: &mut Vec<LinkEvent>) -> Result<(), LinkError> {
        let Some(ws) = self.ws.as_mut() else { return Err(LinkError::NotConnected) };
        match Self::send_on(ws, op) {
            Ok(()) => Ok(()),
            Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => Ok(()), // buffered, flushed on the next write
            Err(e) => {
                let msg = e.to_string();
                self.drop_link(msg, out);
                Err(LinkError::Ws(e))
            }
        }
    }

    /// Close the connection gracefully: send the close frame and read until the server has
    /// closed too (at most `connect_timeout`), so that frames sent just before (the final stop
    /// commands) are not lost to a TCP reset over unread incoming data.
    pub fn close(&mut self) {
        self.up_since = None;
        if let Some(mut ws) = self.ws.take() {
            let _ = ws.close(None);
            let deadline = Instant::now() + self.connect_timeout;
            while Instant::now() < deadline {
                let _ = ws.flush();
                match ws.read() {
                    Ok(_) => {}
                    Err(tungstenite::Error::Io(e)) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                        std::thread::sleep(Duration::from_micros(500))
                    }
                    Err(_) => break,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_grows_and_caps() {
        let mut b = Backoff::new(Duration::from_millis(100), 2.0, Duration::from_millis(700));
        let d: Vec<u128> = (0..5).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(d, vec![100, 200, 400, 700, 700]);
        b.reset();
        assert_eq!(b.next_delay().as_millis(), 100);
    }
}
