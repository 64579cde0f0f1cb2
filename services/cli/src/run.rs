//! `ddev run [TOPOLOGY]`: the stack as separate OS processes over iceoryx2 — plant, AMPC,
//! DYC, allocator and CAN bridge — in lockstep (deterministic: the same CSV as `ddev sim`) or
//! in real time (absolute periodic clock, per-hop latency, deadline misses). Starts the nodes
//! downstream first, records every tick off the topics, supervises (restarts per the
//! topology), stops everything cleanly, and prints the summary, the per-hop latency and the
//! deadline misses.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::latency::{HopStats, format_table};
use ddev_runtime::spec::{Crash, Delay, NODES};
use ddev_runtime::{Clock, LOCKSTEP_TIMEOUT, Pub, RunSpec, Sub, Topology, create_node};
use ddev_types::{
    CHASSIS_DEMAND, ChassisDemand, ESTIMATED_STATE, Header, Health, Message, NodeState,
    PLANT_CHECKPOINT, PlantCheckpoint, RECORDED, STEERING_CMD, Stamp, SteeringCmd, VEHICLE_STATE,
    VehicleState, WHEEL_TORQUE_CMD, WheelTorqueCmd, health_topic,
};

use crate::fault::Fault;
use crate::supervisor::Supervisor;
use crate::{embedded, sim};
use ddev_vehicle::StateSource;

#[derive(clap::Args)]
pub struct Args {
    /// Deploy topology (configs/deploy/*.toml); default: the embedded lockstep.toml.
    pub topology: Option<PathBuf>,
    /// Scenario TOML; default: the embedded 72 km/h double lane change.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub variant: sim::VariantArgs,
    /// Run this long instead of the scenario's duration, s (e.g. a 60 s realtime run).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Output folder (run spec, configs, CSVs, node logs, CAN log, latency, deadline misses).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// iceoryx2 prefix of the run's resources (default: ddev_<pid>_).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Make a node exit with a failure at a tick, once (to show supervision): `ampc@200`.
    #[arg(long)]
    pub inject_crash: Option<Crash>,
    /// Make a node's work take longer on purpose (deadline misses to trace and show):
    /// `ampc=15@every 100` (ms; every 100th tick), `dyc=2` (every tick).
    #[arg(long)]
    pub inject_delay: Option<Delay>,
    /// Write a Chrome/Perfetto trace of the run (ui.perfetto.dev opens it): a track per
    /// process, a slice per cycle, flows along the pipeline, an event per deadline miss.
    #[arg(long)]
    pub trace: Option<PathBuf>,
}

/// The hidden `ddev node <name> --spec FILE`.
#[derive(clap::Args)]
pub struct NodeArgs {
    #[arg(value_parser = NODES)]
    pub name: String,
    #[arg(long)]
    pub spec: PathBuf,
}

pub fn node(args: &NodeArgs) -> anyhow::Result<()> {
    let spec = RunSpec::from_args()?;
    match args.name.as_str() {
        "plant" => ddev_plant_node::run(&spec),
        "ampc" => ddev_ampc_node::run(&spec).map_err(Into::into),
        "dyc" => ddev_dyc_node::run(&spec).map_err(Into::into),
        "allocator" => ddev_allocator_node::run(&spec).map_err(Into::into),
        "estimator" => ddev_estimator_node::run(&spec).map_err(Into::into),
        _ => ddev_can_bridge_node::run(&spec).map_err(Into::into),
    }
}

/// `path` if given, else the embedded default written into `dir`.
fn materialise(
    dir: &Path,
    path: Option<&PathBuf>,
    default: (&str, &str),
) -> anyhow::Result<PathBuf> {
    if let Some(p) = path {
        return Ok(p.clone());
    }
    let name = Path::new(default.0).file_name().context("embedded name")?;
    let target = dir.join(name);
    std::fs::write(&target, default.1)
        .with_context(|| format!("{}: cannot write", target.display()))?;
    Ok(target)
}

/// The scenario file the plant reads: the given (or embedded) one, with the `--fault`
/// actuator faults appended as `[[faults]]` tables when there are any.
fn scenario_file(dir: &Path, args: &Args) -> anyhow::Result<PathBuf> {
    let given = materialise(dir, args.scenario.as_ref(), embedded::SCENARIO_DLC_72)?;
    let faults: Vec<_> = args
        .variant
        .faults
        .iter()
        .filter_map(|f| match f {
            Fault::Actuator(a) => Some(crate::fault::to_toml(a)),
            Fault::Sensor(s) => Some(crate::fault::sensor_to_toml(s)),
            _ => None,
        })
        .collect();
    if faults.is_empty() {
        return Ok(given);
    }
    let mut text = std::fs::read_to_string(&given)
        .with_context(|| format!("{}: cannot read", given.display()))?;
    text.push_str(
        "
# --fault
",
    );
    text.extend(faults);
    let target = dir.join("scenario_with_faults.toml");
    std::fs::write(&target, text).with_context(|| format!("{}: cannot write", target.display()))?;
    Ok(target)
}

/// A signal `--fault kill:`/`stop:` sends, `at` after the plant started.
struct Signal {
    at: Duration,
    node: String,
    signal: libc::c_int,
    what: &'static str,
}

fn signal_schedule(faults: &[Fault]) -> Vec<Signal> {
    let at = Duration::from_secs_f64;
    let mut s = Vec::new();
    for f in faults {
        match f {
            Fault::Kill { node, at_s } => s.push(Signal {
                at: at(*at_s),
                node: node.clone(),
                signal: libc::SIGKILL,
                what: "SIGKILL",
            }),
            Fault::Stop { node, at_s, for_s } => {
                s.push(Signal {
                    at: at(*at_s),
                    node: node.clone(),
                    signal: libc::SIGSTOP,
                    what: "SIGSTOP",
                });
                s.push(Signal {
                    at: at(at_s + for_s),
                    node: node.clone(),
                    signal: libc::SIGCONT,
                    what: "SIGCONT",
                });
            }
            _ => {}
        }
    }
    s.sort_by_key(|x| x.at);
    s
}

/// `ddev run`'s own iceoryx2 node: subscribes to the control topics and records every tick
/// as `ddev sim` does (the same CSV and summary). In lockstep it acknowledges each tick and
/// the plant waits for that, so nothing is lost; in real time it never holds the loop up, and
/// a tick with a message missing is counted, not recorded.
struct Recorder {
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    state: Sub<VehicleState>,
    /// The estimator's state (`state_source = "estimator"`).
    estimate: Option<Sub<VehicleState>>,
    steering: Sub<SteeringCmd>,
    demand: Sub<ChassisDemand>,
    torque: Sub<WheelTorqueCmd>,
    checkpoint: Sub<PlantCheckpoint>,
    bridge_health: Sub<Health>,
    ack: Pub<Header>,
}

/// The plant's latest checkpoint, as the recorder saw it (for restarting a killed plant).
type LastCheckpoint = Arc<std::sync::Mutex<Option<PlantCheckpoint>>>;

/// What the recorder saw.
struct Recording {
    summary: ddev_sim::Summary,
    rows: u64,
    incomplete: u64,
    /// The bridge's safe-state episodes: (first tick, ticks), from its Health.
    safe_state: Vec<(u64, u64)>,
    /// SIGINT/SIGTERM ended the run early.
    interrupted: bool,
    /// Rows the CSV did not take (full disk, …), and the first error with the path.
    csv_failed: u64,
    csv_error: Option<String>,
}

/// The recorder's CSV: each row written and flushed at once (a killed run leaves whole rows);
/// a failure is named once (with the path) and counted, never raised.
struct CsvOut {
    w: Option<csv::Writer<std::fs::File>>,
    path: PathBuf,
    failed: u64,
    error: Option<String>,
}

impl CsvOut {
    fn create(path: &Path) -> Self {
        let mut out = Self {
            w: None,
            path: path.to_path_buf(),
            failed: 0,
            error: None,
        };
        match csv::Writer::from_path(path) {
            Ok(w) => out.w = Some(w),
            Err(e) => out.fail(&e),
        }
        out
    }

    fn fail(&mut self, e: &dyn std::fmt::Display) {
        self.failed += 1;
        if self.error.is_none() {
            let text = format!("{}: {e}", self.path.display());
            eprintln!("ddev run: {text} (the run goes on; further failures are counted)");
            self.error = Some(text);
        }
    }

    fn write<I: AsRef<[u8]>>(&mut self, record: impl IntoIterator<Item = I>) {
        let r = match &mut self.w {
            Some(w) => w.write_record(record).and_then(|()| Ok(w.flush()?)),
            None => Err(csv::Error::from(std::io::Error::other("not open"))),
        };
        if let Err(e) = r {
            self.fail(&e);
        }
    }
}

impl Recorder {
    fn open(prefix: &str, estimating: bool) -> anyhow::Result<Self> {
        let node = create_node("recorder", prefix)?;
        const N: usize = 64;
        Ok(Self {
            state: Sub::open_buffered(&node, &VEHICLE_STATE, N)?,
            estimate: match estimating {
                true => Some(Sub::open_buffered(&node, &ESTIMATED_STATE, N)?),
                false => None,
            },
            steering: Sub::open_buffered(&node, &STEERING_CMD, N)?,
            demand: Sub::open_buffered(&node, &CHASSIS_DEMAND, N)?,
            torque: Sub::open_buffered(&node, &WHEEL_TORQUE_CMD, N)?,
            checkpoint: Sub::open(&node, &PLANT_CHECKPOINT)?,
            bridge_health: Sub::open_buffered(
                &node,
                &health_topic("can-bridge").context("topic")?,
                N,
            )?,
            ack: Pub::open(&node, &RECORDED)?,
            _node: node,
        })
    }

    /// The sample of tick `k` on `sub`: in lockstep it must come; in real time it has until
    /// three periods after the state was published (so the recorder never falls behind).
    fn take<T: Message>(
        sub: &Sub<T>,
        k: u64,
        spec: &RunSpec,
        published_ns: u64,
    ) -> anyhow::Result<Option<T>> {
        if spec.lockstep() {
            return Ok(Some(sub.take_seq(k, LOCKSTEP_TIMEOUT)?.with_context(
                || {
                    format!(
                        "{}: tick {k} not there within {LOCKSTEP_TIMEOUT:?}",
                        sub.topic()
                    )
                },
            )?));
        }
        let until = published_ns + 3 * u64::from(spec.period_ms) * 1_000_000;
        let left = Duration::from_nanos(until.saturating_sub(monotonic_ns()));
        Ok(sub.take_seq(k, left)?)
    }

    fn record(
        &self,
        spec: &RunSpec,
        setup: &ddev_sim::SimSetup,
        csv_path: &Path,
        stop: &AtomicBool,
        last_checkpoint: &LastCheckpoint,
    ) -> anyhow::Result<Recording> {
        let path = setup.scenario.build_path();
        let mut truth = ddev_sim::TruePathError::new(path.clone());
        let mut summary = ddev_sim::SummaryBuilder::new(setup.control_period_s);
        // an observer: a file that cannot be written is named once and counted, and the
        // recording (and the control loop) go on; every row is flushed as it is written
        let mut csv_out = CsvOut::create(csv_path);
        csv_out.write(sim::csv_header());
        if spec.lockstep() {
            self.ack.wait_for_subscribers(1, LOCKSTEP_TIMEOUT)?;
        }
        let (mut rows, mut incomplete, mut interrupted) = (0, 0, false);
        let mut safe_state: Vec<(u64, u64)> = Vec::new();
        for k in 0..spec.tick_limit() {
            // the plant is the clock: its state comes every tick, unless the run has ended
            // the plant is the clock: its state comes every tick until the run ends
            if ddev_runtime::signals::termination_requested() {
                interrupted = true; // SIGINT/SIGTERM: iceoryx2's handler saw it
                break;
            }
            let waiting = Instant::now();
            let s = loop {
                match self.state.take_seq(k, Duration::from_millis(100))? {
                    Some(s) => break Some(s),
                    None if self.state.has_ahead() => break None, // tick k's state was lost
                    None if stop.load(Ordering::Relaxed) => break None,
                    None if ddev_runtime::signals::termination_requested() => {
                        interrupted = true;
                        break None;
                    }
                    None => anyhow::ensure!(
                        !spec.lockstep() || waiting.elapsed() < LOCKSTEP_TIMEOUT,
                        "no state for tick {k} within {LOCKSTEP_TIMEOUT:?}"
                    ),
                }
            };
            let Some(s) = s else {
                if stop.load(Ordering::Relaxed) || interrupted {
                    break;
                }
                incomplete += 1;
                continue;
            };
            if let Some(c) = self.checkpoint.latest()?
                && let Ok(mut last) = last_checkpoint.lock()
            {
                *last = Some(c);
            }
            let published = s.header.trace.get(Stamp::StatePublished).unwrap_or(0);
            let c = Self::take(&self.steering, k, spec, published)?;
            let d = Self::take(&self.demand, k, spec, published)?;
            let t = Self::take(&self.torque, k, spec, published)?;
            let h = Self::take(&self.bridge_health, k, spec, published)?;
            let e = match &self.estimate {
                Some(sub) => Self::take(sub, k, spec, published)?,
                None => None,
            };
            let estimate = e.as_ref().map(VehicleState::state);
            let complete = c.is_some()
                && d.is_some()
                && t.is_some()
                && (self.estimate.is_none() || e.is_some());
            let (c, d, t) = (
                c.unwrap_or_default(),
                d.unwrap_or_default(),
                t.unwrap_or_default(),
            );
            let ampc = ddev_ampc_node::convert::from_wire(&c);
            let nearest = path.at(ampc.s_m);
            // the DYC's target, from the state it read
            let read = estimate.unwrap_or_else(|| s.state());
            let (target, _) = setup.scenario.speed.target_and_accel(
                read.distance_m,
                read.t_s,
                read.vx_mps,
                setup.control_period_s,
            );
            let row = ddev_sim::SimRow {
                tick: k,
                plant: ddev_plant_node::convert::from_wire(&s),
                ampc,
                dyc: ddev_dyc_node::convert::from_wire(&d),
                torque_nm: t.torque_nm,
                allocation: ddev_allocator::AllocationStatus::Exact,
                target_speed_mps: target,
                available_mask: t.wheel_available_mask,
                bridge_safe_state: h.is_some_and(|h| h.state == NodeState::SafeState as u8),
                x_ref_m: nearest.x,
                y_ref_m: nearest.y,
                lateral_error_m: match estimate {
                    Some(_) => truth.lateral_error_m(s.x_m, s.y_m),
                    None => ampc.lateral_error_m,
                },
                estimate,
            };
            // a tick without the bridge's Health (it was late) continues an episode
            let open = safe_state.last().is_some_and(|(from, n)| from + n == k);
            match (h.map(|h| h.state == NodeState::SafeState as u8), open) {
                (Some(true), false) => safe_state.push((k, 1)),
                (Some(true) | None, true) => {
                    if let Some((_, n)) = safe_state.last_mut() {
                        *n += 1;
                    }
                }
                _ => {}
            }
            let mut record = sim::csv_record(&row);
            // an outage (realtime): the messages that did not come leave their cells blank
            for (missing, columns) in [
                (c.header.seq != k, sim::AMPC_COLUMNS),
                (d.header.seq != k, sim::DYC_COLUMNS),
                (t.header.seq != k, sim::ALLOCATOR_COLUMNS),
                (
                    self.estimate.is_some() && e.is_none(),
                    sim::ESTIMATOR_COLUMNS,
                ),
                (h.is_none(), &["bridge_safe_state"][..]),
            ] {
                if missing {
                    sim::blank(&mut record, columns);
                }
            }
            csv_out.write(&record);
            if !complete {
                incomplete += 1;
                continue;
            }
            summary.add(&row);
            rows += 1;
            if spec.lockstep() {
                self.ack.send(Header::new(k, s.header.sim_time_ns))?;
            }
        }
        Ok(Recording {
            summary: summary.finish(),
            rows,
            incomplete,
            safe_state,
            interrupted,
            csv_failed: csv_out.failed,
            csv_error: csv_out.error,
        })
    }
}

/// The run's prefix: `--prefix` (checked: it becomes part of file names) or `ddev_<pid>_`.
fn run_prefix(args: &Args) -> anyhow::Result<String> {
    match &args.prefix {
        Some(p) => {
            ddev_runtime::spec::check_prefix("--prefix", p)?;
            Ok(p.clone())
        }
        None => Ok(format!("ddev_{}_", std::process::id())),
    }
}

/// The run's tick count from `--duration` (or the scenario's): at least one control period,
/// at most a day.
fn run_ticks(duration_s: f64, period_s: f64, flag: bool) -> anyhow::Result<u64> {
    let field = if flag {
        "--duration"
    } else {
        "scenario duration_s"
    };
    let ticks = (duration_s / period_s).round();
    if !(duration_s.is_finite() && duration_s <= 86_400.0 && ticks >= 1.0) {
        anyhow::bail!(ddev_vehicle::config::FieldError::new(
            field,
            ddev_vehicle::config::show(duration_s),
            format!("allowed: [{period_s}, 86400] s (at least one control period)")
        ));
    }
    Ok(ticks as u64)
}

/// `--out` for one run at a time: an exclusive lock on `DIR/.lock`, held until the run ends
/// (a second run on the same folder is refused, naming it and the holder's pid).
pub fn lock_out_dir(dir: &Path) -> anyhow::Result<std::fs::File> {
    use std::io::{Read, Seek, Write};
    use std::os::fd::AsRawFd;
    let path = dir.join(".lock");
    let mut f = std::fs::File::options()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .open(&path)
        .with_context(|| format!("{}: cannot open", path.display()))?;
    // SAFETY: flock(2) on a file descriptor we own.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let mut holder = String::new();
        let _ = f.read_to_string(&mut holder);
        anyhow::bail!(
            "--out {}: another run is using this folder (pid {}); choose another --out",
            dir.display(),
            holder.trim()
        );
    }
    f.set_len(0)?;
    f.rewind()?;
    write!(f, "{}", std::process::id())?;
    Ok(f)
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    // a signal from now on is a clean stop of the whole run, never the default action
    ddev_runtime::signals::install();
    // every flag's range first: nothing is created for a run that cannot start
    let prefix = run_prefix(args)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create", args.out.display()))?;
    let dir = std::fs::canonicalize(&args.out)?;
    let _lock = lock_out_dir(&dir)?;
    let r = run_in(args, &dir, &prefix);
    // every exit path: no iceoryx2 file of the run's own prefix is left
    crate::cleanup::remove_run_files(&prefix);
    r
}

fn run_in(args: &Args, dir: &Path, prefix: &str) -> anyhow::Result<()> {
    let dir = dir.to_path_buf();
    let topology: Topology = embedded::load_or(args.topology.as_ref(), embedded::DEPLOY_LOCKSTEP)?;
    ddev_runtime::spec::check_period_ms("--period-ms", args.variant.period_ms)?;
    if let Err(cause) = topology.check_period(args.variant.period_ms) {
        let file = args
            .topology
            .clone()
            .unwrap_or_else(|| PathBuf::from(embedded::DEPLOY_LOCKSTEP.0));
        return Err(ddev_vehicle::config::ConfigError::Invalid { file, cause }.into());
    }
    let mut setup = args.variant.setup(args.scenario.as_ref())?;
    // `--state estimator` or the topology's state_source: the estimator node joins
    let mut topology = topology;
    if setup.state_source == StateSource::Estimator
        || topology.state_source == StateSource::Estimator
    {
        setup.state_source = StateSource::Estimator;
        topology.state_source = StateSource::Estimator;
        if !topology.nodes.iter().any(|n| n == "estimator") {
            let at = topology.nodes.len().saturating_sub(1); // before the plant
            topology.nodes.insert(at, "estimator".into());
        }
    }
    let duration_s = args.duration.unwrap_or(setup.scenario.duration_s);
    let ticks = run_ticks(duration_s, setup.control_period_s, args.duration.is_some())?;
    let v = &args.variant;
    let mpc_default = match v.controller {
        sim::Controller::Ampc => embedded::AMPC,
        sim::Controller::LtvMpc => embedded::LTV_MPC_40,
    };
    let spec = RunSpec {
        prefix: prefix.to_string(),
        ticks: Some(ticks),
        period_ms: v.period_ms,
        topology,
        vehicle: v.vehicle.clone(),
        scenario: scenario_file(&dir, args)?,
        mpc: materialise(&dir, v.mpc_config.as_ref(), mpc_default)?,
        dyc: materialise(&dir, v.dyc_config.as_ref(), embedded::DYC)?,
        allocator: materialise(&dir, v.allocator_config.as_ref(), embedded::ALLOCATOR)?,
        bridge: materialise(&dir, None, embedded::BRIDGE)?,
        estimator: Some(materialise(
            &dir,
            v.estimator_config.as_ref(),
            embedded::ESTIMATOR,
        )?),
        dyc_enabled: v.dyc,
        plant_csv: dir.join("plant_trace.csv"),
        can_log: dir.join("can.log"),
        deadline_log: dir.join("deadline_misses.jsonl"),
        latency_json: dir.join("latency.json"),
        cycles_dir: dir.join("cycles"),
        recorder: true,
        publisher_check: ddev_runtime::identity::PublisherCheck::Supervisor,
        pids_dir: Some(dir.join("pids")),
        iceoryx2_root: None,
        crash: args.inject_crash.clone(),
        delay: args.inject_delay.clone(),
        solver_fault_every: 0,
        plant_checkpoint: Some(dir.join("plant_checkpoint.txt")),
        ampc_garbage_ticks: None,
    };
    let mut spec = spec;
    for f in &v.faults {
        match f {
            Fault::Solver { every } => spec.solver_fault_every = *every,
            Fault::Crash(c) => spec.crash = Some(c.clone()),
            Fault::Delay(d) => spec.delay = Some(d.clone()),
            Fault::Garbage { from_s, to_s } => {
                let tick = |t: f64| (t / setup.control_period_s).round() as u64;
                spec.ampc_garbage_ticks = Some((tick(*from_s), tick(*to_s)));
            }
            _ => {}
        }
    }
    ddev_vehicle::config::Validate::validate(&spec)
        .map_err(|e| anyhow::anyhow!("the run spec: {e}"))?;
    let mut signals = signal_schedule(&v.faults).into_iter().peekable();
    std::fs::write(&spec.deadline_log, "")?;
    if let Some(pids) = &spec.pids_dir {
        let _ = std::fs::remove_dir_all(pids);
        std::fs::create_dir_all(pids)?;
        // the recorder is this process
        std::fs::write(
            ddev_runtime::identity::pid_file(pids, "recorder"),
            std::process::id().to_string(),
        )?;
    }
    spec.trust_publishers();
    std::fs::create_dir_all(&spec.cycles_dir)?;
    let _ = std::fs::remove_file(&spec.latency_json);
    for name in NODES {
        let _ = std::fs::remove_file(dir.join(format!("{name}.log")));
        let _ = std::fs::remove_file(spec.cycles_dir.join(format!("{name}.csv")));
    }
    // iceoryx2's own CLI reads ./config/iceoryx2.toml: with the run's prefix in it,
    // `cd <out> && iox2 service list` shows this run's topics
    std::fs::create_dir_all(dir.join("config"))?;
    std::fs::write(
        dir.join("config/iceoryx2.toml"),
        format!("[global]\nprefix = \"{}\"\n", spec.prefix),
    )?;
    let spec_path = dir.join("run.toml");
    std::fs::write(&spec_path, toml::to_string(&spec)?)?;
    let label = v.label();
    let csv_path = dir.join(format!("{}_{label}.csv", setup.scenario.name));

    let mut sup = Supervisor::new(
        &spec_path,
        &dir,
        spec.topology.supervision,
        !spec.lockstep(),
        spec.pids_dir.clone(),
    )?;
    let last_checkpoint = LastCheckpoint::default();
    if let Some(path) = spec.plant_checkpoint.clone() {
        let last_checkpoint = last_checkpoint.clone();
        // a killed plant continues from its last checkpoint (the simulated world waits)
        sup.before_restart(move |name| {
            let last = last_checkpoint.lock().ok().and_then(|c| *c);
            if let (Some(c), "plant") = (last, name)
                && let Err(e) = ddev_plant_node::checkpoint::write(&path, &c)
            {
                eprintln!("ddev run: {}: {e}", path.display());
            }
        });
    }
    let nodes = spec.topology.nodes.clone();
    for name in nodes.iter().filter(|n| *n != "plant") {
        sup.start(name)?;
    }
    // the recorder's subscriptions exist before the plant starts the first tick, and it
    // reads beside the loop (iceoryx2 ports stay in the thread that made them)
    let stop = Arc::new(AtomicBool::new(false));
    let (spec2, setup2, csv2, stop2, last2) = (
        spec.clone(),
        setup.clone(),
        csv_path.clone(),
        stop.clone(),
        last_checkpoint.clone(),
    );
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let recorder = std::thread::spawn(move || -> anyhow::Result<Recording> {
        let r = Recorder::open(&spec2.prefix, spec2.estimating());
        let _ = ready_tx.send(r.is_ok());
        r?.record(&spec2, &setup2, &csv2, &stop2, &last2)
    });
    anyhow::ensure!(
        ready_rx.recv().unwrap_or(false),
        "the recorder could not subscribe"
    );
    let wall = Instant::now();
    sup.start("plant")?;
    eprintln!(
        "ddev run: {} nodes up (prefix {}); to look inside: cd {} && iox2 node list (or: iox2 service list)",
        nodes.len(),
        spec.prefix,
        dir.display()
    );
    let mut failure = None;
    // until the plant (the clock) is done, or SIGINT/SIGTERM ended the recording
    while !sup.finished("plant") && !recorder.is_finished() {
        if ddev_runtime::signals::termination_requested() {
            break; // SIGINT/SIGTERM: stop the nodes now (the recorder sees it too)
        }
        while let Some(sig) = signals.next_if(|s| s.at <= wall.elapsed()) {
            if let Err(e) = sup.signal(&sig.node, sig.signal, sig.what) {
                eprintln!("ddev run: {e:#}");
            }
        }
        if let Err(e) = sup.poll() {
            failure = Some(e);
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let elapsed = wall.elapsed().as_secs_f64();
    let grace = match failure.is_some() || !sup.finished("plant") {
        true => Duration::ZERO, // failed or interrupted: stop the nodes now
        false => Duration::from_millis(spec.topology.supervision.stop_timeout_ms),
    };
    if failure.is_some() {
        stop.store(true, Ordering::Relaxed);
    }
    sup.stop(grace);
    stop.store(true, Ordering::Relaxed);
    let recording = recorder
        .join()
        .map_err(|_| anyhow::anyhow!("the recorder panicked"))?;
    if let Some(e) = failure {
        return Err(e);
    }
    let failed = sup.failed();
    // a signal stopped the nodes (some exit non-zero mid start-up): that is the cause to name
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
    let recording = recording?;
    print_run(&spec, &setup, &sup, &recording, elapsed, &label)?;
    for f in &v.faults {
        println!("  fault       {f}");
    }
    match &recording.csv_error {
        None => println!("  csv         {}", csv_path.display()),
        Some(e) => println!(
            "  csv         INCOMPLETE: {} write(s) failed, the first: {e}",
            recording.csv_failed
        ),
    }
    let mut lost: Vec<String> = recording.csv_error.iter().cloned().collect();
    let reports = sup.reports();
    let report_of = |node: &str| {
        reports
            .iter()
            .filter(|(n, ..)| n == node)
            .find_map(|(_, r, _)| r.clone())
    };
    let observers = [
        (
            "plant trace",
            "plant",
            "plant_trace_write_failures",
            &spec.plant_csv,
            "",
            true,
        ),
        (
            "CAN log    ",
            "can-bridge",
            "can_log_write_failures",
            &spec.can_log,
            " (candump -L; replay with canplayer on a machine with vcan)",
            spec.topology.can.log,
        ),
    ];
    for (label, node, key, path, note, _) in observers.into_iter().filter(|o| o.5) {
        let r = report_of(node);
        let failed: u64 = r
            .iter()
            .flat_map(|r| &r.extra)
            .filter(|(k, _)| k == key)
            .map(|(_, v)| *v)
            .sum();
        if failed == 0 {
            println!("  {label} {}{note}", path.display());
            continue;
        }
        // the node's own word for it (path and error), from its exit report
        let head = format!("{}: ", path.display());
        let first = r
            .iter()
            .flat_map(|r| &r.notes)
            .find(|n| n.starts_with(&head))
            .cloned()
            .unwrap_or_else(|| format!("{}: see {}/{node}.log", path.display(), dir.display()));
        println!("  {label} INCOMPLETE: {failed} record(s) not written, the first: {first}");
        lost.push(first);
    }
    // whatever else a node had to say (e.g. latency.json not written)
    for (node, r, _) in &reports {
        for n in r
            .iter()
            .flat_map(|r| &r.notes)
            .filter(|n| !lost.contains(n))
        {
            println!("  {node:<11} {n}");
        }
    }
    println!("  node logs   {}/<node>.log", dir.display());
    if let Some(path) = &args.trace {
        let (slices, misses) =
            crate::trace::write_chrome_trace(&spec.cycles_dir, &spec.deadline_log, path)?;
        println!(
            "  trace       {} ({slices} cycle slices, {misses} deadline misses; open in ui.perfetto.dev)",
            path.display()
        );
    }
    if !lost.is_empty() {
        anyhow::bail!(
            "the recording is incomplete ({}); control ran to the end",
            lost.join("; ")
        );
    }
    anyhow::ensure!(
        !recording.interrupted && !ddev_runtime::signals::termination_requested(),
        "interrupted by a signal after {} of {} ticks (the results above are partial)",
        recording.rows + recording.incomplete,
        spec.tick_limit()
    );
    Ok(())
}

fn print_run(
    spec: &RunSpec,
    setup: &ddev_sim::SimSetup,
    sup: &Supervisor,
    rec: &Recording,
    elapsed: f64,
    label: &str,
) -> anyhow::Result<()> {
    let ticks = rec.rows + rec.incomplete;
    let sim_s = ticks as f64 * setup.control_period_s;
    let clock = match spec.topology.clock {
        Clock::Lockstep => "lockstep",
        Clock::Realtime => "realtime",
    };
    println!(
        "ddev run: {} ({label}), {} processes over iceoryx2 in {clock} (prefix {}): {} ticks, {:.1} s simulated in {:.2} s ({:.1}x real time)",
        setup.scenario.name,
        spec.topology.nodes.len(),
        spec.prefix,
        ticks,
        sim_s,
        elapsed,
        sim_s / elapsed.max(1e-9)
    );
    sim::print_summary(label, &rec.summary);
    println!(
        "  recorded    {} ticks ({} incomplete: a message of the tick missing)",
        rec.rows, rec.incomplete
    );
    // the first tick the bridge starts in its safe state until the first valid command
    let outages: Vec<_> = rec.safe_state.iter().filter(|(k, _)| *k > 0).collect();
    if !outages.is_empty() {
        let p = setup.control_period_s;
        let list: Vec<String> = outages
            .iter()
            .take(5)
            .map(|(k, n)| {
                format!(
                    "t = {:.2} s for {:.0} ms",
                    *k as f64 * p,
                    *n as f64 * p * 1e3
                )
            })
            .collect();
        println!(
            "  safe state  the bridge held zero torque {} time(s): {}{}",
            outages.len(),
            list.join(", "),
            if outages.len() > 5 { ", …" } else { "" }
        );
    }
    if let Ok(text) = std::fs::read_to_string(&spec.latency_json) {
        let stats: Vec<HopStats> = serde_json::from_str(&text)?;
        println!(
            "per-hop latency, µs (CLOCK_MONOTONIC stamps in each message's header; {} cycles):",
            stats.first().map_or(0, |h| h.n)
        );
        print!("{}", format_table(&stats));
    }
    let reports = sup.reports();
    let misses: Vec<String> = reports
        .iter()
        .map(|(n, r, _)| {
            let m = r
                .as_ref()
                .map_or("?".into(), |r| r.counters.deadline_misses.to_string());
            format!("{n} {m}")
        })
        .collect();
    let total: u64 = reports
        .iter()
        .filter_map(|(_, r, _)| r.as_ref())
        .map(|r| r.counters.deadline_misses)
        .sum();
    println!(
        "deadline misses: {total} ({}); log {}",
        misses.join(", "),
        spec.deadline_log.display()
    );
    for (name, r, restarts) in &reports {
        let Some(r) = r else { continue };
        let c = &r.counters;
        let extra: Vec<String> = r
            .extra
            .iter()
            .filter(|(_, v)| *v > 0)
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        println!(
            "  {name:<11} ticks {} · invalid inputs {} · seq gaps {} · fallbacks {} · restarts {restarts}{}{}",
            c.ticks,
            c.invalid_inputs,
            c.seq_gaps,
            c.fallbacks,
            if extra.is_empty() { "" } else { " · " },
            extra.join(" · ")
        );
    }
    for e in &sup.events {
        println!("  supervisor: {e}");
    }
    Ok(())
}
