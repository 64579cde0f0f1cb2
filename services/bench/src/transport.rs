//! The benchmark's pipeline: one 248-byte message per hop over iceoryx2 (publish + notify,
//! the receiver blocked on its listener; socket or semaphore events), over Unix datagram
//! sockets (blocked in recv) or over the floor, a shared segment and a raw futex per hop;
//! the relay stages as processes, and the clock that measures every hop.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::Context;
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::ports::WakeTimer;
use ddev_runtime::{Pub, Sub, create_node_with};
use ddev_types::{Header, Stamp, Topic};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;

use super::Relay;
use super::futex::Segment;

/// One message of every hop: the header and padding to VehicleState's size.
#[derive(
    Debug, Clone, Copy, ZeroCopySend, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
#[type_name("ddev.BenchMsg.v1")]
#[repr(C)]
pub struct BenchMsg {
    header: Header,
    #[serde(skip, default = "zero_body")]
    body: [u8; 160],
}

fn zero_body() -> [u8; 160] {
    [0; 160]
}

impl ddev_types::Message for BenchMsg {
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn check(&self) -> Result<(), ddev_types::ValidationError> {
        Ok(())
    }
}

pub const SIZE: usize = std::mem::size_of::<BenchMsg>();
const HOP_TOPICS: [Topic<BenchMsg>; 5] = [
    topic("bench/hop0"),
    topic("bench/hop1"),
    topic("bench/hop2"),
    topic("bench/hop3"),
    topic("bench/hop4"),
];
/// (received, published) stamps of relay i.
const STAMPS: [(Stamp, Stamp); 4] = [
    (Stamp::AmpcReceived, Stamp::AmpcPublished),
    (Stamp::DycReceived, Stamp::DycPublished),
    (Stamp::AllocatorReceived, Stamp::AllocatorPublished),
    (Stamp::BridgeReceived, Stamp::BridgeSent),
];
const STOP: u64 = u64::MAX;

const fn topic(name: &'static str) -> Topic<BenchMsg> {
    Topic::new(ddev_types::TopicInfo {
        name,
        type_name: "ddev.BenchMsg.v1",
        producer: ddev_types::NodeId::Bench,
        readers: &[],
        recorded: false,
    })
}

fn to_bytes(m: &BenchMsg) -> [u8; SIZE] {
    // SAFETY: BenchMsg is repr(C), Copy, made of integers: every byte is initialised.
    unsafe { std::mem::transmute_copy(m) }
}

fn from_bytes(b: &[u8; SIZE]) -> BenchMsg {
    // SAFETY: any bit pattern is a valid BenchMsg (integers only).
    unsafe { std::mem::transmute_copy(b) }
}

/// The two transports behind one interface: send to the next hop, wait for our input.
enum Port {
    Iox {
        _node: Box<ddev_runtime::IoxNode>,
        input: Box<Sub<BenchMsg>>,
        output: Box<Pub<BenchMsg>>,
    },
    Uds {
        input: UnixDatagram,
        output: PathBuf,
    },
    /// The floor: a shared segment per hop and a raw futex wake (no library).
    Futex {
        input: Segment,
        seen: std::cell::Cell<u32>,
        /// The next stage's segment, mapped at the first send (the stage may start later).
        output: std::cell::OnceCell<Segment>,
        output_name: String,
    },
}

/// The futex segment of hop `i` (`/dev/shm/<place>hop<i>`), the header words and one message.
fn segment_name(place: &str, i: usize) -> String {
    format!("{place}hop{i}")
}
const SEGMENT_LEN: usize = super::futex::PAYLOAD + SIZE;

impl Port {
    fn open(transport: &str, place: &str, input: usize, output: usize) -> anyhow::Result<Self> {
        Ok(match transport {
            "iox2" | "iox2-sem" => {
                let events = iox_events(transport).unwrap_or_default();
                let node = create_node_with(&format!("bench{input}"), place, events)?;
                let i = Sub::open(&node, &HOP_TOPICS[input])?;
                let o = Pub::open(&node, &HOP_TOPICS[output])?;
                Port::Iox {
                    _node: Box::new(node),
                    input: Box::new(i),
                    output: Box::new(o),
                }
            }
            "futex" => Port::Futex {
                input: Segment::map(&segment_name(place, input), SEGMENT_LEN, true)?,
                seen: std::cell::Cell::new(0),
                output: std::cell::OnceCell::new(),
                output_name: segment_name(place, output),
            },
            _ => {
                let path = Path::new(place).join(format!("hop{input}.sock"));
                let _ = std::fs::remove_file(&path);
                let s = UnixDatagram::bind(&path).with_context(|| path.display().to_string())?;
                Port::Uds {
                    input: s,
                    output: Path::new(place).join(format!("hop{output}.sock")),
                }
            }
        })
    }

    fn send(&self, m: &BenchMsg) -> anyhow::Result<()> {
        match self {
            Port::Iox { output, .. } => {
                output.send(*m)?;
            }
            Port::Uds { input, output } => {
                input.send_to(&to_bytes(m), output)?;
            }
            Port::Futex {
                output,
                output_name,
                ..
            } => {
                let seg = match output.get() {
                    Some(s) => s,
                    None => {
                        let s = Segment::map(output_name, SEGMENT_LEN, false)?;
                        output.get_or_init(|| s)
                    }
                };
                seg.publish_bytes(&to_bytes(m));
            }
        }
        Ok(())
    }

    /// Block until the next message (None after `timeout`). iceoryx2 with semaphore events,
    /// as a stack's node: the wake timer stays armed until [`WakeTimer::disarm_this_thread`]
    /// after the stage has forwarded the message.
    fn recv(&self, timeout: Duration) -> anyhow::Result<Option<BenchMsg>> {
        match self {
            Port::Iox { input, .. } => {
                let due = monotonic_ns().saturating_add(timeout.as_nanos() as u64);
                loop {
                    if let Some(m) = input.latest()? {
                        return Ok(Some(m));
                    }
                    if monotonic_ns() >= due {
                        return Ok(None);
                    }
                    input.wait_until_armed(due)?;
                }
            }
            Port::Uds { input, .. } => {
                input.set_read_timeout(Some(timeout.max(Duration::from_micros(1))))?;
                let mut buf = [0u8; SIZE];
                match input.recv(&mut buf) {
                    Ok(n) if n == SIZE => Ok(Some(from_bytes(&buf))),
                    Ok(_) => Ok(None),
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(None),
                    Err(e) => Err(e.into()),
                }
            }
            Port::Futex { input, seen, .. } => {
                let mut buf = [0u8; SIZE];
                let mut s = seen.get();
                let got = input.wait_bytes(&mut s, &mut buf, timeout);
                seen.set(s);
                Ok(got.then(|| from_bytes(&buf)))
            }
        }
    }
}

/// A relay stage (a child process).
pub fn stage(args: &Relay) -> anyhow::Result<()> {
    let i = args.index;
    anyhow::ensure!((1..=4).contains(&i), "stage index 1..=4");
    let port = Port::open(&args.transport, &args.place, i, (i + 1) % 5)?;
    if let Port::Iox { output, .. } = &port {
        output.wait_for_subscribers(1, Duration::from_secs(10))?;
    }
    ddev_runtime::outln!("READY");
    let (rx, tx) = STAMPS[i - 1];
    loop {
        let Some(mut m) = port.recv(Duration::from_secs(10))? else {
            anyhow::bail!("stage {i}: no input for 10 s");
        };
        m.header.trace.stamp(rx, monotonic_ns());
        let stop = m.header.seq == STOP;
        m.header.trace.stamp(tx, monotonic_ns());
        port.send(&m)?;
        WakeTimer::disarm_this_thread();
        if stop {
            return Ok(());
        }
    }
}

fn spawn_stages(transport: &str, place: &str) -> anyhow::Result<Vec<Child>> {
    let exe = std::env::current_exe()?;
    let mut children = Vec::new();
    // downstream first, so that every receiver exists before its sender sends
    for i in (1..=4).rev() {
        let mut c = Command::new(&exe)
            .args(["bench-stage", transport, &i.to_string(), place])
            .stdout(Stdio::piped())
            .spawn()?;
        let mut line = String::new();
        std::io::BufRead::read_line(
            &mut std::io::BufReader::new(c.stdout.take().context("stdout")?),
            &mut line,
        )?;
        anyhow::ensure!(line.starts_with("READY"), "bench stage {i} did not start");
        children.push(c);
    }
    Ok(children)
}

/// Hops measured: four between the stages, the way back, and end to end.
pub const HOPS: [&str; 6] = [
    "clock→ampc",
    "ampc→dyc",
    "dyc→allocator",
    "allocator→bridge",
    "bridge→clock",
    "end to end",
];

/// One transport's pipeline: the clock's port, the four stage processes, a histogram per hop.
struct Pipeline {
    transport: &'static str,
    place: String,
    port: Port,
    children: Vec<Child>,
    hist: Vec<Histogram<u64>>,
    lost: u64,
}

impl Pipeline {
    fn open(transport: &'static str, out: &Path) -> anyhow::Result<Self> {
        let pid = std::process::id();
        let place = match transport {
            "iox2" | "iox2-sem" => format!("ddevbench_{}_{pid}_", transport.len()),
            "futex" => format!("ddevbench_futex_{pid}_"),
            _ => {
                let d = out.join("uds");
                std::fs::create_dir_all(&d)?;
                d.to_string_lossy().to_string()
            }
        };
        let port = Port::open(transport, &place, 0, 1)?;
        let children = spawn_stages(transport, &place)?;
        if let Port::Iox { output, .. } = &port {
            output.wait_for_subscribers(1, Duration::from_secs(10))?;
        }
        let hist = (0..HOPS.len())
            .map(|_| Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            transport,
            place,
            port,
            children,
            hist,
            lost: 0,
        })
    }

    /// Tick `k`: the message round the pipeline, every hop's latency recorded.
    fn cycle(&mut self, k: u64) -> anyhow::Result<()> {
        let mut m = BenchMsg {
            header: Header::new(k, k * 10_000_000),
            body: [0; 160],
        };
        m.header.trace.stamp(Stamp::StatePublished, monotonic_ns());
        self.port.send(&m)?;
        let back = self.port.recv(Duration::from_millis(100))?;
        WakeTimer::disarm_this_thread();
        let Some(back) = back else {
            self.lost += 1;
            return Ok(());
        };
        let t = monotonic_ns();
        let tr = &back.header.trace;
        let spans = [
            tr.span_ns(Stamp::StatePublished, Stamp::AmpcReceived),
            tr.span_ns(Stamp::AmpcPublished, Stamp::DycReceived),
            tr.span_ns(Stamp::DycPublished, Stamp::AllocatorReceived),
            tr.span_ns(Stamp::AllocatorPublished, Stamp::BridgeReceived),
            tr.get(Stamp::BridgeSent).map(|s| t.saturating_sub(s)),
            tr.get(Stamp::StatePublished).map(|s| t.saturating_sub(s)),
        ];
        for (h, s) in self.hist.iter_mut().zip(spans) {
            if let Some(ns) = s {
                let _ = h.record(ns.max(1));
            }
        }
        Ok(())
    }

    /// STOP round the pipeline, the stages waited for, the run's files removed.
    fn close(mut self, cycles: u64) -> anyhow::Result<Vec<Histogram<u64>>> {
        let mut stop = BenchMsg {
            header: Header::new(STOP, 0),
            body: [0; 160],
        };
        stop.header
            .trace
            .stamp(Stamp::StatePublished, monotonic_ns());
        let sent = self.port.send(&stop);
        let _ = self.port.recv(Duration::from_secs(1));
        WakeTimer::disarm_this_thread();
        for c in &mut self.children {
            if sent.is_err() {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
        drop(self.port);
        if let Some(events) = iox_events(self.transport) {
            ddev_launch::cleanup::remove_prefix_files(&self.place, events);
        }
        if self.transport == "futex" {
            for i in 0..5 {
                let seg = segment_name(&self.place, i);
                let _ = std::fs::remove_file(Path::new("/dev/shm").join(seg));
            }
        }
        sent?;
        anyhow::ensure!(
            self.lost * 100 < cycles,
            "{}: {} of {cycles} cycles lost",
            self.transport,
            self.lost
        );
        Ok(self.hist)
    }
}

/// Every transport's pipeline at once (all blocked between their turns), `cycles` each
/// dealt out in turns (`super::in_turns`). A histogram per hop and transport.
pub fn measure_all(
    transports: &[&'static str],
    cycles: u64,
    out: &Path,
) -> anyhow::Result<Vec<Vec<Histogram<u64>>>> {
    let progress = indicatif::ProgressBar::new(cycles * transports.len() as u64);
    progress.set_message(transports.join(", "));
    let r = super::in_turns(
        transports,
        cycles,
        &progress,
        |t| Pipeline::open(t, out),
        |p, k| p.cycle(k),
        |p| p.close(cycles),
    );
    progress.finish_and_clear();
    r
}

/// The event kind of an iceoryx2 transport (`None` for UDS).
fn iox_events(transport: &str) -> Option<ddev_runtime::EventKind> {
    match transport {
        "iox2" => Some(ddev_runtime::EventKind::Socket),
        "iox2-sem" => Some(ddev_runtime::EventKind::Semaphore),
        _ => None,
    }
}
