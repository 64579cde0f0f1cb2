//! `ddev bench hop`: one hop, a publisher and 1 or 3 subscriber processes, payloads from the
//! pipeline's 248 B to 1 MiB, at 100 Hz, each subscriber blocked on its input:
//!
//! - `iox2`, `iox2-sem`: iceoryx2 (socket or semaphore events), the payload written in place
//!   into a loaned slice and read in place (the stamp and the last byte): zero-copy;
//! - `uds`: a Unix stream socket per subscriber, the whole payload written to each;
//! - `futex`: the floor: the payload written into a shared segment and one raw futex wake.
//!
//! Every transport fills the whole payload each cycle (the producer writing its data: in place
//! for iceoryx2 and the floor, into its own buffer for UDS), and two latencies are taken of
//! every message: from before the write (the write counted) and from when the data is ready
//! (the write not counted; iceoryx2's loan, which comes before the write, still is). The
//! figures differ only by how the bytes and the wake-up travel. A row of the matrix (payload ×
//! fan-out) has every transport up at once and deals out the messages in turns of 100.

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::Context;
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::ports::SocketService;
use ddev_runtime::{EventKind, IoxNode, create_node_with};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use iceoryx2::service::Service;

use super::futex::Segment;

/// The transports of the hop matrix, the floor last.
pub const TRANSPORTS: [&str; 4] = ["iox2", "iox2-sem", "uds", "futex"];
/// The stamp of the last message: the subscribers stop.
pub(super) const STOP: u64 = u64::MAX;
/// The smallest payload: the fill byte's word and the two stamps (iceoryx2 and UDS carry
/// them at bytes 8 and 16; the floor in its header and at its payload's start).
pub const MIN_PAYLOAD: usize = 24;
/// Where iceoryx2 and UDS carry the stamps in the payload.
pub(super) const STAMP_AT: usize = 8;
pub(super) const READY_AT: usize = 16;

/// What `ddev bench hop` measures and where it writes.
pub struct HopOptions {
    /// Messages per transport, payload and fan-out (10 ms apart), 10 ..= 60 000.
    pub cycles: u64,
    /// Payload sizes, bytes ([`MIN_PAYLOAD`] ..= 1 MiB).
    pub payloads: Vec<usize>,
    /// Subscriber counts (fan-out), 1 ..= 3.
    pub subscribers: Vec<usize>,
    /// Transports, a subset of [`TRANSPORTS`].
    pub transports: Vec<String>,
    /// Output folder (CSV and figures).
    pub out: PathBuf,
    /// Keep every CPU out of its idle halt while measuring.
    pub idle_poll: bool,
}

/// One subscriber of `ddev bench hop`, a process of its own: the bench re-executes its binary
/// as `<exe> bench-hop-sub <transport> <payload> <index> <place>`, so the binary that calls
/// [`crate::hop`] must dispatch that command line to [`crate::hop_subscriber`].
pub struct HopSubscriber {
    pub transport: String,
    pub payload: usize,
    pub index: usize,
    pub place: String,
}

/// One cell of the matrix: transport × payload × fan-out, every subscriber's latencies.
pub struct Cell {
    pub transport: &'static str,
    pub payload: usize,
    pub subscribers: usize,
    /// From before the producer's write of the payload.
    pub hist: Histogram<u64>,
    /// From when the data is ready (the write not counted).
    pub ready: Histogram<u64>,
}

pub fn check(a: &HopOptions) -> anyhow::Result<()> {
    anyhow::ensure!(
        (10..=60_000).contains(&a.cycles),
        "--cycles {}: allowed [10, 60000]",
        a.cycles
    );
    for &p in &a.payloads {
        anyhow::ensure!(
            (MIN_PAYLOAD..=1 << 20).contains(&p),
            "--payloads {p}: allowed [{MIN_PAYLOAD}, 1048576] bytes"
        );
    }
    for t in &a.transports {
        anyhow::ensure!(
            TRANSPORTS.contains(&t.as_str()),
            "--transports {t}: allowed {}",
            TRANSPORTS.join(", ")
        );
    }
    for &n in &a.subscribers {
        anyhow::ensure!((1..=3).contains(&n), "--subscribers {n}: allowed 1 ..= 3");
    }
    Ok(())
}

/// Every cell of the matrix, in order, a row (payload × fan-out) at a time with its
/// transports interleaved, with a progress bar.
pub fn measure_all(a: &HopOptions) -> anyhow::Result<Vec<Cell>> {
    let chosen: Vec<&'static str> = TRANSPORTS
        .into_iter()
        .filter(|t| a.transports.iter().any(|c| c == t))
        .collect();
    let total = a.payloads.len() * a.subscribers.len() * chosen.len() * a.cycles as usize;
    let bar = indicatif::ProgressBar::new(total as u64);
    let mut cells = Vec::new();
    for &payload in &a.payloads {
        for &subscribers in &a.subscribers {
            bar.set_message(format!("{payload} B ×{subscribers}"));
            let row = measure_row(&chosen, payload, subscribers, a.cycles, &a.out, &bar)?;
            for (&transport, [hist, ready]) in chosen.iter().zip(row) {
                cells.push(Cell {
                    transport,
                    payload,
                    subscribers,
                    hist,
                    ready,
                });
            }
        }
    }
    bar.finish_and_clear();
    Ok(cells)
}

pub(super) fn events(transport: &str) -> EventKind {
    match transport {
        "iox2-sem" => EventKind::Semaphore,
        _ => EventKind::Socket,
    }
}

type SliceService<S> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, [u8], ()>;
type EventService<S> = iceoryx2::service::port_factory::event::PortFactory<S>;

/// The hop's publish-subscribe service of byte slices and its event service.
pub(super) fn hop_services<S: Service>(
    node: &Node<S>,
    payload: usize,
) -> anyhow::Result<(SliceService<S>, EventService<S>)> {
    let name: ServiceName = format!("bench/hop{payload}").as_str().try_into()?;
    let service = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .max_subscribers(4)
        .history_size(0)
        .subscriber_max_buffer_size(4)
        .enable_safe_overflow(true)
        .open_or_create()?;
    let event = node.service_builder(&name).event().open_or_create()?;
    Ok((service, event))
}

/// The publisher's end of one transport.
enum Publisher {
    Iox(Box<IoxPublisher>),
    Uds(Vec<UnixStream>, Vec<u8>),
    Futex(Segment),
}

/// iceoryx2's slice publisher and notifier, on either service type.
enum IoxPublisher {
    Socket(IoxPub<SocketService>),
    Semaphore(IoxPub<ddev_runtime::ports::SemService>),
}

struct IoxPub<S: Service> {
    _node: Node<S>,
    publisher: iceoryx2::port::publisher::Publisher<S, [u8], ()>,
    notifier: iceoryx2::port::notifier::Notifier<S>,
    service: SliceService<S>,
}

impl<S: Service> IoxPub<S> {
    fn open(node: Node<S>, payload: usize) -> anyhow::Result<Self> {
        let (service, event) = hop_services(&node, payload)?;
        Ok(Self {
            publisher: service
                .publisher_builder()
                .initial_max_slice_len(payload)
                .create()?,
            notifier: event.notifier_builder().create()?,
            service,
            _node: node,
        })
    }

    fn wait_for(&self, n: usize) -> anyhow::Result<()> {
        use iceoryx2::port::update_connections::UpdateConnections;
        use iceoryx2::service::port_factory::PortFactory;
        let start = std::time::Instant::now();
        while self.service.dynamic_config().number_of_subscribers() < n {
            anyhow::ensure!(start.elapsed() < Duration::from_secs(10), "no subscribers");
            std::thread::sleep(Duration::from_millis(1));
        }
        self.publisher.update_connections()?;
        Ok(())
    }

    fn send(&self, payload: usize, fill: u8, stop: bool) -> anyhow::Result<()> {
        let start = monotonic_ns();
        let mut s = self.publisher.loan_slice_uninit(payload)?;
        let loan_ns = monotonic_ns() - start;
        let bytes = s.payload_mut();
        // SAFETY: `bytes` is the loaned slice of `payload` (≥ MIN_PAYLOAD) bytes; every byte
        // is written.
        let s = unsafe {
            let p = bytes.as_mut_ptr().cast::<u8>();
            std::ptr::write_bytes(p, fill, payload);
            // the loan comes before the write but is the transport's: counted in both
            let (stamp, ready) = stamps(start, monotonic_ns() - loan_ns, stop);
            std::ptr::copy_nonoverlapping(stamp.to_ne_bytes().as_ptr(), p.add(STAMP_AT), 8);
            std::ptr::copy_nonoverlapping(ready.to_ne_bytes().as_ptr(), p.add(READY_AT), 8);
            s.assume_init()
        };
        s.send()?;
        self.notifier.notify()?;
        Ok(())
    }
}

/// (before the write, data ready), or STOP in both.
fn stamps(start_ns: u64, ready_ns: u64, stop: bool) -> (u64, u64) {
    match stop {
        true => (STOP, STOP),
        false => (start_ns, ready_ns),
    }
}

impl Publisher {
    fn open(transport: &str, payload: usize, place: &str, subs: usize) -> anyhow::Result<Self> {
        Ok(match transport {
            "uds" => {
                let mut conns = Vec::new();
                for i in 0..subs {
                    let path = Path::new(place).join(format!("sub{i}.sock"));
                    conns.push(UnixStream::connect(&path).context(path.display().to_string())?);
                }
                Publisher::Uds(conns, vec![0; payload])
            }
            "futex" => Publisher::Futex(Segment::map(place, payload, false)?),
            _ => {
                let p = match create_node_with("hop_pub", place, events(transport))? {
                    IoxNode::Socket(n) => IoxPublisher::Socket(IoxPub::open(n, payload)?),
                    IoxNode::Semaphore(n) => IoxPublisher::Semaphore(IoxPub::open(n, payload)?),
                };
                match &p {
                    IoxPublisher::Socket(p) => p.wait_for(subs)?,
                    IoxPublisher::Semaphore(p) => p.wait_for(subs)?,
                }
                Publisher::Iox(Box::new(p))
            }
        })
    }

    /// One message: the stamp, the producer's write of the payload, the second stamp, sent.
    fn send(&mut self, payload: usize, fill: u8, stop: bool) -> anyhow::Result<()> {
        match self {
            Publisher::Iox(p) => match p.as_ref() {
                IoxPublisher::Socket(p) => p.send(payload, fill, stop)?,
                IoxPublisher::Semaphore(p) => p.send(payload, fill, stop)?,
            },
            Publisher::Uds(conns, buf) => {
                let start = monotonic_ns();
                buf.fill(fill);
                let (stamp, ready) = stamps(start, monotonic_ns(), stop);
                buf[STAMP_AT..STAMP_AT + 8].copy_from_slice(&stamp.to_ne_bytes());
                buf[READY_AT..READY_AT + 8].copy_from_slice(&ready.to_ne_bytes());
                for c in conns {
                    c.write_all(buf)?;
                }
            }
            Publisher::Futex(seg) => {
                let start = monotonic_ns();
                seg.fill(fill);
                let (stamp, ready) = stamps(start, monotonic_ns(), stop);
                seg.publish(stamp, ready);
            }
        }
        Ok(())
    }
}

/// Where a transport's resources live: an iceoryx2 prefix, a socket folder, a segment name.
fn place(transport: &str, payload: usize, out: &Path) -> anyhow::Result<String> {
    let pid = std::process::id();
    Ok(match transport {
        "uds" => {
            let d = out.join(format!("hop_uds_{payload}"));
            std::fs::create_dir_all(&d)?;
            d.to_string_lossy().to_string()
        }
        "futex" => format!("ddevhop_{pid}_{payload}"),
        t => format!("ddevhop_{}_{pid}_{payload}_", t.len()),
    })
}

fn spawn(transport: &str, payload: usize, subs: usize, place: &str) -> anyhow::Result<Vec<Child>> {
    let exe = std::env::current_exe()?;
    let mut children = Vec::new();
    for i in 0..subs {
        let mut c = Command::new(&exe)
            .args([
                "bench-hop-sub",
                transport,
                &payload.to_string(),
                &i.to_string(),
                place,
            ])
            .stdout(Stdio::piped())
            .spawn()?;
        let mut line = String::new();
        let out = c.stdout.as_mut().context("stdout")?;
        let mut byte = [0u8; 1];
        while out.read(&mut byte)? == 1 && byte[0] != b'\n' {
            line.push(byte[0] as char);
        }
        anyhow::ensure!(
            line.starts_with("READY"),
            "hop subscriber {i} did not start"
        );
        children.push(c);
    }
    Ok(children)
}

/// One transport's hop, up: its subscribers spawned, its publisher connected.
struct Hop {
    transport: &'static str,
    place: String,
    segment: Option<Segment>,
    children: Vec<Child>,
    publisher: Publisher,
}

impl Hop {
    fn open(
        transport: &'static str,
        payload: usize,
        subs: usize,
        out: &Path,
    ) -> anyhow::Result<Self> {
        let place = place(transport, payload, out)?;
        let segment = match transport {
            "futex" => Some(Segment::map(&place, payload, true)?),
            _ => None,
        };
        let children = spawn(transport, payload, subs, &place)?;
        let publisher = Publisher::open(transport, payload, &place, subs)?;
        Ok(Self {
            transport,
            place,
            segment,
            children,
            publisher,
        })
    }

    /// STOP, every subscriber's latencies (from before the write, from data ready), the
    /// transport's files removed.
    fn close(mut self, payload: usize, cycles: u64) -> anyhow::Result<[Histogram<u64>; 2]> {
        // three STOPs (one may be lost in a full buffer); a subscriber gone after the first
        // closes its socket, so later ones may fail
        for _ in 0..3 {
            std::thread::sleep(Duration::from_millis(10));
            let _ = self.publisher.send(payload, 0, true);
        }
        let mut hist = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
        let mut ready = hist.clone();
        for c in self.children.iter_mut() {
            let mut text = String::new();
            c.stdout
                .take()
                .context("stdout")?
                .read_to_string(&mut text)?;
            let _ = c.wait();
            // a line each: the latencies from before the write, then from data ready
            let mut lines = text.lines();
            for h in [&mut hist, &mut ready] {
                for v in lines
                    .next()
                    .unwrap_or("")
                    .split_whitespace()
                    .filter_map(|v| v.parse::<u64>().ok())
                {
                    let _ = h.record(v.max(1));
                }
            }
        }
        let subs = self.children.len() as u64;
        drop(self.publisher);
        drop(self.segment);
        match self.transport {
            "futex" => {
                let _ = std::fs::remove_file(Path::new("/dev/shm").join(&self.place));
            }
            "uds" => {}
            t => ddev_launch::cleanup::remove_prefix_files(&self.place, events(t)),
        }
        anyhow::ensure!(
            hist.len() * 100 >= cycles * subs * 95,
            "{} {payload} B ×{subs}: {} of {} messages arrived",
            self.transport,
            hist.len(),
            cycles * subs
        );
        Ok([hist, ready])
    }
}

/// One row of the matrix (a payload and a fan-out): every transport's hop up at once, the
/// `cycles` messages each dealt out in turns (`super::in_turns`).
fn measure_row(
    transports: &[&'static str],
    payload: usize,
    subs: usize,
    cycles: u64,
    out: &Path,
    bar: &indicatif::ProgressBar,
) -> anyhow::Result<Vec<[Histogram<u64>; 2]>> {
    super::in_turns(
        transports,
        cycles,
        bar,
        |t| Hop::open(t, payload, subs, out),
        |h, k| h.publisher.send(payload, k as u8, false),
        |h| h.close(payload, cycles),
    )
}
