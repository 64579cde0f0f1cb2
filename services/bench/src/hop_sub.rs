//! `ddev bench hop`'s subscriber process: blocked on its input, it stamps each message's
//! arrival and, when the publisher's STOP arrives, prints every latency (ns) from before the
//! producer's write, then (a second line) from data ready.

use std::io::Read;
use std::os::unix::net::UnixListener;
use std::path::Path;

use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::{IoxNode, create_node_with};
use iceoryx2::prelude::*;
use iceoryx2::service::Service;

use super::futex::Segment;
use super::hop::{HopSubscriber, READY_AT, STAMP_AT, STOP, events, hop_services};

/// Latencies from before the write and from data ready, ns.
struct Latencies {
    written: Vec<u64>,
    ready: Vec<u64>,
}

impl Latencies {
    fn push(&mut self, now: u64, stamp: u64, ready: u64) {
        self.written.push(now.saturating_sub(stamp));
        self.ready.push(now.saturating_sub(ready));
    }
}

fn stamps_of(bytes: &[u8]) -> anyhow::Result<(u64, u64)> {
    let word = |at: usize| -> anyhow::Result<u64> {
        Ok(u64::from_ne_bytes(bytes[at..at + 8].try_into()?))
    };
    Ok((word(STAMP_AT)?, word(READY_AT)?))
}

/// A subscriber (a child process): prints READY, then its latencies (two lines) at the end.
pub fn subscriber(a: &HopSubscriber) -> anyhow::Result<()> {
    let mut lat = Latencies {
        written: Vec::with_capacity(60_000),
        ready: Vec::with_capacity(60_000),
    };
    match a.transport.as_str() {
        "uds" => {
            let path = Path::new(&a.place).join(format!("sub{}.sock", a.index));
            let _ = std::fs::remove_file(&path);
            let listener = UnixListener::bind(&path)?;
            ddev_runtime::outln!("READY");
            let (mut conn, _) = listener.accept()?;
            let mut buf = vec![0u8; a.payload];
            loop {
                conn.read_exact(&mut buf)?;
                let now = monotonic_ns();
                let (stamp, ready) = stamps_of(&buf)?;
                if stamp == STOP {
                    break;
                }
                lat.push(now, stamp, ready);
            }
        }
        "futex" => {
            let seg = Segment::map(&a.place, a.payload, false)?;
            ddev_runtime::outln!("READY");
            let mut seen = 0;
            loop {
                let (seq, stamp, ready) = seg.wait(seen);
                let now = monotonic_ns();
                seen = seq;
                if stamp == STOP {
                    break;
                }
                lat.push(now, stamp, ready);
            }
        }
        t => match create_node_with(&format!("hop_sub{}", a.index), &a.place, events(t))? {
            IoxNode::Socket(n) => iox_subscribe(&n, a.payload, &mut lat)?,
            IoxNode::Semaphore(n) => iox_subscribe(&n, a.payload, &mut lat)?,
        },
    }
    for l in [&lat.written, &lat.ready] {
        let text: Vec<String> = l.iter().map(u64::to_string).collect();
        ddev_runtime::outln!("{}", text.join(" "));
    }
    Ok(())
}

fn iox_subscribe<S: Service>(
    node: &Node<S>,
    payload: usize,
    lat: &mut Latencies,
) -> anyhow::Result<()> {
    let (service, event) = hop_services(node, payload)?;
    let sub = service.subscriber_builder().buffer_size(4).create()?;
    let listener = event.listener_builder().create()?;
    ddev_runtime::outln!("READY");
    loop {
        // semaphore events: a blocking wait (their timed wait polls); the publisher's STOP
        // messages end it
        listener.blocking_wait(|_| {})?;
        while let Some(s) = sub.receive()? {
            let now = monotonic_ns();
            let bytes = s.payload();
            let (stamp, ready) = stamps_of(bytes)?;
            // read in place: the stamps and the last byte, nothing copied
            std::hint::black_box(bytes[bytes.len() - 1]);
            if stamp == STOP {
                return Ok(());
            }
            lat.push(now, stamp, ready);
        }
    }
}
