//! `ddev run --foxglove`: the run's topics served live on the Foxglove WebSocket protocol
//! (`foxglove.websocket.v1`; Foxglove → Open connection → Foxglove WebSocket). The same JSON
//! messages and JSON Schemas as the MCAP recording, one channel per topic.
//!
//! Read-only: the server offers no capability (no client publishing, parameters or
//! services) and ignores every client operation but subscribe/unsubscribe. It lives in the
//! recorder's low-priority writer thread and never blocks: a client whose socket does not
//! keep up (a write backlog over [`MAX_BACKLOG`]) is disconnected, at most [`MAX_CLIENTS`]
//! are served, a client message over [`MAX_CLIENT_MESSAGE`] closes the connection, and a
//! handshake has [`HANDSHAKE_TIMEOUT`].

use std::collections::HashMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::Duration;

use serde::Deserialize;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message as WsMessage, WebSocket};

/// The protocol's WebSocket subprotocol.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
pub const MAX_CLIENTS: usize = 8;
pub const MAX_CLIENT_MESSAGE: usize = 64 * 1024;
pub const MAX_BACKLOG: usize = 8 << 20;
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(2);
/// The binary opcode of a Message Data frame.
const MESSAGE_DATA: u8 = 0x01;

/// One channel as advertised: a topic with its type's JSON Schema.
pub struct LiveChannel {
    pub topic: &'static str,
    pub schema_name: &'static str,
    pub schema: Vec<u8>,
}

struct Client {
    ws: WebSocket<TcpStream>,
    /// Subscription id per channel id.
    subs: HashMap<u32, u32>,
}

/// What the server did, for `ddev run`'s summary.
#[derive(Debug, Default, Clone, Copy)]
pub struct LiveStats {
    pub clients: u64,
    pub refused: u64,
    pub dropped: u64,
    pub sent: u64,
}

pub struct LiveServer {
    listener: TcpListener,
    channels: Vec<LiveChannel>,
    by_topic: HashMap<&'static str, u32>,
    clients: Vec<Client>,
    session: String,
    pub stats: LiveStats,
}

/// The listening socket, bound before any node starts (a taken port is an error up front).
pub fn bind(addr: SocketAddr) -> anyhow::Result<TcpListener> {
    let listener = TcpListener::bind(addr)
        .map_err(|e| anyhow::anyhow!("--foxglove {addr}: cannot listen: {e}"))?;
    listener.set_nonblocking(true)?;
    Ok(listener)
}

#[derive(Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
enum ClientOp {
    Subscribe {
        subscriptions: Vec<Subscription>,
    },
    Unsubscribe {
        #[serde(rename = "subscriptionIds")]
        subscription_ids: Vec<u32>,
    },
}

#[derive(Deserialize)]
struct Subscription {
    id: u32,
    #[serde(rename = "channelId")]
    channel_id: u32,
}

impl LiveServer {
    /// Channel ids are 1.. in `channels`' order.
    pub fn new(listener: TcpListener, channels: Vec<LiveChannel>) -> std::io::Result<Self> {
        let addr = listener.local_addr()?;
        let by_topic = channels
            .iter()
            .enumerate()
            .map(|(i, c)| (c.topic, i as u32 + 1))
            .collect();
        Ok(Self {
            listener,
            channels,
            by_topic,
            clients: Vec::new(),
            session: format!("{}-{}", std::process::id(), addr.port()),
            stats: LiveStats::default(),
        })
    }

    /// New connections, then what the clients asked.
    pub fn poll(&mut self) {
        loop {
            match self.listener.accept() {
                Ok((stream, _)) if self.clients.len() >= MAX_CLIENTS => {
                    drop(stream);
                    self.stats.refused += 1;
                }
                Ok((stream, _)) => match self.handshake(stream) {
                    Some(c) => {
                        self.clients.push(c);
                        self.stats.clients += 1;
                    }
                    None => self.stats.refused += 1,
                },
                Err(_) => break, // WouldBlock (none waiting) or a failed accept
            }
        }
        let n = self.channels.len() as u32;
        self.clients.retain_mut(|c| read_ops(c, n));
    }

    /// A message on `topic`'s channel to every client subscribed to it.
    pub fn publish(&mut self, topic: &str, time_ns: u64, json: &[u8]) {
        let Some(&channel) = self.by_topic.get(topic) else {
            return;
        };
        let before = self.clients.len();
        let mut sent = 0;
        self.clients.retain_mut(|c| {
            let Some(&sub) = c.subs.get(&channel) else {
                return true;
            };
            let mut frame = Vec::with_capacity(13 + json.len());
            frame.push(MESSAGE_DATA);
            frame.extend_from_slice(&sub.to_le_bytes());
            frame.extend_from_slice(&time_ns.to_le_bytes());
            frame.extend_from_slice(json);
            sent += 1;
            write_ok(c.ws.write(WsMessage::binary(frame)))
        });
        self.stats.sent += sent;
        self.stats.dropped += (before - self.clients.len()) as u64;
    }

    /// Send what the sockets take now (the rest on the next call).
    pub fn flush(&mut self) {
        let before = self.clients.len();
        self.clients.retain_mut(|c| write_ok(c.ws.flush()));
        self.stats.dropped += (before - self.clients.len()) as u64;
    }

    /// Close every connection (the run is over).
    pub fn close(mut self) -> LiveStats {
        for c in &mut self.clients {
            let _ = c.ws.close(None);
            let _ = c.ws.flush();
        }
        self.stats
    }

    /// The WebSocket handshake (the client must offer the protocol), then Server Info and
    /// one Advertise with every channel; None: refused.
    fn handshake(&self, stream: TcpStream) -> Option<Client> {
        stream.set_nonblocking(false).ok()?;
        stream.set_read_timeout(Some(HANDSHAKE_TIMEOUT)).ok()?;
        stream.set_write_timeout(Some(HANDSHAKE_TIMEOUT)).ok()?;
        let _ = stream.set_nodelay(true);
        let config = WebSocketConfig::default()
            .max_message_size(Some(MAX_CLIENT_MESSAGE))
            .max_frame_size(Some(MAX_CLIENT_MESSAGE))
            .max_write_buffer_size(MAX_BACKLOG);
        let mut ws =
            tungstenite::accept_hdr_with_config(stream, select_subprotocol, Some(config)).ok()?;
        let hello = [self.server_info(), self.advertise()];
        for text in hello {
            ws.send(WsMessage::text(text)).ok()?;
        }
        ws.get_mut().set_nonblocking(true).ok()?;
        Some(Client {
            ws,
            subs: HashMap::new(),
        })
    }

    fn server_info(&self) -> String {
        serde_json::json!({
            "op": "serverInfo",
            "name": format!("ddev run {}", env!("CARGO_PKG_VERSION")),
            "capabilities": [],
            "metadata": {},
            "sessionId": self.session,
        })
        .to_string()
    }

    fn advertise(&self) -> String {
        let channels: Vec<_> = self
            .channels
            .iter()
            .enumerate()
            .map(|(i, c)| {
                serde_json::json!({
                    "id": i + 1,
                    "topic": c.topic,
                    "encoding": "json",
                    "schemaName": c.schema_name,
                    "schema": String::from_utf8_lossy(&c.schema),
                    "schemaEncoding": "jsonschema",
                })
            })
            .collect();
        serde_json::json!({ "op": "advertise", "channels": channels }).to_string()
    }
}

/// Accept the connection only with Foxglove's subprotocol, and name it in the response.
#[allow(clippy::result_large_err)] // tungstenite's callback signature
fn select_subprotocol(req: &Request, mut resp: Response) -> Result<Response, ErrorResponse> {
    let offered = req
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut refusal = ErrorResponse::new(Some(format!("subprotocol {SUBPROTOCOL} required")));
        *refusal.status_mut() = tungstenite::http::StatusCode::BAD_REQUEST;
        return Err(refusal);
    }
    resp.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
    );
    Ok(resp)
}

/// Every operation the client has sent; false: the connection is over (closed, broken or a
/// protocol error).
fn read_ops(c: &mut Client, channels: u32) -> bool {
    loop {
        match c.ws.read() {
            Ok(WsMessage::Text(text)) => {
                // anything else (publishing, parameters, services) is not offered: ignored
                match serde_json::from_str::<ClientOp>(text.as_str()) {
                    Ok(ClientOp::Subscribe { subscriptions }) => {
                        for s in subscriptions {
                            if (1..=channels).contains(&s.channel_id) {
                                c.subs.insert(s.channel_id, s.id);
                            }
                        }
                    }
                    Ok(ClientOp::Unsubscribe { subscription_ids }) => {
                        c.subs.retain(|_, id| !subscription_ids.contains(id));
                    }
                    Err(_) => {}
                }
            }
            Ok(_) => {} // binary (client publishing is not offered), ping/pong
            Err(tungstenite::Error::Io(e)) if e.kind() == ErrorKind::WouldBlock => return true,
            Err(_) => return false,
        }
    }
}

/// A write or flush went well, or only has to wait for the socket.
fn write_ok(r: tungstenite::Result<()>) -> bool {
    match r {
        Ok(()) => true,
        Err(tungstenite::Error::Io(e)) => e.kind() == ErrorKind::WouldBlock,
        Err(_) => false, // the backlog is full, or the connection is gone
    }
}

struct ChannelOf;

impl ddev_types::PayloadVisitor for ChannelOf {
    type Out = LiveChannel;
    fn visit<T: ddev_types::Message>(self, topic: &'static ddev_types::Topic) -> LiveChannel {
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
