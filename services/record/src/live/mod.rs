//! `ddev run --foxglove` (and `ddev record --foxglove`): the run's topics served live to
//! Foxglove (Open connection → Foxglove WebSocket → ws://ADDR) by the Foxglove SDK's server,
//! the same JSON messages and schemas as the MCAP recording, one channel per topic.
//!
//! - Every channel the view is given is advertised from the start (the caller gives the
//!   topics that have a producer in the run), so that a client subscribed at once receives
//!   every message; each is closed with the view.
//! - The recorder's writer hands each message to the SDK, which queues it for each
//!   subscribed client (a bounded queue per client: a slow client loses its oldest messages,
//!   nobody else anything) and never waits.
//! - The SDK's server runs on a thread of its own at the lowest CPU priority; the
//!   [`gate`] in front of it bounds what a client can do before and after its handshake.
//! - The address alone does not let a client in: the URL printed at the start carries a
//!   random token (`ws://ADDR/?token=…`) that the gate checks, so another user of the
//!   computer, who can reach any loopback port, cannot watch the run.
//! - Read-only: no capability is offered; the SDK answers an unknown channel, a frame it
//!   cannot parse and any client operation with a `status` message.

pub mod gate;

use std::collections::HashMap;
use std::net::{SocketAddr, TcpListener};
use std::sync::Arc;
use std::sync::atomic::Ordering;

use anyhow::Context;

/// Messages a client's queue holds before its oldest are dropped (~2 s of a run's topics).
const CLIENT_QUEUE: usize = 4096;

/// One channel as it is advertised: a topic with its type's JSON Schema.
pub struct LiveChannel {
    pub topic: &'static str,
    pub schema_name: &'static str,
    pub schema: Vec<u8>,
}

/// What the view did, for the summary.
#[derive(Debug, Default, Clone, Copy)]
pub struct LiveStats {
    pub clients: u64,
    pub refused: u64,
    pub refused_token: u64,
    pub closed_flooding: u64,
    pub handshake_timeouts: u64,
    pub closed_oversize: u64,
    pub closed_stalled: u64,
    pub channels: usize,
}

impl std::fmt::Display for LiveStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} connection(s) to {} channel(s); refused {} (full), {} (no token), {} handshake(s) timed out, closed {} (message over 64 KiB), {} (flooding), {} (stalled)",
            self.clients,
            self.channels,
            self.refused,
            self.refused_token,
            self.handshake_timeouts,
            self.closed_oversize,
            self.closed_flooding,
            self.closed_stalled
        )
    }
}

/// The live view's listening socket, bound before any node starts (a taken port is an
/// error up front), and the token a client must give.
pub struct LiveListener {
    socket: TcpListener,
    token: String,
}

impl LiveListener {
    /// The URL to open in Foxglove.
    pub fn url(&self) -> anyhow::Result<String> {
        Ok(format!(
            "ws://{}/?token={}",
            self.socket.local_addr()?,
            self.token
        ))
    }

    pub fn try_clone(&self) -> anyhow::Result<Self> {
        Ok(Self {
            socket: self.socket.try_clone().context("the live view's socket")?,
            token: self.token.clone(),
        })
    }
}

pub fn bind(addr: SocketAddr) -> anyhow::Result<LiveListener> {
    let socket = TcpListener::bind(addr)
        .map_err(|e| anyhow::anyhow!("--foxglove {addr}: cannot listen: {e}"))?;
    socket.set_nonblocking(true)?;
    Ok(LiveListener {
        socket,
        token: token()?,
    })
}

/// 128 random bits as 32 hex digits.
fn token() -> anyhow::Result<String> {
    let mut bytes = [0u8; 16];
    // SAFETY: getrandom(2) writes at most `len` bytes into the buffer we own.
    let n = unsafe { libc::getrandom(bytes.as_mut_ptr().cast(), bytes.len(), 0) };
    anyhow::ensure!(n == 16, "no random bytes for the live view's token");
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

pub struct LiveServer {
    /// The channels advertised, by topic.
    open: HashMap<&'static str, Arc<foxglove::RawChannel>>,
    gate: gate::Gate,
    /// Ends the server's thread (its runtime and every client task).
    stop: Option<std::sync::mpsc::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl LiveServer {
    /// The SDK's server on loopback, the gate on `listener` in front of it.
    pub fn new(listener: LiveListener, channels: Vec<LiveChannel>) -> anyhow::Result<Self> {
        let ctx = foxglove::Context::new();
        let (port_tx, port_rx) = std::sync::mpsc::channel();
        let (stop_tx, stop_rx) = std::sync::mpsc::channel::<()>();
        let server_ctx = ctx.clone();
        let thread = std::thread::Builder::new()
            .name("live-server".into())
            .spawn(move || serve(&server_ctx, &port_tx, &stop_rx))
            .context("the live view's thread")?;
        let port = port_rx
            .recv()
            .context("the live view's server did not start")?
            .context("the live view's server")?;
        let inner = SocketAddr::from(([127, 0, 0, 1], port));
        let mut open = HashMap::new();
        for c in channels {
            let built = ctx
                .channel_builder(c.topic)
                .message_encoding("json")
                .schema(foxglove::Schema::new(c.schema_name, "jsonschema", c.schema))
                .build_raw()
                .with_context(|| format!("the live view's channel {}", c.topic))?;
            open.insert(c.topic, built);
        }
        let gate = gate::Gate::start(listener.socket, inner, listener.token)
            .context("the live view's socket")?;
        Ok(Self {
            open,
            gate,
            stop: Some(stop_tx),
            thread: Some(thread),
        })
    }

    /// A message on `topic`'s channel at `time_ns` (nothing: a topic the view does not have).
    pub fn publish(&mut self, topic: &'static str, time_ns: u64, json: &[u8]) {
        if let Some(channel) = self.open.get(topic) {
            channel.log_with_meta(json, foxglove::PartialMetadata::with_log_time(time_ns));
        }
    }

    /// Close every channel and connection (the run is over).
    pub fn close(mut self) -> LiveStats {
        for c in self.open.values() {
            c.close();
        }
        self.gate.close();
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        let c = self.gate.counts();
        LiveStats {
            clients: c.served.load(Ordering::Relaxed),
            refused: c.refused_full.load(Ordering::Relaxed),
            refused_token: c.refused_token.load(Ordering::Relaxed),
            closed_flooding: c.closed_flooding.load(Ordering::Relaxed),
            handshake_timeouts: c.handshake_timeouts.load(Ordering::Relaxed),
            closed_oversize: c.closed_oversize.load(Ordering::Relaxed),
            closed_stalled: c.closed_stalled.load(Ordering::Relaxed),
            channels: self.open.len(),
        }
    }
}

/// The server's thread: a runtime of one thread at nice 19 that runs the SDK's server (its
/// accept loop and a task per client) until told to stop.
fn serve(
    ctx: &Arc<foxglove::Context>,
    port: &std::sync::mpsc::Sender<anyhow::Result<u16>>,
    stop: &std::sync::mpsc::Receiver<()>,
) {
    ddev_runtime::rt::lowest_priority();
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build();
    let runtime = match runtime {
        Ok(r) => r,
        Err(e) => {
            let _ = port.send(Err(e.into()));
            return;
        }
    };
    runtime.block_on(async {
        let started = foxglove::WebSocketServer::new()
            .context(ctx)
            .name(format!("ddev {}", env!("CARGO_PKG_VERSION")))
            .bind("127.0.0.1", 0)
            .message_backlog_size(CLIENT_QUEUE)
            .start()
            .await;
        let server = match started {
            Ok(s) => s,
            Err(e) => {
                let _ = port.send(Err(anyhow::anyhow!("{e}")));
                return;
            }
        };
        let _ = port.send(Ok(server.port()));
        // poll the stop channel without blocking the runtime's one thread
        while let Err(std::sync::mpsc::TryRecvError::Empty) = stop.try_recv() {
            tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        }
        server.stop().wait().await;
    });
}

struct ChannelOf;

impl ddev_types::PayloadVisitor for ChannelOf {
    type Out = LiveChannel;
    fn visit<T: ddev_types::Message>(self, topic: ddev_types::Topic<T>) -> LiveChannel {
        LiveChannel {
            topic: topic.name,
            schema_name: topic.type_name,
            schema: crate::mcap_out::schema_json::<T>(),
        }
    }
}

/// A channel for every topic of the topic table.
pub fn topic_channels() -> Vec<LiveChannel> {
    ddev_types::all_topics()
        .filter_map(|t| ddev_types::visit_payload(t, ChannelOf))
        .collect()
}
