//! `ddev record --spec RUN.toml`: the recorder of a deployed stack (unit
//! `ddev-recorder.service`, off unless enabled). It subscribes to every topic of the run —
//! sensors, commands, CAN frames both ways, every Health — and writes them to rotating MCAP
//! files in the spec's `[recording]` folder within its disk limits (see [`folder`]), with
//! `ddev/latency` derived from the bridge's Health; optionally it serves them live on the
//! Foxglove WebSocket protocol. A pure observer: drain-only subscribers (no producer waits
//! for it or wakes it), its writer thread at nice 19, and under systemd its own low CPU and
//! I/O priority on the non-control core.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Context;
use ddev_runtime::Sub;
use ddev_runtime::systemd::{self as sd, Heartbeat};
use ddev_stack::RunSpec;
use ddev_types::{Health, health_topic};

use crate::deadline_tail::DeadlineTail;
use crate::derived;
use crate::folder::Folder;
use crate::mcap_run::{DEADLINE_MISS_TYPE, DEADLINE_MISSES};
use crate::record_sink::RecordSink;
use crate::taps;

/// What `ddev record` is told: the spec and what overrides its `[recording]`.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The run spec of the deployed stack (its prefix, iceoryx2 root and `[recording]`).
    pub spec: PathBuf,
    /// Record into this folder instead of `recording.dir`.
    pub out: Option<PathBuf>,
    /// Instead of `recording.max_file_mib`: begin the next file past this size, MiB.
    pub max_file_mib: Option<f64>,
    /// Instead of `recording.max_total_mib`: delete the oldest files past this total, MiB.
    pub max_total_mib: Option<f64>,
    /// Instead of `recording.foxglove`: serve the topics live on this address.
    pub foxglove: Option<String>,
}

/// How often the recorder drains its subscribers (each buffers 64 samples: 0.64 s at 100 Hz).
const DRAIN: Duration = Duration::from_millis(10);
/// Every how many drains the deadline log is read (once a second).
const TAIL_EVERY: u64 = 100;

pub fn run(args: &RecordOptions) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let spec = RunSpec::load(&args.spec)?;
    let r = record(args, &spec);
    // its node gone: the prefix released if no node of the stack uses it
    spec.release();
    r
}

fn record(args: &RecordOptions, spec: &RunSpec) -> anyhow::Result<()> {
    let spec = spec.clone();
    let limits = limits_of(args, &spec)?;
    // the live view's socket is bound before anything is subscribed: a port in use fails now
    let live = match &limits.foxglove {
        Some(a) => Some(crate::live::bind(a.parse()?)?),
        None => None,
    };
    let identity = vec![
        ("prefix", spec.prefix.clone()),
        ("spec", args.spec.display().to_string()),
        ("period_ms", spec.period_ms.to_string()),
        ("ddev_version", env!("CARGO_PKG_VERSION").to_string()),
    ];
    let configs = crate::mcap_run::config_files(&spec, &args.spec, "ddev record");
    let folder = Folder::new(&limits, configs, identity)?;
    ddev_runtime::signals::install();

    let node = spec.node("recorder")?;
    let bridge = health_topic("can-bridge").context("the bridge's Health topic")?;
    let bridge_health = Sub::<Health>::open_drain_only(&node, &bridge, 64)?;
    let taps = taps::open(&node, &[bridge.name], spec.sensors_over_bus())?;
    let serving = live.as_ref().and_then(|l| l.url().ok());
    let live = live
        .as_ref()
        .map(|l| derived::live_server(l, &spec))
        .transpose()?;
    // The opening line comes before the writer starts: its first pause notice follows it.
    ddev_runtime::errln!(
        "ddev record: {} topics of {} into {} (files of {} MiB, {} MiB in all, paused below {} MiB free){}",
        taps.len() + 1,
        spec.prefix,
        limits.dir.display(),
        limits.max_file_mib,
        limits.max_total_mib,
        limits.min_free_mib,
        serving.map_or(String::new(), |a| format!("; live view on {a}")),
    );
    let mut sink = RecordSink::spawn_rotating(folder, live);
    let beat = Arc::new(Heartbeat::default());
    sd::start_watchdog("recorder", beat.clone());
    sd::notify_ready("recorder");

    let mut misses = DeadlineTail::new(spec.deadline_log.clone());
    let (mut missed, period_ns) = (0u64, u64::from(spec.period_ms) * 1_000_000);
    let (started, mut cycles) = (Instant::now(), 0u64);
    let mut failure = None;
    while !ddev_runtime::signals::termination_requested() {
        let drained = taps::drain(&taps, &mut sink).and_then(|_| {
            Ok(bridge_health.drain(|h| derived::write_bridge_health(&mut sink, &bridge, h))?)
        });
        if let Err(e) = drained {
            failure = Some(e);
            break;
        }
        if cycles.is_multiple_of(TAIL_EVERY) {
            missed += record_misses(&mut misses, &mut sink, period_ns);
        }
        cycles += 1;
        beat.beats.store(cycles, Ordering::Relaxed);
        std::thread::sleep(DRAIN);
    }
    missed += record_misses(&mut misses, &mut sink, period_ns);
    beat.stop.store(true, Ordering::Relaxed);
    sd::notify_stopping("recorder", cycles);
    let finished = sink.finish();
    print_end(
        &finished,
        started,
        missed,
        misses.unparsed,
        limits.max_total_mib,
    );
    match failure {
        Some(e) => Err(e.context("receiving")),
        None => Ok(()),
    }
}

/// The spec's `[recording]` with what the options override, checked.
fn limits_of(args: &RecordOptions, spec: &RunSpec) -> anyhow::Result<ddev_stack::spec::Recording> {
    let mut limits = spec.recording.clone().with_context(|| {
        format!(
            "{}: no [recording] table (dir, max_file_mib, max_total_mib, min_free_mib)",
            args.spec.display()
        )
    })?;
    if let Some(d) = &args.out {
        limits.dir = std::path::absolute(d)?;
    }
    limits.max_file_mib = args.max_file_mib.unwrap_or(limits.max_file_mib);
    limits.max_total_mib = args.max_total_mib.unwrap_or(limits.max_total_mib);
    if args.foxglove.is_some() {
        limits.foxglove.clone_from(&args.foxglove);
    }
    limits
        .validate()
        .map_err(|e| anyhow::anyhow!("{}", e.within("recording")))?;
    Ok(limits)
}

/// The recorder's last lines: what it wrote, deleted, could not record or lost.
fn print_end(
    finished: &crate::record_sink::Finished,
    started: Instant,
    missed: u64,
    unparsed: u64,
    max_total_mib: f64,
) {
    if let Some(f) = &finished.folder {
        ddev_runtime::errln!(
            "ddev record: {:.1} s: {} file(s) in {}, {} messages ({missed} deadline misses, \
             {} unparsed log lines); {} deleted to stay within {} MiB; {} not recorded (short \
             of space: {} pause(s)), {} lost (writer behind)",
            started.elapsed().as_secs_f64(),
            f.closed,
            f.dir().display(),
            f.messages,
            unparsed,
            f.deleted,
            max_total_mib,
            f.unrecorded,
            f.pauses,
            f.lost,
        );
        if let Some(e) = &f.error {
            ddev_runtime::errln!("ddev record: warning: {e}");
        }
    }
    if let Some(l) = &finished.live {
        ddev_runtime::errln!("ddev record: live view: {l}");
    }
}

/// The deadline misses logged since the last call, into the recording at their tick's time.
fn record_misses(misses: &mut DeadlineTail, sink: &mut RecordSink, period_ns: u64) -> u64 {
    let mut n = 0;
    misses.poll(|m| {
        n += 1;
        let (tick, time) = (m.tick, m.tick.saturating_mul(period_ns));
        sink.write_named(DEADLINE_MISSES, DEADLINE_MISS_TYPE, tick, time, m);
    });
    n
}
