//! `ddev bench latency`: the pipeline's transport in real time, over iceoryx2 and over Unix
//! domain sockets (the baseline a user would otherwise write), same machine, same run.
//!
//! Five processes: this one is the clock (it publishes tick k every 10 ms on an absolute
//! timer, as the plant does) and four relay stages in pipeline order (ampc, dyc, allocator,
//! bridge), each of which blocks on its input, stamps its trace and forwards the message; the
//! bridge's goes back to the clock. Every hop carries the same 256-byte message (a Header with
//! the CLOCK_MONOTONIC trace, padded to the size of VehicleState). iceoryx2: publish + notify,
//! the receiver blocked on its listener. UDS: a datagram socket per hop, the receiver blocked
//! in recv. Prints per-hop and end-to-end p50/p99/p99.9/max and the UDS/iceoryx2 ratio;
//! writes the percentile distributions (CSV) and a PNG of them.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::Context;
use ddev_runtime::clock::{PeriodicTimer, monotonic_ns};
use ddev_runtime::{Pub, Sub, create_node};
use ddev_types::{Header, Stamp, Topic};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;

#[derive(clap::Args)]
pub struct LatencyArgs {
    /// Cycles per transport (10 ms apart).
    #[arg(long, default_value_t = 3000)]
    pub cycles: u64,
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
}

#[derive(clap::Subcommand)]
pub enum BenchCmd {
    /// The pipeline over iceoryx2 and over Unix domain sockets, in real time at 100 Hz.
    Latency(LatencyArgs),
}

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub what: BenchCmd,
}

/// The hidden relay stage: `ddev bench-stage <iox2|uds> <index> <prefix or socket dir>`.
#[derive(clap::Args)]
pub struct StageArgs {
    pub transport: String,
    pub index: usize,
    pub place: String,
}

/// One message of every hop: the header and padding to VehicleState's size.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("ddev.BenchMsg.v1")]
#[repr(C)]
pub struct BenchMsg {
    header: Header,
    body: [u8; 160],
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

const SIZE: usize = std::mem::size_of::<BenchMsg>();
const HOP_TOPICS: [Topic; 5] = [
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

const fn topic(name: &'static str) -> Topic {
    Topic {
        name,
        type_name: "ddev.BenchMsg.v1",
        producer: ddev_types::NodeId::Bench,
        readers: &[],
        recorded: false,
    }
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
        _node: Box<Node<ipc::Service>>,
        input: Box<Sub<BenchMsg>>,
        output: Box<Pub<BenchMsg>>,
    },
    Uds {
        input: UnixDatagram,
        output: PathBuf,
    },
}

impl Port {
    fn open(transport: &str, place: &str, input: usize, output: usize) -> anyhow::Result<Self> {
        Ok(match transport {
            "iox2" => {
                let node = create_node(&format!("bench{input}"), place)?;
                let i = Sub::open(&node, &HOP_TOPICS[input])?;
                let o = Pub::open(&node, &HOP_TOPICS[output])?;
                Port::Iox {
                    _node: Box::new(node),
                    input: Box::new(i),
                    output: Box::new(o),
                }
            }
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
        }
        Ok(())
    }

    /// Block until the next message (None after `timeout`).
    fn recv(&self, timeout: Duration) -> anyhow::Result<Option<BenchMsg>> {
        match self {
            Port::Iox { input, .. } => {
                let start = std::time::Instant::now();
                loop {
                    if let Some(m) = input.latest()? {
                        return Ok(Some(m));
                    }
                    let left = timeout.saturating_sub(start.elapsed());
                    if left.is_zero() {
                        return Ok(None);
                    }
                    input.wait(left)?;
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
        }
    }
}

/// A relay stage (a child process).
pub fn stage(args: &StageArgs) -> anyhow::Result<()> {
    let i = args.index;
    anyhow::ensure!((1..=4).contains(&i), "stage index 1..=4");
    let port = Port::open(&args.transport, &args.place, i, (i + 1) % 5)?;
    if let Port::Iox { output, .. } = &port {
        output.wait_for_subscribers(1, Duration::from_secs(10))?;
    }
    println!("READY");
    let (rx, tx) = STAMPS[i - 1];
    loop {
        let Some(mut m) = port.recv(Duration::from_secs(10))? else {
            anyhow::bail!("stage {i}: no input for 10 s");
        };
        m.header.trace.stamp(rx, monotonic_ns());
        let stop = m.header.seq == STOP;
        m.header.trace.stamp(tx, monotonic_ns());
        port.send(&m)?;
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
const HOPS: [&str; 6] = [
    "clock→ampc",
    "ampc→dyc",
    "dyc→allocator",
    "allocator→bridge",
    "bridge→clock",
    "end to end",
];

fn measure(transport: &str, cycles: u64, out: &Path) -> anyhow::Result<Vec<Histogram<u64>>> {
    let place = match transport {
        "iox2" => format!("ddevbench_{}_", std::process::id()),
        _ => {
            let d = out.join("uds");
            std::fs::create_dir_all(&d)?;
            d.to_string_lossy().to_string()
        }
    };
    let port = Port::open(transport, &place, 0, 1)?;
    let mut children = spawn_stages(transport, &place)?;
    if let Port::Iox { output, .. } = &port {
        output.wait_for_subscribers(1, Duration::from_secs(10))?;
    }
    let mut hist = (0..HOPS.len())
        .map(|_| Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3))
        .collect::<Result<Vec<_>, _>>()?;
    let mut timer = PeriodicTimer::start(Duration::from_millis(10));
    let mut lost = 0;
    let progress = indicatif::ProgressBar::new(cycles);
    progress.set_message(transport.to_string());
    for k in 0..cycles {
        timer.wait();
        let mut m = BenchMsg {
            header: Header::new(k, k * 10_000_000),
            body: [0; 160],
        };
        m.header.trace.stamp(Stamp::StatePublished, monotonic_ns());
        port.send(&m)?;
        let Some(back) = port.recv(Duration::from_millis(100))? else {
            lost += 1;
            continue;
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
        for (h, s) in hist.iter_mut().zip(spans) {
            if let Some(ns) = s {
                let _ = h.record(ns.max(1));
            }
        }
        progress.inc(1);
    }
    progress.finish_and_clear();
    let mut stop = BenchMsg {
        header: Header::new(STOP, 0),
        body: [0; 160],
    };
    stop.header
        .trace
        .stamp(Stamp::StatePublished, monotonic_ns());
    port.send(&stop)?;
    let _ = port.recv(Duration::from_secs(1));
    for c in &mut children {
        let _ = c.wait();
    }
    anyhow::ensure!(
        lost * 100 < cycles,
        "{transport}: {lost} of {cycles} cycles lost"
    );
    Ok(hist)
}

/// HdrHistogram's percentile distribution text (values in µs).
fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = format!(
        "{:>12} {:>14} {:>10} {:>14}\n\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    for v in h.iter_quantiles(1) {
        let p = v.quantile_iterated_to();
        let inv = if p < 1.0 {
            1.0 / (1.0 - p)
        } else {
            f64::INFINITY
        };
        s.push_str(&format!(
            "{:>12.3} {:>14.12} {:>10} {:>14.2}\n",
            v.value_iterated_to() as f64 * 1e-3,
            p,
            v.count_since_last_iteration(),
            inv
        ));
    }
    s.push_str(&format!(
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]\n#[Max     = {:>12.3}, Total count    = {:>12}]\n",
        h.mean() * 1e-3,
        h.stdev() * 1e-3,
        h.max() as f64 * 1e-3,
        h.len()
    ));
    s
}

fn q(h: &Histogram<u64>, p: f64) -> f64 {
    h.value_at_quantile(p) as f64 * 1e-3
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let BenchCmd::Latency(a) = &args.what;
    anyhow::ensure!(
        (100..=60_000).contains(&a.cycles),
        "--cycles {}: allowed [100, 60000]",
        a.cycles
    );
    std::fs::create_dir_all(&a.out)?;
    println!(
        "ddev bench latency: 5 processes, {} cycles at 100 Hz per transport, {SIZE}-byte messages",
        a.cycles
    );
    let iox = measure("iox2", a.cycles, &a.out)?;
    let uds = measure("uds", a.cycles, &a.out)?;
    println!(
        "  {:<18} {:>22} {:>22} {:>22} {:>22}  {:>9}",
        "hop (µs)",
        "p50 iox2 / uds",
        "p99 iox2 / uds",
        "p99.9 iox2 / uds",
        "max iox2 / uds",
        "uds/iox2"
    );
    let mut csv = String::from("transport,hop,percentile,latency_us\n");
    let mut series = Vec::new();
    for (i, hop) in HOPS.iter().enumerate() {
        let (a_, b) = (&iox[i], &uds[i]);
        println!(
            "  {:<18} {:>10.1} / {:<9.1} {:>10.1} / {:<9.1} {:>10.1} / {:<9.1} {:>10.1} / {:<9.1}  {:>8.2}x",
            hop,
            q(a_, 0.5),
            q(b, 0.5),
            q(a_, 0.99),
            q(b, 0.99),
            q(a_, 0.999),
            q(b, 0.999),
            a_.max() as f64 * 1e-3,
            b.max() as f64 * 1e-3,
            q(b, 0.5) / q(a_, 0.5).max(1e-9)
        );
        for (name, h) in [("iox2", a_), ("uds", b)] {
            let mut points = Vec::new();
            for p in [
                0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.995, 0.999, 0.9999, 1.0,
            ] {
                let v = q(h, p);
                csv.push_str(&format!("{name},{hop},{p},{v:.3}\n"));
                points.push((v, p * 100.0));
            }
            if i == HOPS.len() - 1 {
                series.push((name, points));
            }
        }
    }
    let e2e = HOPS.len() - 1;
    let ratio = q(&uds[e2e], 0.5) / q(&iox[e2e], 0.5).max(1e-9);
    println!(
        "end to end p50: iceoryx2 {:.1} µs, UDS {:.1} µs: UDS/iceoryx2 = {ratio:.2} ({}; target: iceoryx2 ≥ 3x lower)",
        q(&iox[e2e], 0.5),
        q(&uds[e2e], 0.5),
        if ratio >= 1.0 {
            format!("iceoryx2 {ratio:.2}x lower")
        } else {
            format!("iceoryx2 {:.2}x higher", 1.0 / ratio)
        }
    );
    // the full distributions in HdrHistogram's percentile format (.hgrm: what its plotter
    // reads), one file per transport and hop
    for (name, hists) in [("iox2", &iox), ("uds", &uds)] {
        for (i, h) in hists.iter().enumerate() {
            let slug = [
                "clock_ampc",
                "ampc_dyc",
                "dyc_allocator",
                "allocator_bridge",
                "bridge_clock",
                "end_to_end",
            ][i];
            std::fs::write(a.out.join(format!("{name}_{slug}.hgrm")), hgrm(h))?;
        }
    }
    let csv_path = a.out.join("latency_percentiles.csv");
    std::fs::write(&csv_path, csv)?;
    let png = a.out.join("latency_end_to_end.png");
    let s: Vec<crate::plot::Series> = series
        .iter()
        .map(|(name, points)| crate::plot::Series {
            label: if *name == "iox2" {
                "iceoryx2"
            } else {
                "Unix domain sockets"
            },
            points: points.clone(),
            reference: false,
        })
        .collect();
    crate::plot::line_chart(
        &png,
        "end-to-end latency, 4 stages + the way back, 100 Hz",
        "latency (µs)",
        "percentile",
        &s,
    )?;
    println!(
        "  percentiles {}\n  figure      {}",
        csv_path.display(),
        png.display()
    );
    Ok(())
}
