//! `ddev bench latency`: the pipeline's transport in real time, over iceoryx2 and over Unix
//! domain sockets (the baseline a user would otherwise write), same machine, same run.
//!
//! Five processes: this one is the clock (it publishes tick k every 10 ms on an absolute
//! timer, as the plant does) and four relay stages in pipeline order (ampc, dyc, allocator,
//! bridge), each of which blocks on its input, stamps its trace and forwards the message; the
//! bridge's goes back to the clock. Every hop carries the same 248-byte message (a Header with
//! the CLOCK_MONOTONIC trace, padded to the size of VehicleState). iceoryx2: publish + notify,
//! the receiver blocked on its listener. UDS: a datagram socket per hop, the receiver blocked
//! in recv. The floor: the message copied into a shared segment per hop and one raw futex
//! wake, which no transport can beat. Every transport's pipeline is up at once and the cycles
//! are dealt out in turns of 100 (1 s each), so the machine's drift falls on all alike. Prints per-hop and end-to-end p50/p99, each transport
//! against UDS and iceoryx2 (semaphore events) against the floor hop by hop; writes the
//! percentile distributions (CSV, .hgrm) and a CDF figure.

mod futex;
mod hop;
mod hop_sub;
mod report;
mod transport;

pub use hop::{HopOptions, HopSubscriber};
pub use hop_sub::subscriber as hop_subscriber;

use std::path::PathBuf;

pub use transport::stage;
use transport::{SIZE, measure_all};

/// The transports measured: iceoryx2 with its default socket events, iceoryx2 with semaphore
/// events, Unix datagram sockets (the baseline), and the floor (a raw futex per hop).
const TRANSPORTS: [(&str, &str); 4] = [
    ("iox2", "iceoryx2, socket events"),
    ("iox2-sem", "iceoryx2, semaphore events"),
    ("uds", "Unix domain sockets"),
    ("futex", "raw futex (the floor)"),
];

/// What `ddev bench latency` measures and where it writes.
pub struct LatencyOptions {
    /// Cycles per transport (10 ms apart), 100 ..= 60 000.
    pub cycles: u64,
    /// Output folder: per-cycle latencies (CSV) and the summary table.
    pub out: PathBuf,
    /// Keep every CPU out of its idle halt while measuring (a SCHED_IDLE spinner per CPU);
    /// every transport runs under it alike.
    pub idle_poll: bool,
}

/// Cycles a transport runs in a row (1 s at 100 Hz) before the next one has its turn.
const BLOCK: u64 = 100;

/// Every transport's end up at once (`open`), `cycles` each dealt out in turns of [`BLOCK`],
/// 10 ms apart as in the stack (`cycle`), so that a drift of the machine's load falls on
/// every transport alike; then every end closed (`close`), after a failure too.
fn in_turns<T, R>(
    transports: &[&'static str],
    cycles: u64,
    bar: &indicatif::ProgressBar,
    mut open: impl FnMut(&'static str) -> anyhow::Result<T>,
    mut cycle: impl FnMut(&mut T, u64) -> anyhow::Result<()>,
    mut close: impl FnMut(T) -> anyhow::Result<R>,
) -> anyhow::Result<Vec<R>> {
    let mut ends = Vec::new();
    for &t in transports {
        match open(t) {
            Ok(e) => ends.push(e),
            Err(err) => {
                for e in ends {
                    let _ = close(e);
                }
                return Err(err);
            }
        }
    }
    let mut timer = ddev_runtime::clock::PeriodicTimer::start(std::time::Duration::from_millis(10));
    let mut failed = None;
    'run: for first in (0..cycles).step_by(BLOCK as usize) {
        for e in &mut ends {
            for k in first..(first + BLOCK).min(cycles) {
                timer.wait();
                if let Err(err) = cycle(e, k) {
                    failed = Some(err);
                    break 'run;
                }
                bar.inc(1);
            }
        }
    }
    let closed: Vec<_> = ends.into_iter().map(close).collect();
    if let Some(err) = failed {
        return Err(err);
    }
    closed.into_iter().collect()
}

/// The spinners of `--idle-poll` for the measurement, and the line saying so.
fn idle_poll(on: bool) -> Option<ddev_runtime::rt::IdlePoll> {
    let poll = on.then(|| ddev_runtime::rt::IdlePoll::start("ddev bench"))?;
    ddev_runtime::outln!(
        "  idle poll: {} CPUs kept out of their idle halt (a SCHED_IDLE spinner each)",
        poll.threads()
    );
    Some(poll)
}

/// One relay stage of `ddev bench latency`, a process of its own: the bench re-executes its
/// binary as `<exe> bench-stage <transport> <index> <place>`, so the binary that calls
/// [`latency`] must dispatch that command line to [`stage`].
pub struct Relay {
    /// `iox2`, `iox2-sem`, `uds` or `futex`.
    pub transport: String,
    /// The stage's place in the pipeline, 1 ..= 4 (the clock is 0).
    pub index: usize,
    /// The iceoryx2 prefix or the socket folder of the run.
    pub place: String,
}

/// `ddev bench latency`: every transport's pipeline up at once, measured in turns; prints
/// the table and writes the distributions and the figure into `a.out`.
pub fn latency(a: &LatencyOptions) -> anyhow::Result<()> {
    anyhow::ensure!(
        (100..=60_000).contains(&a.cycles),
        "--cycles {}: allowed [100, 60000]",
        a.cycles
    );
    std::fs::create_dir_all(&a.out)?;
    ddev_runtime::outln!(
        "ddev bench latency: 5 processes per transport, {} cycles each at 100 Hz in turns of \
         100, {SIZE}-byte messages",
        a.cycles
    );
    let _poll = idle_poll(a.idle_poll);
    let names: Vec<&'static str> = TRANSPORTS.iter().map(|(n, _)| *n).collect();
    let runs: Vec<report::Measured> = measure_all(&names, a.cycles, &a.out)?
        .into_iter()
        .zip(TRANSPORTS)
        .map(|(hops, (name, label))| report::Measured { name, label, hops })
        .collect();
    report::print_hops(&runs);
    report::write_outputs(&runs, &a.out)
}

/// `ddev bench hop`: the matrix of transports × payloads × fan-outs; prints the table and
/// writes the CSV and the figures into `a.out`.
pub fn hop(a: &HopOptions) -> anyhow::Result<()> {
    hop::check(a)?;
    std::fs::create_dir_all(&a.out)?;
    ddev_runtime::outln!(
        "ddev bench hop: {} messages at 100 Hz per cell; payloads {:?} B; subscribers {:?}; \
         spinning not measured (2 cores: no free core per spinning process)",
        a.cycles,
        a.payloads,
        a.subscribers
    );
    let _poll = idle_poll(a.idle_poll);
    let cells = hop::measure_all(a)?;
    report::print_hop_table(&cells);
    report::write_hop_csv(&cells, &a.out.join("hop_percentiles.csv"))?;
    report::write_hop_figures(&cells, &a.out)
}
