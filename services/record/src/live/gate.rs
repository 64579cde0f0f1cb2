//! The live view's front door. The Foxglove SDK's server serves each client from a task of
//! its own with a bounded queue, but it gives a handshake no time limit and takes frames of
//! any size; the gate in front of it does. It listens on the address the user named and
//! passes a connection on to the SDK's server (on loopback) only once the client has sent its
//! whole WebSocket request: within [`HANDSHAKE_TIMEOUT`] and [`MAX_REQUEST`] bytes, with the
//! run's token in its URL (another gets 403). It serves at most [`MAX_CLIENTS`] at a time
//! (the next is told 503 and closed) and has at most [`MAX_PENDING`] handshakes open. It
//! closes a client that sends a message over [`MAX_CLIENT_MESSAGE`] (its fragments added
//! up), more than [`MAX_FRAMES_PER_S`] frames or [`MAX_BYTES_PER_S`] a second (a flood of
//! pings makes the server queue a pong for each), and one that has taken nothing of what it
//! was sent for [`STALLED`] (counted once the buffers between are full: the gate keeps its
//! own send buffer small; the client's receive buffer is its kernel's to size).
//!
//! Each served client costs two threads that copy its bytes, each pending handshake one; none
//! of them is the recorder's, so no client can cost the recording a message.

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub const MAX_CLIENTS: usize = 8;
pub const MAX_PENDING: usize = 32;
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(1);
pub const MAX_REQUEST: usize = 8 * 1024;
pub const MAX_CLIENT_MESSAGE: u64 = 64 * 1024;
/// A client's frames a second, on average over [`RATE_WINDOW`] (a viewer sends a few).
pub const MAX_FRAMES_PER_S: u64 = 100;
/// A client's bytes a second, on average over [`RATE_WINDOW`].
pub const MAX_BYTES_PER_S: u64 = 256 * 1024;
/// The window the rates are averaged over (a burst within it is allowed).
pub const RATE_WINDOW: Duration = Duration::from_secs(2);
/// The kernel's send buffer for a client (it doubles what it is given): a quarter of a
/// second of a run's topics, where the kernel would grow it to 4 MiB (seconds of them).
const CLIENT_SNDBUF: libc::c_int = 128 * 1024;
/// A client that reads nothing of what it is sent for this long is closed.
pub const STALLED: Duration = Duration::from_secs(5);

/// What the gate did, for the run's summary.
#[derive(Debug, Default)]
pub struct GateCounts {
    pub served: AtomicU64,
    pub refused_full: AtomicU64,
    pub refused_token: AtomicU64,
    pub closed_flooding: AtomicU64,
    pub handshake_timeouts: AtomicU64,
    pub closed_oversize: AtomicU64,
    pub closed_stalled: AtomicU64,
}

struct Shared {
    inner: SocketAddr,
    /// What a request's URL must carry: `token=<the run's token>`.
    token: String,
    stop: AtomicBool,
    clients: AtomicUsize,
    pending: AtomicUsize,
    counts: GateCounts,
    /// Every open connection (both ends, by a number of its own), shut down when the gate
    /// closes; a connection's are dropped when it ends, which closes its sockets.
    open: Mutex<Vec<(u64, TcpStream)>>,
    next_id: AtomicU64,
}

pub struct Gate {
    shared: Arc<Shared>,
    acceptor: Option<JoinHandle<()>>,
}

impl Gate {
    /// Pass connections from `listener` (the user's address) to the server at `inner`.
    pub fn start(listener: TcpListener, inner: SocketAddr, token: String) -> std::io::Result<Self> {
        listener.set_nonblocking(true)?;
        let shared = Arc::new(Shared {
            inner,
            token: format!("token={token}"),
            stop: AtomicBool::new(false),
            clients: AtomicUsize::new(0),
            pending: AtomicUsize::new(0),
            counts: GateCounts::default(),
            open: Mutex::new(Vec::new()),
            next_id: AtomicU64::new(0),
        });
        let s = shared.clone();
        let acceptor = std::thread::Builder::new()
            .name("live-gate".into())
            .spawn(move || accept_loop(&listener, &s))?;
        Ok(Self {
            shared,
            acceptor: Some(acceptor),
        })
    }

    pub fn counts(&self) -> &GateCounts {
        &self.shared.counts
    }

    /// Stop accepting and close every connection.
    pub fn close(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(a) = self.acceptor.take() {
            let _ = a.join();
        }
        if let Ok(open) = self.shared.open.lock() {
            for (_, s) in open.iter() {
                let _ = s.shutdown(Shutdown::Both);
            }
        }
    }
}

impl Drop for Gate {
    fn drop(&mut self) {
        self.close();
    }
}

fn accept_loop(listener: &TcpListener, s: &Arc<Shared>) {
    while !s.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                if s.pending.load(Ordering::Relaxed) >= MAX_PENDING {
                    s.counts.handshake_timeouts.fetch_add(1, Ordering::Relaxed);
                    continue; // dropped: closed at once
                }
                s.pending.fetch_add(1, Ordering::Relaxed);
                let shared = s.clone();
                let spawned =
                    std::thread::Builder::new()
                        .name("live-conn".into())
                        .spawn(move || {
                            let r = serve(stream, &shared);
                            if r.is_none() {
                                shared.pending.fetch_sub(1, Ordering::Relaxed);
                            }
                        });
                if spawned.is_err() {
                    s.pending.fetch_sub(1, Ordering::Relaxed);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

/// One connection: its request within the limits, then both directions copied until either
/// end closes. `None` when it never became a client (still counted as pending by the caller).
fn serve(client: TcpStream, s: &Arc<Shared>) -> Option<()> {
    let _ = client.set_nodelay(true);
    let Some(request) = read_request(&client) else {
        s.counts.handshake_timeouts.fetch_add(1, Ordering::Relaxed);
        return None;
    };
    // a client now: no longer pending
    s.pending.fetch_sub(1, Ordering::Relaxed);
    if !carries_token(&request, &s.token) {
        s.counts.refused_token.fetch_add(1, Ordering::Relaxed);
        let mut c = &client;
        let _ = c
            .write_all(b"HTTP/1.1 403 Forbidden\r\nContent-Length: 0\r\nConnection: close\r\n\r\n");
        return Some(());
    }
    if s.clients.fetch_add(1, Ordering::Relaxed) >= MAX_CLIENTS {
        s.clients.fetch_sub(1, Ordering::Relaxed);
        s.counts.refused_full.fetch_add(1, Ordering::Relaxed);
        let mut c = &client;
        let _ = c.write_all(
            b"HTTP/1.1 503 Service Unavailable\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
        );
        return Some(());
    }
    pass_on(client, &request, s);
    s.clients.fetch_sub(1, Ordering::Relaxed);
    Some(())
}

/// Whether the request line's URL has `token` among its query's parameters.
fn carries_token(request: &[u8], token: &str) -> bool {
    let line = request.split(|b| *b == b'\r').next().unwrap_or_default();
    let Ok(line) = std::str::from_utf8(line) else {
        return false;
    };
    let target = line.split(' ').nth(1).unwrap_or_default();
    target
        .split_once('?')
        .is_some_and(|(_, query)| query.split('&').any(|p| p == token))
}

/// The client's HTTP request, up to its blank line, within the time and size limits.
fn read_request(client: &TcpStream) -> Option<Vec<u8>> {
    let deadline = Instant::now() + HANDSHAKE_TIMEOUT;
    let mut request = Vec::with_capacity(1024);
    let mut buf = [0u8; 1024];
    let mut c = client;
    while !request.windows(4).any(|w| w == b"\r\n\r\n") {
        let left = deadline.checked_duration_since(Instant::now())?;
        client
            .set_read_timeout(Some(left.max(Duration::from_millis(1))))
            .ok()?;
        let n = c.read(&mut buf).ok()?;
        if n == 0 || request.len() + n > MAX_REQUEST {
            return None;
        }
        request.extend_from_slice(&buf[..n]);
    }
    client.set_read_timeout(None).ok()?;
    Some(request)
}

/// The request to the server, then the bytes both ways until either end closes.
fn pass_on(client: TcpStream, request: &[u8], s: &Arc<Shared>) {
    let Ok(mut server) = TcpStream::connect(s.inner) else {
        return;
    };
    let _ = server.set_nodelay(true);
    small_send_buffer(&client);
    if server.write_all(request).is_err() {
        return;
    }
    let (Ok(client_w), Ok(server_r)) = (client.try_clone(), server.try_clone()) else {
        return;
    };
    s.counts.served.fetch_add(1, Ordering::Relaxed);
    let id = s.next_id.fetch_add(1, Ordering::Relaxed);
    if let Ok(mut open) = s.open.lock() {
        open.extend(client.try_clone().ok().map(|c| (id, c)));
        open.extend(server.try_clone().ok().map(|c| (id, c)));
    }
    let shared = s.clone();
    let down = std::thread::Builder::new()
        .name("live-down".into())
        .spawn(move || to_client(server_r, client_w, &shared));
    from_client(&client, &server, s);
    let _ = client.shutdown(Shutdown::Both);
    let _ = server.shutdown(Shutdown::Both);
    if let Ok(d) = down {
        let _ = d.join();
    }
    // the last handles of this connection: closed (a client still sending gets a reset,
    // not a full window it waits on)
    if let Ok(mut open) = s.open.lock() {
        open.retain(|(i, _)| *i != id);
    }
}

/// A small kernel send buffer on a client's socket: a client that stops reading fills it in
/// a fraction of a second, and the write timeout then counts the time it reads nothing.
fn small_send_buffer(socket: &TcpStream) {
    use std::os::fd::AsRawFd;
    let size = CLIENT_SNDBUF;
    // SAFETY: setsockopt(2) on a socket we own, with a c_int of the size given.
    unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_SNDBUF,
            std::ptr::from_ref(&size).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
}

/// The server's bytes to the client; a client that takes nothing for [`STALLED`] is closed.
fn to_client(mut server: TcpStream, mut client: TcpStream, s: &Shared) {
    let _ = client.set_write_timeout(Some(STALLED));
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        let n = match server.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        match client.write_all(&buf[..n]) {
            Ok(()) => {}
            Err(e) => {
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) {
                    s.counts.closed_stalled.fetch_add(1, Ordering::Relaxed);
                }
                break;
            }
        }
    }
    let _ = client.shutdown(Shutdown::Both);
    let _ = server.shutdown(Shutdown::Both);
}

/// The client's frames to the server, each checked for its size and rate on the way.
fn from_client(client: &TcpStream, server: &TcpStream, s: &Shared) {
    let (mut c, mut sv) = (client, server);
    let mut frames = FrameSizes::default();
    let mut rate = Rate::new(Instant::now());
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        let n = match c.read(&mut buf) {
            Ok(0) | Err(_) => return,
            Ok(n) => n,
        };
        let before = frames.frames;
        if frames.feed(&buf[..n]).is_err() {
            s.counts.closed_oversize.fetch_add(1, Ordering::Relaxed);
            return;
        }
        if !rate.allows(Instant::now(), frames.frames - before, n as u64) {
            s.counts.closed_flooding.fetch_add(1, Ordering::Relaxed);
            return;
        }
        if sv.write_all(&buf[..n]).is_err() {
            return;
        }
    }
}

/// A WebSocket frame stream's headers, followed through the bytes as they come: each
/// frame's payload length is checked as soon as its header is whole, and the frames of a
/// fragmented message are added up.
#[derive(Default)]
struct FrameSizes {
    /// Header bytes of the frame being read (at most 14).
    header: Vec<u8>,
    /// Payload bytes of the current frame still to come.
    payload_left: u64,
    /// The data message so far (its fragments up to the current frame).
    message: u64,
    /// Frame headers seen.
    frames: u64,
}

impl FrameSizes {
    /// Follow `bytes`; `Err` with the size at a message over [`MAX_CLIENT_MESSAGE`].
    fn feed(&mut self, mut bytes: &[u8]) -> Result<(), u64> {
        while !bytes.is_empty() {
            if self.payload_left > 0 {
                let take = usize::try_from(self.payload_left)
                    .unwrap_or(usize::MAX)
                    .min(bytes.len());
                self.payload_left -= take as u64;
                bytes = &bytes[take..];
                continue;
            }
            self.header.push(bytes[0]);
            bytes = &bytes[1..];
            if let Some(len) = frame_length(&self.header) {
                self.frames += 1;
                let (fin, opcode) = (self.header[0] & 0x80 != 0, self.header[0] & 0x0f);
                // a control frame (close, ping, pong) stands alone, between fragments too
                let size = if opcode >= 8 {
                    len
                } else {
                    self.message = self.message.saturating_add(len);
                    self.message
                };
                if size > MAX_CLIENT_MESSAGE {
                    return Err(size);
                }
                if opcode < 8 && fin {
                    self.message = 0;
                }
                self.payload_left = len;
                self.header.clear();
            }
        }
        Ok(())
    }
}

/// A client's frames and bytes against their budgets: each window of [`RATE_WINDOW`] may
/// hold that many seconds of [`MAX_FRAMES_PER_S`] and [`MAX_BYTES_PER_S`].
struct Rate {
    window_start: Instant,
    frames: u64,
    bytes: u64,
}

impl Rate {
    fn new(now: Instant) -> Self {
        Self {
            window_start: now,
            frames: 0,
            bytes: 0,
        }
    }

    /// Add `frames` and `bytes` at `now`; false once a window holds more than allowed.
    fn allows(&mut self, now: Instant, frames: u64, bytes: u64) -> bool {
        if now.duration_since(self.window_start) >= RATE_WINDOW {
            *self = Self::new(now);
        }
        self.frames += frames;
        self.bytes += bytes;
        let secs = RATE_WINDOW.as_secs();
        self.frames <= MAX_FRAMES_PER_S * secs && self.bytes <= MAX_BYTES_PER_S * secs
    }
}

/// A frame's payload length once its header is whole (None: more header bytes to come).
fn frame_length(h: &[u8]) -> Option<u64> {
    if h.len() < 2 {
        return None;
    }
    let masked = h[1] & 0x80 != 0;
    let mask = if masked { 4 } else { 0 };
    let (len, ext) = match h[1] & 0x7f {
        126 => (None, 2),
        127 => (None, 8),
        n => (Some(u64::from(n)), 0),
    };
    if h.len() < 2 + ext + mask {
        return None;
    }
    Some(len.unwrap_or_else(|| {
        h[2..2 + ext]
            .iter()
            .fold(0u64, |v, b| (v << 8) | u64::from(*b))
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(len: u64) -> Vec<u8> {
        let mut f = vec![0x81];
        match len {
            0..=125 => f.push(0x80 | len as u8),
            126..=65535 => {
                f.push(0x80 | 126);
                f.extend_from_slice(&(len as u16).to_be_bytes());
            }
            _ => {
                f.push(0x80 | 127);
                f.extend_from_slice(&len.to_be_bytes());
            }
        }
        f.extend_from_slice(&[1, 2, 3, 4]); // mask
        f.extend(std::iter::repeat_n(b'x', len.min(200_000) as usize));
        f
    }

    #[test]
    fn frames_are_followed_byte_by_byte_and_a_large_one_is_caught_at_its_header() {
        let mut s = FrameSizes::default();
        let mut stream = frame(10);
        stream.extend(frame(300));
        stream.extend(frame(MAX_CLIENT_MESSAGE));
        // a byte at a time: headers split anywhere
        for b in &stream {
            assert_eq!(s.feed(std::slice::from_ref(b)), Ok(()));
        }
        assert_eq!(
            s.feed(&frame(MAX_CLIENT_MESSAGE + 1)[..14]),
            Err(MAX_CLIENT_MESSAGE + 1)
        );
        let mut s = FrameSizes::default();
        assert_eq!(s.feed(&frame(1 << 40)[..14]), Err(1 << 40));
    }

    #[test]
    fn the_fragments_of_a_message_add_up_and_a_ping_between_them_does_not() {
        let mut s = FrameSizes::default();
        let fragment = |first: bool, fin: bool, len: u64| {
            let mut f = frame(len);
            f[0] = u8::from(fin) << 7 | if first { 1 } else { 0 };
            f
        };
        // 40 KiB + a ping + 20 KiB, finished: 60 KiB, allowed; then a new message
        assert_eq!(s.feed(&fragment(true, false, 40 * 1024)), Ok(()));
        let mut ping = frame(10);
        ping[0] = 0x89;
        assert_eq!(s.feed(&ping), Ok(()));
        assert_eq!(s.feed(&fragment(false, true, 20 * 1024)), Ok(()));
        assert_eq!(s.feed(&fragment(true, false, 60 * 1024)), Ok(()));
        // its next fragment takes it past 64 KiB: caught at that fragment's header
        assert_eq!(
            s.feed(&fragment(false, false, 5 * 1024)[..8]),
            Err(65 * 1024)
        );
        assert_eq!(s.frames, 5);
    }

    #[test]
    fn a_flood_is_caught_within_a_window_and_a_viewers_pace_never() {
        let t0 = Instant::now();
        let mut r = Rate::new(t0);
        // a viewer: a few frames a second for a minute
        for i in 0..600u64 {
            assert!(r.allows(t0 + Duration::from_millis(100 * i), 1, 200));
        }
        let mut r = Rate::new(t0);
        let secs = RATE_WINDOW.as_secs();
        assert!(r.allows(t0, MAX_FRAMES_PER_S * secs, 1000));
        assert!(!r.allows(t0 + Duration::from_millis(10), 1, 10));
    }

    #[test]
    fn the_token_must_be_a_parameter_of_the_requests_url() {
        let t = "token=abc";
        assert!(carries_token(
            b"GET /?token=abc HTTP/1.1\r\nHost: x\r\n\r\n",
            t
        ));
        assert!(carries_token(
            b"GET /live?x=1&token=abc HTTP/1.1\r\n\r\n",
            t
        ));
        assert!(!carries_token(b"GET / HTTP/1.1\r\nX: token=abc\r\n\r\n", t));
        assert!(!carries_token(b"GET /?token=abcd HTTP/1.1\r\n\r\n", t));
        assert!(!carries_token(b"GET /?token=ab HTTP/1.1\r\n\r\n", t));
    }
}
