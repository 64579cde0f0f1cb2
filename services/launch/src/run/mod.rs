//! `ddev run [TOPOLOGY]`: the stack as separate OS processes over iceoryx2 — plant, AMPC,
//! DYC, allocator and CAN bridge — in lockstep (deterministic: the same CSV as `ddev sim`) or
//! in real time (absolute periodic clock, per-hop latency, deadline misses). Starts the nodes
//! downstream first, records every tick off the topics, supervises (restarts per the
//! topology), stops everything cleanly, and prints the summary, the per-hop latency and the
//! deadline misses.

pub mod out_dir;
mod report;
mod report_json;
mod seal;
mod spec;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ddev_stack::RunSpec;
use ddev_stack::spec::{Crash, Delay};
use ddev_types::NodeId;

use crate::supervisor::Supervisor;
use ddev_record::run_recorder::{LastCheckpoint, RecordJob, Recorder, Recording};
use ddev_variant::fault::Signal;

pub use spec::lock_out_dir;

#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Deploy topology (configs/deploy/*.toml); default: the embedded lockstep.toml.
    pub topology: Option<PathBuf>,
    /// Scenario TOML; default: the embedded 72 km/h double lane change.
    pub scenario: Option<PathBuf>,
    pub variant: ddev_variant::Variant,
    /// Run this long instead of the scenario's duration, s (e.g. a 60 s realtime run).
    pub duration: Option<f64>,
    /// Output folder (run spec, configs, CSVs, node logs, CAN log, latency, deadline misses).
    pub out: PathBuf,
    /// iceoryx2 prefix of the run's resources (default: ddev_<pid>_).
    pub prefix: Option<String>,
    /// The file mode mask of everything the run writes (octal): by default its folders are
    /// 0750 and its files 0640, a vehicle's logs being private; `--umask 022` opens them to
    /// every user.
    pub umask: u32,
    /// Make a node exit with a failure at a tick, once (to show supervision): `ampc@200`.
    pub inject_crash: Option<Crash>,
    /// Make a node's work take longer on purpose (deadline misses to trace and show):
    /// `ampc=15@every 100` (ms; every 100th tick), `dyc=2` (every tick).
    pub inject_delay: Option<Delay>,
    /// Write a Chrome/Perfetto trace of the run (ui.perfetto.dev opens it): a track per
    /// process, a slice per cycle, flows along the pipeline, an event per deadline miss.
    pub trace: Option<PathBuf>,
    /// How the run's listeners are woken, overriding the topology's `events`: `socket`
    /// (iceoryx2's Unix datagram sockets) or `semaphore` (a futex wake in shared memory).
    pub events: Option<ddev_runtime::EventKind>,
    /// Do not write the run's MCAP recording (`<scenario>_<variant>.mcap`: every topic, the
    /// CAN frames, Health, deadline misses, the configs; Foxglove opens it).
    pub no_mcap: bool,
    /// Serve the run's topics live on the Foxglove WebSocket protocol, read-only (Foxglove →
    /// Open connection → Foxglove WebSocket → ws://ADDR; layout: configs/foxglove/dlc.json).
    /// Bound to loopback unless another address is given; port 0 picks a free one.
    pub foxglove: Option<std::net::SocketAddr>,
    /// Print the report as one JSON object on stdout instead of the text (the summary's
    /// figures, per-hop latency, every node's counters, the outputs).
    pub json: bool,
}

/// The hidden `ddev node <name> --spec FILE`.
#[derive(Clone, Debug)]
pub struct NodeOptions {
    pub name: NodeId,
    pub spec: PathBuf,
}

pub fn node(args: &NodeOptions) -> anyhow::Result<()> {
    let spec = RunSpec::from_args()?;
    match args.name {
        NodeId::Plant => ddev_plant_node::run(&spec).map_err(Into::into),
        NodeId::Ampc => ddev_ampc_node::run(&spec).map_err(Into::into),
        NodeId::Dyc => ddev_dyc_node::run(&spec).map_err(Into::into),
        NodeId::Allocator => ddev_allocator_node::run(&spec).map_err(Into::into),
        NodeId::Estimator => ddev_estimator_node::run(&spec).map_err(Into::into),
        NodeId::Gnss => ddev_gnss_node::run(&spec).map_err(Into::into),
        NodeId::CanBridge => ddev_can_bridge_node::run(&spec).map_err(Into::into),
        other @ (NodeId::Recorder | NodeId::Bench) => {
            anyhow::bail!("{other}: not a node process ({})", NodeId::process_names())
        }
    }
}

/// `--umask`: an octal mode mask of at most 0777.
pub fn parse_umask(s: &str) -> Result<u32, String> {
    u32::from_str_radix(s, 8)
        .ok()
        .filter(|m| *m <= 0o777)
        .ok_or_else(|| format!("{s:?}: allowed: an octal mask 000..=777 (e.g. 027)"))
}

pub fn run(args: &RunOptions) -> anyhow::Result<()> {
    let resolved = spec::scenario_in_topology_place(args)?;
    let args = resolved.as_ref().unwrap_or(args);
    // a signal from now on is a clean stop of the whole run, never the default action
    ddev_runtime::signals::install();
    // every flag's range first: nothing is created for a run that cannot start
    let prefix = spec::run_prefix(args)?;
    // everything the run and its nodes (who inherit it) create
    // SAFETY: umask(2) has no preconditions.
    unsafe { libc::umask(args.umask as libc::mode_t) };
    let dir = out_dir::prepare(&args.out, args.umask)?;
    let _lock = lock_out_dir(&dir)?;
    // what runs killed before they could clean up left (never a live run's folder)
    let reclaimed = ddev_runtime::ports::root::reclaim_dead_runs();
    if !reclaimed.is_empty() {
        ddev_runtime::errln!(
            "ddev run: removed the iceoryx2 folders of {} run(s) whose supervisor is gone",
            reclaimed.len()
        );
    }
    // every exit path: the run's iceoryx2 folder goes with it (once its nodes are reaped)
    let folder = ddev_runtime::ports::root::RunFolder::new()?;
    ddev_runtime::ports::set_root_path(folder.path());
    run_in(args, &dir, &prefix, folder.path())
}

/// A run started: its spec and set-up, the nodes under supervision, the recorder.
struct Started {
    spec: RunSpec,
    setup: ddev_sim::SimSetup,
    label: String,
    csv_path: PathBuf,
    sup: Supervisor,
    recorder: JoinHandle<anyhow::Result<Recording>>,
    /// Tells the recorder to end.
    stop: Arc<AtomicBool>,
    signals: Vec<Signal>,
    /// The sealed spec and configs: held open for the whole run, because every node (the
    /// plant, started after this, and any restart) reads them as `/proc/self/fd/N` of ours.
    _sealed: seal::Sealed,
}

fn run_in(args: &RunOptions, dir: &Path, prefix: &str, iceoryx2_root: &Path) -> anyhow::Result<()> {
    let mut run = start(args, dir, prefix, iceoryx2_root)?;
    // every CPU kept out of its idle halt for the whole run where the topology asks for it
    let _idle_poll = idle_poll(&run.spec);
    let wall = Instant::now();
    if let Err(e) = run.sup.start(NodeId::Plant) {
        // (a signal before the plant's start, say): the recorder's node goes before the run's
        // files are swept, or its files outlive the process
        run.stop.store(true, Ordering::Relaxed);
        run.sup.stop(Duration::ZERO);
        let _ = run.recorder.join();
        return Err(e);
    }
    ddev_runtime::errln!(
        "ddev run: {} nodes up (prefix {}); to look inside: ddev monitor --out {dir}, ddev echo \
         ddev/plant/vehicle_state --out {dir} (and with iceoryx2's iox2, if installed: cd {dir} \
         && iox2 service list)",
        run.spec.topology.nodes.len(),
        run.spec.prefix,
        dir = dir.display()
    );
    let progress = progress_bar(&run.spec);
    let signals = std::mem::take(&mut run.signals);
    let failure = supervise(
        &mut run.sup,
        &run.recorder,
        signals,
        wall,
        progress.as_ref(),
    );
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    let elapsed = wall.elapsed().as_secs_f64();
    let grace = match failure.is_some() || !run.sup.finished(NodeId::Plant) {
        true => Duration::ZERO, // failed or interrupted: stop the nodes now
        false => Duration::from_millis(run.spec.topology.supervision.stop_timeout_ms),
    };
    if failure.is_some() {
        run.stop.store(true, Ordering::Relaxed);
    }
    run.sup.stop(grace);
    run.stop.store(true, Ordering::Relaxed);
    let Started {
        spec,
        setup,
        label,
        csv_path,
        sup,
        recorder,
        _sealed,
        ..
    } = run;
    let recording = recorder
        .join()
        .map_err(|_| anyhow::anyhow!("the recorder panicked"))?;
    if let Some(e) = failure {
        return Err(e);
    }
    // a node that ended badly fails the run, after the report of what did run
    let nodes = check_nodes(&sup, dir);
    let mut recording = recording?;
    if let Some(out) = &mut recording.outputs.mcap {
        ddev_record::mcap_run::finish(out, &spec);
    }
    let ended = report::Ended {
        spec: &spec,
        setup: &setup,
        label: &label,
        csv_path: &csv_path,
        sup: &sup,
        recording: &recording,
        elapsed,
    };
    let lost = report::print_report(args, &ended, dir)?;
    nodes?;
    report::verdict(&lost, &recording, &spec)
}

/// The spec built and sealed, the controllers up, the recorder subscribed (before the
/// plant starts the first tick).
fn start(
    args: &RunOptions,
    dir: &Path,
    prefix: &str,
    iceoryx2_root: &Path,
) -> anyhow::Result<Started> {
    let (mut spec, setup) = spec::build(args, dir, prefix)?;
    spec.iceoryx2_root = Some(iceoryx2_root.to_path_buf());
    let v = &args.variant;
    let signals = ddev_variant::fault::signal_schedule(&v.faults);
    let spec_path = spec::prepare_out_dir(&mut spec, dir)?;
    let label = v.label();
    let csv_path = dir.join(format!("{}_{label}.csv", setup.scenario.name));
    let mcap_path = dir.join(format!("{}_{label}.mcap", setup.scenario.name));
    let live = args.foxglove.map(ddev_record::live::bind).transpose()?;
    if let Some(l) = &live {
        ddev_runtime::errln!(
            "ddev run: live view on {} (Foxglove WebSocket; layout configs/foxglove/dlc.json)",
            l.url()?
        );
    }
    let (sealed, node_spec) = seal::Sealed::of(&spec)?;
    let last_checkpoint = LastCheckpoint::default();
    let sup = start_controllers(&spec, &sealed, dir, &last_checkpoint)?;
    let stop = Arc::new(AtomicBool::new(false));
    let recorder = spawn_recorder(RecordJob {
        spec: spec.clone(),
        setup: setup.clone(),
        csv_path: csv_path.clone(),
        mcap_path: (!args.no_mcap).then(|| mcap_path.clone()),
        live,
        // what the nodes read: the sealed copies
        attachments: ddev_record::mcap_run::config_files(&node_spec, &spec_path, "ddev run"),
        identity: ddev_record::mcap_run::identity(&spec, &label),
        stop: stop.clone(),
        last_checkpoint,
    })?;
    Ok(Started {
        spec,
        setup,
        label,
        csv_path,
        sup,
        recorder,
        stop,
        signals,
        _sealed: sealed,
    })
}

/// A realtime run takes its duration: a progress line on a terminal (none otherwise).
fn progress_bar(spec: &RunSpec) -> Option<indicatif::ProgressBar> {
    (!spec.lockstep()).then(|| {
        let ms = spec.tick_limit() * u64::from(spec.period_ms);
        let bar = indicatif::ProgressBar::new(ms);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "  {bar:30} {elapsed} of {msg} realtime (Ctrl-C stops it cleanly)",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(format!("{:.0} s", ms as f64 / 1e3));
        bar
    })
}

fn start_controllers(
    spec: &RunSpec,
    sealed: &seal::Sealed,
    dir: &Path,
    last_checkpoint: &LastCheckpoint,
) -> anyhow::Result<Supervisor> {
    let mut sup = Supervisor::new(
        sealed.spec_path(),
        dir,
        spec.topology.supervision,
        !spec.lockstep(),
    )?;
    let names = sealed.names();
    sup.explain_with(move |line| names.name_files(line));
    if let Some(path) = spec.plant_checkpoint.clone() {
        let last_checkpoint = last_checkpoint.clone();
        sup.before_restart(move |name| {
            let last = last_checkpoint.lock().ok().and_then(|c| *c);
            if let (Some(c), NodeId::Plant) = (last, name)
                && let Err(e) = ddev_plant_node::checkpoint::write(&path, &c)
            {
                ddev_runtime::errln!("ddev run: {}: {e}", path.display());
            }
        });
    }
    for name in spec.topology.nodes.iter().filter(|n| **n != NodeId::Plant) {
        sup.start(*name)?;
    }
    Ok(sup)
}

/// The recorder in its own thread (iceoryx2 ports stay in the thread that made them), once
/// its subscriptions exist.
fn spawn_recorder(job: RecordJob) -> anyhow::Result<JoinHandle<anyhow::Result<Recording>>> {
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let recorder = std::thread::spawn(move || -> anyhow::Result<Recording> {
        let r = Recorder::open(&job.spec, job.mcap_path.is_some() || job.live.is_some());
        let _ = ready_tx.send(r.is_ok());
        r?.record(&job)
    });
    anyhow::ensure!(
        ready_rx.recv().unwrap_or(false),
        "the recorder could not subscribe"
    );
    Ok(recorder)
}

/// Until the plant (the clock) is done, or SIGINT/SIGTERM ended the recording: sends the
/// scheduled signals and polls the supervisor (restarts). Returns its failure, if any.
fn supervise<T>(
    sup: &mut Supervisor,
    recorder: &JoinHandle<T>,
    signals: Vec<Signal>,
    wall: Instant,
    progress: Option<&indicatif::ProgressBar>,
) -> Option<anyhow::Error> {
    let mut signals = signals.into_iter().peekable();
    while !sup.finished(NodeId::Plant) && !recorder.is_finished() {
        if let Some(bar) = progress {
            bar.set_position(wall.elapsed().as_millis() as u64);
        }
        if ddev_runtime::signals::termination_requested() {
            break; // SIGINT/SIGTERM: stop the nodes now (the recorder sees it too)
        }
        while let Some(sig) = signals.next_if(|s| s.at <= wall.elapsed()) {
            if let Err(e) = sup.signal(sig.node, sig.signal, sig.what) {
                ddev_runtime::errln!("ddev run: {e:#}");
            }
        }
        if let Err(e) = sup.poll() {
            return Some(e);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

/// Every node ended well; a signal that stopped them (some exit non-zero mid start-up) is
/// the cause to name.
fn check_nodes(sup: &Supervisor, dir: &Path) -> anyhow::Result<()> {
    let failed = sup.failed();
    anyhow::ensure!(
        failed.is_empty() || !ddev_runtime::signals::termination_requested(),
        "interrupted by a signal; the nodes were stopped (logs in {})",
        dir.display()
    );
    anyhow::ensure!(
        failed.is_empty(),
        "nodes failed: {} (logs in {})",
        failed.join(", "),
        dir.display()
    );
    Ok(())
}

/// Realtime with topology `idle_poll`: every CPU kept out of its idle halt for the run, where
/// the nodes can run at their SCHED_FIFO priorities (validated: each has one). Where this
/// process may not make a thread SCHED_FIFO the nodes may not either, and the spinners would
/// take their CPU for milliseconds: a warning, and no spinners.
fn idle_poll(spec: &RunSpec) -> Option<ddev_runtime::rt::IdlePoll> {
    if !spec.topology.idle_poll || spec.lockstep() {
        return None;
    }
    if !ddev_runtime::rt::fifo_permitted() {
        ddev_runtime::errln!(
            "ddev run: warning: idle_poll not applied: SCHED_FIFO is not permitted here, so \
             the nodes run with normal scheduling and the spinners would stall them"
        );
        return None;
    }
    let poll = ddev_runtime::rt::IdlePoll::start("ddev run");
    // stderr, as every status line of the run (stdout may be `--json`'s report)
    ddev_runtime::errln!(
        "ddev run: idle poll: {} CPU(s) kept out of their idle halt (a SCHED_IDLE spinner each; the nodes at SCHED_FIFO)",
        poll.threads()
    );
    Some(poll)
}
