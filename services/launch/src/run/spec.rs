//! `ddev run`'s run spec from its flags: the topology, the embedded defaults written into the
//! output folder, the tick count, the faults; and the output folder made ready (one run at a
//! time, stale files of a previous run removed, the spec written as `run.toml`).

use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_sim::SimSetup;
use ddev_stack::{RunSpec, Topology};
use ddev_types::NodeId;
use ddev_vehicle::StateSource;
use ddev_vehicle::config::output;

use super::RunOptions;
use ddev_vehicle::config::embedded;

/// `ddev sim` takes a scenario first, `ddev run` a deploy topology: a scenario given in the
/// topology's place (it has `duration_s` and a `[path]`, which no topology has) is taken as
/// the scenario, on the embedded lockstep topology, with a line saying so. With `--scenario`
/// given too, the two cannot both be scenarios, and the error says what goes where.
pub fn scenario_in_topology_place(args: &RunOptions) -> anyhow::Result<Option<RunOptions>> {
    let Some(file) = &args.topology else {
        return Ok(None);
    };
    let Ok(text) =
        ddev_vehicle::config::bounded::read_text(file, ddev_vehicle::config::MAX_CONFIG_BYTES)
    else {
        // the topology's own loader reports a file it cannot read
        return Ok(None);
    };
    let Ok(table) = text.parse::<toml::Table>() else {
        return Ok(None);
    };
    if !(table.contains_key("duration_s") && table.contains_key("path")) {
        return Ok(None);
    }
    anyhow::ensure!(
        args.scenario.is_none(),
        "{}: a scenario, where ddev run takes a deploy topology (configs/deploy/*.toml): \
         ddev run [TOPOLOGY] --scenario SCENARIO",
        file.display()
    );
    ddev_runtime::errln!(
        "ddev run: {} is a scenario: running it on the embedded lockstep topology (as \
         `ddev run --scenario {0}`; a topology goes first: ddev run TOPOLOGY --scenario \
         SCENARIO)",
        file.display()
    );
    Ok(Some(RunOptions {
        topology: None,
        scenario: Some(file.clone()),
        ..args.clone()
    }))
}

/// The run's spec and the in-process set-up the recorder summarises with. Every flag's range
/// is checked here, before anything starts.
pub fn build(args: &RunOptions, dir: &Path, prefix: &str) -> anyhow::Result<(RunSpec, SimSetup)> {
    let mut topology: Topology =
        embedded::load_or(args.topology.as_ref(), embedded::DEPLOY_LOCKSTEP)?;
    ddev_stack::spec::check_period_ms("--period-ms", args.variant.period_ms)?;
    if let Err(cause) = topology.check_period(args.variant.period_ms) {
        let file = args
            .topology
            .clone()
            .unwrap_or_else(|| PathBuf::from(embedded::DEPLOY_LOCKSTEP.0));
        return Err(ddev_vehicle::config::ConfigError::Invalid { file, cause }.into());
    }
    let mut setup = args.variant.setup(args.scenario.as_ref())?;
    // a plant FMU is opened once here: a bad one stops the run before any process starts
    drop(ddev_variant::plant_fmu(&setup.scenario)?);
    place_nodes(&mut topology, &mut setup, args, dir);
    if let Some(events) = args.events {
        topology.events = events;
    }
    let duration_s = args.duration.unwrap_or(setup.scenario.duration_s);
    let ticks = run_ticks(duration_s, setup.control_period_s, args.duration.is_some())?;
    let v = &args.variant;
    let mut spec = RunSpec {
        prefix: prefix.to_string(),
        ticks: Some(ticks),
        period_ms: v.period_ms,
        topology,
        vehicle: v.vehicle.clone(),
        scenario: scenario_file(dir, args)?,
        mpc: materialise(dir, v.mpc_config.as_ref(), v.controller.default_config())?,
        dyc: materialise(dir, v.dyc_config.as_ref(), embedded::DYC)?,
        allocator: materialise(dir, v.allocator_config.as_ref(), embedded::ALLOCATOR)?,
        bridge: materialise(dir, None, embedded::BRIDGE)?,
        estimator: Some(materialise(
            dir,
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
        iceoryx2_root: None,
        crash: args.inject_crash.clone(),
        delay: args.inject_delay.clone(),
        solver_fault_every: 0,
        plant_checkpoint: Some(dir.join("plant_checkpoint.txt")),
        ampc_garbage_ticks: None,
        recording: None,
    };
    ddev_variant::fault::apply_to_spec(&v.faults, &mut spec, setup.control_period_s);
    ddev_vehicle::config::Validate::validate(&spec)
        .map_err(|e| anyhow::anyhow!("the run spec: {e}"))?;
    Ok((spec, setup))
}

/// The nodes the state source and the sensor link call for: the estimator on estimated
/// state, the GNSS ingest with the sensors on the bus (its serial line a pseudo-terminal in
/// the run's folder when the topology names no absolute path), each before the plant.
fn place_nodes(topology: &mut Topology, setup: &mut SimSetup, args: &RunOptions, dir: &Path) {
    // `--state estimator` or the topology's state_source: the estimator node joins
    if setup.state_source == StateSource::Estimator
        || topology.state_source == StateSource::Estimator
    {
        setup.state_source = StateSource::Estimator;
        topology.state_source = StateSource::Estimator;
        if !topology.nodes.contains(&NodeId::Estimator) {
            let at = topology.nodes.len().saturating_sub(1); // before the plant
            topology.nodes.insert(at, NodeId::Estimator);
        }
    }
    // `--sensors` or the topology's [can] sensors: both sides of the run see the same link
    if let Some(link) = args.variant.sensors {
        topology.can.sensors = link;
    }
    setup.sensor_link = topology.can.sensors;
    // the sensors on the vehicle's lines: the GNSS ingest reads the emulator's serial line
    // (a pseudo-terminal linked in the run's folder when the topology names no absolute path)
    topology.nodes.retain(|n| *n != NodeId::Gnss);
    if topology.sensors_over_bus() {
        let at = topology.nodes.len().saturating_sub(1); // before the plant
        topology.nodes.insert(at, NodeId::Gnss);
        if Path::new(&topology.gnss.device).is_relative() {
            topology.gnss.device = dir.join(&topology.gnss.device).display().to_string();
        }
    }
}

/// The output folder made ready for the run: an empty deadline log, no stale latency or
/// cycle files, iceoryx2's CLI config with the run's prefix, and the spec as `run.toml`
/// (returned), which every node reads.
pub fn prepare_out_dir(spec: &mut RunSpec, dir: &Path) -> anyhow::Result<PathBuf> {
    output::write(&spec.deadline_log, "")
        .with_context(|| format!("{}: cannot write", spec.deadline_log.display()))?;
    // this process is the supervisor (and its recorder the producer of the derived topics)
    spec.trust_publishers(std::process::id() as i32);
    std::fs::create_dir_all(&spec.cycles_dir)
        .with_context(|| format!("{}: cannot create", spec.cycles_dir.display()))?;
    let _ = std::fs::remove_file(&spec.latency_json);
    for name in NodeId::PROCESSES {
        let _ = std::fs::remove_file(dir.join(format!("{name}.log")));
        let _ = std::fs::remove_file(spec.cycles_dir.join(format!("{name}.csv")));
    }
    // iceoryx2's own CLI reads ./config/iceoryx2.toml: with the run's prefix in it,
    // `cd <out> && iox2 service list` shows this run's topics
    std::fs::create_dir_all(dir.join("config"))
        .with_context(|| format!("{}: cannot create", dir.join("config").display()))?;
    let root = spec
        .iceoryx2_root
        .as_ref()
        .map(|r| format!("root-path = \"{}/\"\n", r.display()))
        .unwrap_or_default();
    let iox2_config = dir.join("config/iceoryx2.toml");
    output::write(
        &iox2_config,
        format!("[global]\nprefix = \"{}\"\n{root}", spec.prefix),
    )
    .with_context(|| format!("{}: cannot write", iox2_config.display()))?;
    let spec_path = dir.join("run.toml");
    output::write(&spec_path, toml::to_string(&spec)?)
        .with_context(|| format!("{}: cannot write", spec_path.display()))?;
    Ok(spec_path)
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
    output::write(&target, default.1)
        .with_context(|| format!("{}: cannot write", target.display()))?;
    Ok(target)
}

/// The scenario file the plant reads: the given (or embedded) one, with the `--fault`
/// actuator faults appended as `[[faults]]` tables when there are any.
fn scenario_file(dir: &Path, args: &RunOptions) -> anyhow::Result<PathBuf> {
    let given = materialise(dir, args.scenario.as_ref(), embedded::SCENARIO_DLC_72)?;
    let faults = ddev_variant::fault::scenario_tables(&args.variant.faults);
    if faults.is_empty() {
        return Ok(given);
    }
    let mut text =
        ddev_vehicle::config::bounded::read_text(&given, ddev_vehicle::config::MAX_CONFIG_BYTES)?;
    text.push_str(
        "
# --fault
",
    );
    text.extend(faults);
    let target = dir.join("scenario_with_faults.toml");
    output::write(&target, text).with_context(|| format!("{}: cannot write", target.display()))?;
    Ok(target)
}

/// The run's prefix: `--prefix` (checked: it becomes part of file names) or `ddev_<pid>_`.
pub fn run_prefix(args: &RunOptions) -> anyhow::Result<String> {
    match &args.prefix {
        Some(p) => {
            ddev_stack::spec::check_prefix("--prefix", p)?;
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
    use std::os::unix::fs::OpenOptionsExt;
    let path = dir.join(".lock");
    let named = |e: std::io::Error| anyhow::anyhow!("{}: {e}", path.display());
    let mut f = std::fs::File::options()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOFOLLOW)
        .open(&path)
        .map_err(named)?;
    if !f.metadata().map_err(named)?.is_file() {
        anyhow::bail!(
            "{}: not a regular file; remove it (ddev run keeps its lock there)",
            path.display()
        );
    }
    // SAFETY: flock(2) on a file descriptor we own.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let mut holder = String::new();
        let _ = Read::by_ref(&mut f).take(32).read_to_string(&mut holder);
        anyhow::bail!(
            "--out {}: another run is using this folder (pid {}); choose another --out",
            dir.display(),
            holder.trim()
        );
    }
    f.set_len(0).map_err(named)?;
    f.rewind().map_err(named)?;
    write!(f, "{}", std::process::id()).map_err(named)?;
    Ok(f)
}
