//! `ddev bench latency`, `ddev bench hop` and the two hidden processes they re-execute this
//! binary as (`ddev bench-stage`, `ddev bench-hop-sub`).

use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub what: What,
}

#[derive(clap::Subcommand)]
pub enum What {
    /// The pipeline over iceoryx2 and over Unix domain sockets, in real time at 100 Hz.
    Latency(LatencyArgs),
    /// One hop, 1 or 3 subscribers, payloads 248 B to 1 MiB: iceoryx2 (both event kinds),
    /// Unix stream sockets and the raw futex floor.
    Hop(HopArgs),
}

#[derive(clap::Args)]
pub struct LatencyArgs {
    /// Cycles per transport (10 ms apart), 100 ..= 60000.
    #[arg(long, default_value_t = 3000)]
    pub cycles: u64,
    /// Output folder: per-cycle latencies (CSV) and the summary table.
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Keep every CPU out of its idle halt while measuring (a SCHED_IDLE spinner per CPU,
    /// as a realtime topology's `idle_poll`); every transport runs under it alike.
    #[arg(long)]
    pub idle_poll: bool,
}

#[derive(clap::Args)]
pub struct HopArgs {
    /// Messages per transport, payload and fan-out (10 ms apart), 10 ..= 60000.
    #[arg(long, default_value_t = 500)]
    pub cycles: u64,
    /// Payload sizes, bytes (24 ..= 1 MiB).
    #[arg(long, value_delimiter = ',', default_value = "248,4096,65536,1048576")]
    pub payloads: Vec<usize>,
    /// Subscriber counts (fan-out), 1 ..= 3.
    #[arg(long, value_delimiter = ',', default_value = "1,3")]
    pub subscribers: Vec<usize>,
    /// Transports (default: all four).
    #[arg(long, value_delimiter = ',', default_value = "iox2,iox2-sem,uds,futex")]
    pub transports: Vec<String>,
    /// Output folder (CSV and figures).
    #[arg(long, default_value = "out/bench")]
    pub out: PathBuf,
    /// Keep every CPU out of its idle halt while measuring (see `ddev bench latency`).
    #[arg(long)]
    pub idle_poll: bool,
}

/// The hidden relay stage: `ddev bench-stage <iox2|iox2-sem|uds|futex> <index> <prefix or socket dir>`.
#[derive(clap::Args)]
pub struct StageArgs {
    pub transport: String,
    pub index: usize,
    pub place: String,
}

/// The hidden subscriber: `ddev bench-hop-sub <transport> <payload> <index> <place>`.
#[derive(clap::Args)]
pub struct HopSubArgs {
    pub transport: String,
    pub payload: usize,
    pub index: usize,
    pub place: String,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.what {
        What::Latency(a) => ddev_bench::latency(&ddev_bench::LatencyOptions {
            cycles: a.cycles,
            out: a.out.clone(),
            idle_poll: a.idle_poll,
        }),
        What::Hop(a) => ddev_bench::hop(&ddev_bench::HopOptions {
            cycles: a.cycles,
            payloads: a.payloads.clone(),
            subscribers: a.subscribers.clone(),
            transports: a.transports.clone(),
            out: a.out.clone(),
            idle_poll: a.idle_poll,
        }),
    }
}

pub fn stage(a: &StageArgs) -> anyhow::Result<()> {
    ddev_bench::stage(&ddev_bench::Relay {
        transport: a.transport.clone(),
        index: a.index,
        place: a.place.clone(),
    })
}

pub fn hop_subscriber(a: &HopSubArgs) -> anyhow::Result<()> {
    ddev_bench::hop_subscriber(&ddev_bench::HopSubscriber {
        transport: a.transport.clone(),
        payload: a.payload,
        index: a.index,
        place: a.place.clone(),
    })
}
