//! `ddev run --foxglove`: a real WebSocket client (tungstenite) speaks the Foxglove SDK's
//! protocol (`foxglove.sdk.v1`) to a running realtime stack — Server Info, Advertise of every
//! topic the run publishes with its JSON Schema, Subscribe — and receives
//! `ddev/plant/vehicle_state` decoded, tick after tick, at the tick rate; the derived latency
//! channel carries every hop. The server is read-only (a client's publishing is answered
//! with an error status), refuses a client without the protocol, and a taken port is an
//! error before anything starts. The shipped layout names only topics and fields the server
//! advertises. Beside a real client, a slow handshake, eight silent connections and a client
//! that sends a frame over 64 KiB cost the real client nothing and the recording nothing.

#![allow(clippy::unwrap_used)]

mod common;

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpStream};
use std::process::Stdio;
use std::time::{Duration, Instant};

use common::*;
use serde_json::Value;
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// Where a run's live view listens, and the URL it printed (with its token).
#[derive(Clone)]
struct Live {
    addr: SocketAddr,
    url: String,
}

impl Live {
    /// From a line `… live view on ws://ADDR/?token=T …`.
    fn of_line(line: &str) -> Option<Self> {
        let url = line
            .split("live view on ")
            .nth(1)?
            .split_whitespace()
            .next()?;
        let addr = url.strip_prefix("ws://")?.split('/').next()?.parse().ok()?;
        Some(Self {
            addr,
            url: url.to_string(),
        })
    }
}

fn connect(live: &Live, protocol: Option<&str>) -> tungstenite::Result<WebSocket<TcpStream>> {
    connect_to(live.addr, &live.url, protocol)
}

fn connect_to(
    addr: SocketAddr,
    url: &str,
    protocol: Option<&str>,
) -> tungstenite::Result<WebSocket<TcpStream>> {
    let mut req = url.into_client_request()?;
    if let Some(p) = protocol {
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", p.parse().unwrap());
    }
    let stream = TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let (ws, resp) = tungstenite::client(req, stream).map_err(|e| match e {
        tungstenite::HandshakeError::Failure(e) => e,
        tungstenite::HandshakeError::Interrupted(_) => panic!("interrupted"),
    })?;
    assert_eq!(resp.headers()["Sec-WebSocket-Protocol"], SUBPROTOCOL);
    Ok(ws)
}

fn next_json(ws: &mut WebSocket<TcpStream>) -> Value {
    loop {
        if let Message::Text(t) = ws.read().unwrap() {
            return serde_json::from_str(t.as_str()).unwrap();
        }
    }
}

/// The properties of a JSON Schema object, following `$ref`s into `$defs`.
fn field<'a>(root: &'a Value, schema: &'a Value, name: &str) -> Option<&'a Value> {
    let schema = resolve(root, schema);
    // a map's keys are the data's (checked against a message below)
    let p = match schema.get("properties").and_then(|p| p.get(name)) {
        Some(p) => p,
        None => schema
            .get("additionalProperties")
            .filter(|a| a.is_object())?,
    };
    Some(resolve(root, p))
}

fn resolve<'a>(root: &'a Value, s: &'a Value) -> &'a Value {
    let s = match s.get("anyOf").or(s.get("oneOf")) {
        Some(Value::Array(v)) => v.iter().find(|x| x["type"] != "null").unwrap_or(s),
        _ => s,
    };
    match s.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let name = r.rsplit('/').next().unwrap();
            resolve(root, &root["$defs"][name])
        }
        None => s,
    }
}

/// `topic.a.b[0].c` against the advertised schemas: the topic is a channel, every field is in
/// its schema (an index steps into an array's items).
fn path_resolves(path: &str, schemas: &HashMap<String, Value>) -> Result<(), String> {
    let (topic, rest) = schemas
        .keys()
        .filter(|t| path.starts_with(&format!("{t}.")))
        .max_by_key(|t| t.len())
        .map(|t| (t, &path[t.len() + 1..]))
        .ok_or_else(|| format!("{path}: no advertised topic"))?;
    let root = &schemas[topic];
    let mut at = root;
    for part in rest.split('.') {
        let (name, indexed) = match part.split_once('[') {
            Some((n, _)) => (n, true),
            None => (part, false),
        };
        at = field(root, at, name).ok_or_else(|| format!("{path}: no field {name}"))?;
        if indexed {
            at = resolve(
                root,
                at.get("items")
                    .ok_or(format!("{path}: {name} not an array"))?,
            );
        }
    }
    Ok(())
}

#[test]
fn a_foxglove_client_receives_the_run_live() {
    let (out, p) = (out_dir("foxglove"), prefix("foxglove"));
    let mut child = ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--dyc",
            "--duration",
            "6",
            "--foxglove",
            "127.0.0.1:0",
        ],
        &out,
        &p,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    // the address it listens on, from its first lines
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let live = loop {
        let mut line = String::new();
        assert!(
            stderr.read_line(&mut line).unwrap() > 0,
            "no live-view line"
        );
        if let Some(l) = Live::of_line(&line) {
            break l;
        }
    };
    let drain = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut rest);
        rest
    });
    // without the protocol: refused
    assert!(connect(&live, None).is_err());
    // without the token, or with another: forbidden
    let addr = live.addr;
    for url in [format!("ws://{addr}/"), format!("ws://{addr}/?token=0123")] {
        match connect_to(addr, &url, Some(SUBPROTOCOL)) {
            Err(tungstenite::Error::Http(r)) => assert_eq!(r.status(), 403, "{url}"),
            other => panic!("{url}: {:?}", other.map(|_| ())),
        }
    }
    let mut ws = connect(&live, Some(SUBPROTOCOL)).unwrap();
    let info = next_json(&mut ws);
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert_eq!(
        info["capabilities"],
        serde_json::json!([]),
        "read-only: {info}"
    );
    let adv = next_json(&mut ws);
    assert_eq!(adv["op"], "advertise", "{adv}");
    let mut ids = HashMap::new();
    let mut schemas = HashMap::new();
    for c in adv["channels"].as_array().unwrap() {
        assert_eq!(c["encoding"], "json");
        assert_eq!(c["schemaEncoding"], "jsonschema");
        let topic = c["topic"].as_str().unwrap().to_string();
        let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        // the viewer's own parser takes it, or it drops the channel
        if let Err(e) = ddev_record::viewer_schema::check(&schema) {
            panic!("{topic}: the viewer drops it: {e}");
        }
        ids.insert(topic.clone(), c["id"].as_u64().unwrap());
        schemas.insert(topic, schema);
    }
    for t in [
        "ddev/plant/vehicle_state",
        "ddev/ampc/debug",
        "ddev/can/vehicle",
        "ddev/latency",
        "ddev/tracking",
    ] {
        assert!(ids.contains_key(t), "{t} not advertised: {:?}", ids.keys());
    }
    // the shipped layout asks only for what is advertised
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("configs/foxglove/dlc.json")).unwrap(),
    )
    .unwrap();
    let mut paths = Vec::new();
    collect_paths(&layout["configById"], &mut paths);
    assert!(paths.len() >= 10, "{paths:?}");
    for path in &paths {
        match path.contains('.') {
            true => path_resolves(path, &schemas).unwrap(),
            false => assert!(schemas.contains_key(path), "{path}: no advertised topic"),
        }
    }
    // a client trying to publish is ignored, the connection stays
    ws.send(Message::text(
        r#"{"op":"advertise","channels":[{"id":1,"topic":"ddev/ampc/steering_cmd","encoding":"json","schemaName":"x"}]}"#,
    ))
    .unwrap();
    ws.send(Message::binary(vec![1u8, 1, 0, 0, 0, 9, 9]))
        .unwrap();
    let (state, latency) = (ids["ddev/plant/vehicle_state"], ids["ddev/latency"]);
    ws.send(Message::text(
        serde_json::json!({"op": "subscribe", "subscriptions": [
            {"id": 7, "channelId": state}, {"id": 8, "channelId": latency}]})
        .to_string(),
    ))
    .unwrap();
    // two seconds of messages
    let (mut seqs, mut stamps, mut hops) = (Vec::new(), Vec::new(), Vec::new());
    let (mut first, mut last_hops, mut statuses) = (None, Value::Null, Vec::new());
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        let b = match ws.read().unwrap() {
            Message::Binary(b) => b,
            Message::Text(t) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if v["op"] == "status" {
                    statuses.push(v);
                }
                continue;
            }
            _ => continue,
        };
        assert_eq!(b[0], 0x01, "Message Data");
        let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
        let time = u64::from_le_bytes(b[5..13].try_into().unwrap());
        let msg: Value = serde_json::from_slice(&b[13..]).unwrap();
        match sub {
            7 => {
                let seq = msg["header"]["seq"].as_u64().unwrap();
                assert_eq!(time, msg["header"]["sim_time_ns"].as_u64().unwrap());
                let vx = msg["state"]["vx_mps"].as_f64().unwrap();
                assert!((15.0..25.0).contains(&vx), "the 72 km/h run: {vx}");
                first.get_or_insert(Instant::now());
                seqs.push(seq);
                stamps.push(time);
            }
            // (a tick whose state the plant published before the bridge's previous
            // command has no complete trace: that hop is absent)
            8 => {
                if let Some(h) = msg["hops_us"]["state_to_can"].as_f64() {
                    hops.push(h);
                    last_hops = msg["hops_us"].clone();
                }
            }
            s => panic!("subscription {s}"),
        }
    }
    let span = first.unwrap().elapsed().as_secs_f64();
    let rate = (seqs.len() - 1) as f64 / span;
    assert!((70.0..130.0).contains(&rate), "{} in {span} s", seqs.len());
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
    assert!(stamps.windows(2).all(|w| w[1] > w[0]));
    assert!(
        hops.len() > 100 && hops.iter().all(|h| *h > 0.0),
        "{hops:?}"
    );
    // what a client may not do is answered, and changes nothing
    assert!(
        statuses.iter().any(|s| s["level"] == 2),
        "an error status for the client's publishing: {statuses:?}"
    );
    // the layout's hops are the message's
    for path in paths
        .iter()
        .filter_map(|p| p.strip_prefix("ddev/latency.hops_us."))
    {
        assert!(last_hops.get(path).is_some(), "{path} not in {last_hops}");
    }
    drop(ws);
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = drain.join().unwrap();
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("live view   2 connection(s)"), "{stdout}");
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
}

/// Every `value` of a `paths`/`xAxisPath` entry and every `path` string in the layout.
fn collect_paths(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                match (k.as_str(), x) {
                    ("value" | "path" | "topicPath", Value::String(s)) if s.contains('/') => {
                        out.push(s.clone())
                    }
                    _ => collect_paths(x, out),
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|x| collect_paths(x, out)),
        _ => {}
    }
}

#[test]
fn a_taken_port_is_an_error_before_anything_starts() {
    let (out, p) = (out_dir("foxglove_taken"), prefix("foxglove_taken"));
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let o = ddev_run(&["--dyc", "--foxglove", &addr], &out, &p)
        .output()
        .unwrap();
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(
        t.contains(&format!("--foxglove {addr}: cannot listen")),
        "{t}"
    );
    assert!(!t.contains("nodes up"), "{t}");
}

/// The address a `ddev run --foxglove 127.0.0.1:0` listens on, from its stderr (the rest of
/// which is drained by the thread returned).
fn live_address(child: &mut std::process::Child) -> (Live, std::thread::JoinHandle<String>) {
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let live = loop {
        let mut line = String::new();
        assert!(
            stderr.read_line(&mut line).unwrap() > 0,
            "no live-view line"
        );
        if let Some(l) = Live::of_line(&line) {
            break l;
        }
    };
    let drain = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut rest);
        rest
    });
    (live, drain)
}

/// A 60 s realtime run with the live view: beside a real client subscribed to every channel
/// are eight connections that never send a byte, one that sends its HTTP request a byte
/// every 1.4 s, one that sends a 200 KiB frame after its handshake, one that sends a
/// message in 60 000-byte fragments that never ends, and one that floods pings and never
/// reads. The real client is in within a second; from its first message on it receives,
/// channel by channel, every message the MCAP file holds; the recording loses nothing; the
/// gate timed out the handshakes and closed the three floods; the supervisor (the
/// recorder's process) stays small.
#[test]
fn slow_silent_and_flooding_clients_cost_the_real_client_and_the_recording_nothing() {
    use std::io::Write;
    let (out, p) = (out_dir("foxabuse"), prefix("foxabuse"));
    let mut child = ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--dyc",
            "--duration",
            "60",
            "--foxglove",
            "127.0.0.1:0",
        ],
        &out,
        &p,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let (live, drain) = live_address(&mut child);
    let addr = live.addr;
    let supervisor = child.id();
    let peak = std::thread::spawn(move || {
        let mut peak_kib = 0u64;
        while let Ok(status) = std::fs::read_to_string(format!("/proc/{supervisor}/status")) {
            let rss = status
                .lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.split_whitespace().next()?.parse().ok())
                .unwrap_or(0);
            peak_kib = peak_kib.max(rss);
            std::thread::sleep(Duration::from_millis(100));
        }
        peak_kib
    });
    let fragments = {
        let live = live.clone();
        std::thread::spawn(move || {
            let mut ws = connect(&live, Some(SUBPROTOCOL)).unwrap();
            let start = Instant::now();
            let mut frame = vec![0u8; 60_000];
            // a text message's first fragment, then continuations, never the last
            let mut first = true;
            while start.elapsed() < Duration::from_secs(20) {
                frame.fill(b'a');
                let f = tungstenite::protocol::frame::Frame::message(
                    frame.clone(),
                    if first {
                        tungstenite::protocol::frame::coding::OpCode::Data(
                            tungstenite::protocol::frame::coding::Data::Text,
                        )
                    } else {
                        tungstenite::protocol::frame::coding::OpCode::Data(
                            tungstenite::protocol::frame::coding::Data::Continue,
                        )
                    },
                    false,
                );
                first = false;
                if ws
                    .write(Message::Frame(f))
                    .and_then(|()| ws.flush())
                    .is_err()
                {
                    break;
                }
            }
            start.elapsed()
        })
    };
    let pings = {
        let live = live.clone();
        std::thread::spawn(move || {
            let ws = connect(&live, Some(SUBPROTOCOL)).unwrap();
            // the raw socket: pings written, nothing ever read
            let mut s = ws.into_inner();
            let mut ping = vec![0x89u8, 0x80 | 125, 1, 2, 3, 4];
            ping.extend([0u8; 125]);
            let start = Instant::now();
            while start.elapsed() < Duration::from_secs(20) && s.write_all(&ping).is_ok() {}
            start.elapsed()
        })
    };
    // subscribed to every channel, never reading: a ping a second (well within the rate)
    // until its socket is gone
    let stalled = {
        let live = live.clone();
        std::thread::spawn(move || {
            let mut ws = connect(&live, Some(SUBPROTOCOL)).unwrap();
            let _info = next_json(&mut ws);
            let adv = next_json(&mut ws);
            let subs: Vec<Value> = adv["channels"]
                .as_array()
                .unwrap()
                .iter()
                .enumerate()
                .map(|(i, c)| serde_json::json!({"id": i + 1, "channelId": c["id"]}))
                .collect();
            ws.send(Message::text(
                serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string(),
            ))
            .unwrap();
            let start = Instant::now();
            let mut s = ws.into_inner();
            let mut ping = vec![0x89u8, 0x80, 1, 2, 3, 4];
            ping.truncate(6);
            while start.elapsed() < Duration::from_secs(30) && s.write_all(&ping).is_ok() {
                std::thread::sleep(Duration::from_secs(1));
            }
            start.elapsed()
        })
    };
    let silent: Vec<TcpStream> = (0..8).map(|_| TcpStream::connect(addr).unwrap()).collect();
    let slow = std::thread::spawn(move || {
        let mut s = TcpStream::connect(addr).unwrap();
        let req = format!(
            "GET / HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
             Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n"
        );
        let mut sent = 0;
        for b in req.bytes().take(8) {
            if s.write_all(&[b]).is_err() {
                break; // closed by the gate
            }
            sent += 1;
            std::thread::sleep(Duration::from_millis(1400));
        }
        sent
    });
    let flooder = live.clone();
    let flood = std::thread::spawn(move || {
        let live = flooder;
        std::thread::sleep(Duration::from_millis(500));
        let mut ws = connect(&live, Some(SUBPROTOCOL)).unwrap();
        let _ = ws.send(Message::binary(vec![0u8; 200 * 1024]));
        // closed: the reads end
        let start = Instant::now();
        while ws.read().is_ok() && start.elapsed() < Duration::from_secs(30) {}
        start.elapsed()
    });
    std::thread::sleep(Duration::from_millis(300));
    let asked = Instant::now();
    let mut ws = connect(&live, Some(SUBPROTOCOL)).unwrap();
    let info = next_json(&mut ws);
    let waited = asked.elapsed();
    assert_eq!(info["op"], "serverInfo", "{info}");
    let adv = next_json(&mut ws);
    let mut topics = HashMap::new();
    let mut subs = Vec::new();
    for (i, c) in adv["channels"].as_array().unwrap().iter().enumerate() {
        topics.insert(i as u32 + 1, c["topic"].as_str().unwrap().to_string());
        subs.push(serde_json::json!({"id": i + 1, "channelId": c["id"]}));
    }
    ws.send(Message::text(
        serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string(),
    ))
    .unwrap();
    ws.get_ref()
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    // every message until the run closes the view: log times per topic
    let mut live: HashMap<String, Vec<u64>> = HashMap::new();
    while let Ok(m) = ws.read() {
        if let Message::Binary(b) = m {
            let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
            let time = u64::from_le_bytes(b[5..13].try_into().unwrap());
            live.entry(topics[&sub].clone()).or_default().push(time);
        }
    }
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    let stderr = drain.join().unwrap();
    assert!(o.status.success(), "{stdout}\n{stderr}");
    drop(silent);
    let slow_sent = slow.join().unwrap();
    let flood_closed_after = flood.join().unwrap();
    let fragments_closed_after = fragments.join().unwrap();
    let pings_closed_after = pings.join().unwrap();
    let stalled_closed_after = stalled.join().unwrap();
    let peak_mib = peak.join().unwrap() / 1024;
    // the MCAP's messages per topic, by log time
    let bytes = std::fs::read(out.join("dlc_72kmh_ampc_dyc.mcap")).unwrap();
    let mut recorded: HashMap<String, Vec<u64>> = HashMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        recorded
            .entry(m.channel.topic.clone())
            .or_default()
            .push(m.log_time);
    }
    // from the client's first message on (the run starts ticking as it subscribes)
    let from = live
        .values()
        .filter_map(|t| t.first())
        .max()
        .copied()
        .unwrap()
        + 10_000_000;
    let mut compared = 0;
    let mut missed = 0;
    // the deadline misses are added to the file from the log after the run: not live
    recorded.remove("ddev/deadline_misses");
    for (topic, times) in &recorded {
        let want = times.iter().filter(|t| **t >= from).count();
        let got = live
            .get(topic)
            .map_or(0, |v| v.iter().filter(|t| **t >= from).count());
        // the client's queue in the SDK drops its oldest when the client (this test's
        // thread, on a loaded machine) falls 4096 messages behind: by design, and rare
        assert!(
            got <= want && (want - got) * 1000 <= want,
            "{topic}: live {got}, recorded {want} (from {from} ns)"
        );
        missed += want - got;
        compared += want;
    }
    let before: usize = recorded
        .values()
        .map(|t| t.iter().filter(|x| **x < from).count())
        .sum();
    let live_line = stdout
        .lines()
        .find(|l| l.contains("live view"))
        .unwrap_or("");
    eprintln!(
        "REPORT live view under abuse: real client in after {:.0} ms; {compared} messages on {} channels of the MCAP's received, {missed} not ({before} before its first message at {:.2} s); slow client sent {slow_sent} bytes before it was closed; closed after: 200 KiB frame {:.0} ms, endless fragments {:.0} ms, ping flood {:.0} ms, never reading {:.1} s; supervisor peak RSS {peak_mib} MiB; {live_line}",
        waited.as_secs_f64() * 1e3,
        recorded.len(),
        from as f64 * 1e-9,
        flood_closed_after.as_secs_f64() * 1e3,
        fragments_closed_after.as_secs_f64() * 1e3,
        pings_closed_after.as_secs_f64() * 1e3,
        stalled_closed_after.as_secs_f64(),
    );
    assert!(
        waited < Duration::from_secs(1),
        "the real client waited {waited:?}"
    );
    assert!(compared > 60 * 100 * 10, "{compared} messages compared");
    assert!(
        from < 2_000_000_000,
        "the client's first message came at {from} ns"
    );
    assert!(
        slow_sent <= 3,
        "the slow handshake was timed out: {slow_sent} bytes"
    );
    assert!(
        flood_closed_after < Duration::from_secs(5),
        "{flood_closed_after:?}"
    );
    assert!(
        !stdout.contains("INCOMPLETE") && !stdout.contains("lost"),
        "{stdout}"
    );
    for after in [fragments_closed_after, pings_closed_after] {
        assert!(after < Duration::from_secs(5), "{after:?}");
    }
    assert!(peak_mib < 200, "supervisor peak RSS {peak_mib} MiB");
    // STALLED (5 s) in which the gate could send nothing, after the client's own receive
    // buffer (its kernel's, megabytes: seconds of the run) and the gate's small send buffer
    // have filled, plus the ping that finds the socket gone
    assert!(
        stalled_closed_after < Duration::from_secs(20),
        "{stalled_closed_after:?}"
    );
    assert!(live_line.ends_with("1 (stalled)"), "{live_line}");
    assert!(
        live_line.contains("closed 2 (message over 64 KiB), 1 (flooding)"),
        "{live_line}"
    );
    let timed_out: u64 = live_line
        .split(", ")
        .find_map(|p| p.strip_suffix(" handshake(s) timed out"))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or(0);
    assert!(timed_out >= 9, "{live_line}");
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
}
