//! `ddev replay FILE.mcap --node NODE`: one node of the stack against a recorded drive. The
//! node is started on its own prefix with the recording's run spec and configs (extracted
//! from the file; `--config mpc=FILE` swaps one, e.g. a new tuning), the recorded messages
//! of its inputs are published tick by tick, and what it publishes is compared with what the
//! recorded run's node published: identical (every field but the trace's clock stamps) or
//! by how much it differs.
//!
//! Lockstep recordings replay in lockstep (tick k's inputs, then wait for the node's
//! tick k): deterministic, as fast as the node runs. Realtime recordings replay at their
//! recorded pace (`--rate` scales it).

mod recording;
pub use recording::Recording;
mod topics;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use ddev_runtime::{Clock, LOCKSTEP_TIMEOUT};
use ddev_stack::RunSpec;
use ddev_types::NodeId;

use topics::{Comparison, Input, Output};

/// How long a realtime replay waits for the node's output of a tick.
const REALTIME_OUTPUT_WAIT: Duration = Duration::from_secs(1);

/// The nodes a replay can drive (each reads and writes per-tick topics).
pub const REPLAYABLE: [NodeId; 4] = [
    NodeId::Ampc,
    NodeId::Dyc,
    NodeId::Allocator,
    NodeId::Estimator,
];

#[derive(Clone, Debug)]
pub struct ReplayOptions {
    /// The recording (`ddev run` writes `<out>/<scenario>_<variant>.mcap`).
    pub file: PathBuf,
    /// The node to drive with the recorded inputs (one of [`REPLAYABLE`]).
    pub node: NodeId,
    /// Use this config instead of the recorded one: `mpc=configs/controllers/ampc.toml`
    /// (scenario, vehicle, mpc, dyc, allocator, bridge, estimator); repeatable.
    pub configs: Vec<String>,
    /// Realtime recordings: replay this many times faster than recorded (0.1..=100).
    pub rate: f64,
    /// Folder for the node's spec, logs and the extracted configs.
    pub out: PathBuf,
}

pub fn run(args: &ReplayOptions) -> anyhow::Result<()> {
    anyhow::ensure!(
        (0.1..=100.0).contains(&args.rate),
        "--rate {}: allowed 0.1..=100",
        args.rate
    );
    ddev_runtime::signals::install();
    let rec = Recording::read(&args.file)?;
    // SAFETY: umask(2) has no preconditions; what the replay writes is private as a run's is.
    unsafe { libc::umask(0o027) };
    let dir = crate::run::out_dir::prepare(&args.out, 0o027)?;
    let _lock = crate::run::lock_out_dir(&dir)?;
    // the replay's iceoryx2 files: a folder of its own, removed when it ends
    let folder = ddev_runtime::ports::root::RunFolder::new()?;
    let spec = node_spec(&rec, args, &dir, folder.path())?;
    replay(&rec, &spec, args, &dir)
}

/// The recorded spec, made into a one-node run under a prefix of its own: the node's inputs
/// come from this process (`publisher_check = "any"`, a test rig's), its outputs go to it.
fn node_spec(
    rec: &Recording,
    args: &ReplayOptions,
    dir: &Path,
    iceoryx2_root: &Path,
) -> anyhow::Result<RunSpec> {
    let mut spec = rec.spec.clone();
    // the estimator's inputs (the sensor topics) are in a recording only if it ran
    anyhow::ensure!(
        args.node != NodeId::Estimator || spec.estimating(),
        "{}: a run on the plant's state, without the estimator or its sensor topics: \
         replay --node estimator takes a recording of `ddev run --state estimator`",
        args.file.display()
    );
    spec.prefix = format!("ddev_replay_{}_", std::process::id());
    spec.topology.external = NodeId::PROCESSES
        .into_iter()
        .filter(|n| *n != args.node)
        .filter(|n| *n != NodeId::Estimator || spec.estimating())
        .filter(|n| *n != NodeId::Gnss || spec.sensors_over_bus())
        .collect();
    spec.topology.nodes = vec![args.node];
    spec.ticks = Some(rec.ticks);
    spec.recorder = true;
    spec.publisher_check = ddev_runtime::identity::PublisherCheck::Any;
    spec.iceoryx2_root = Some(iceoryx2_root.to_path_buf());
    spec.crash = None;
    spec.delay = None;
    spec.solver_fault_every = 0;
    spec.ampc_garbage_ticks = None;
    spec.plant_checkpoint = None;
    spec.deadline_log = dir.join("deadline_misses.jsonl");
    spec.latency_json = dir.join("latency.json");
    spec.cycles_dir = dir.join("cycles");
    spec.plant_csv = dir.join("plant_trace.csv");
    spec.can_log = dir.join("can.log");
    rec.extract_configs(&mut spec, &dir.join("configs"))?;
    for c in &args.configs {
        recording::override_config(&mut spec, c)?;
    }
    std::fs::write(&spec.deadline_log, "")?;
    std::fs::create_dir_all(&spec.cycles_dir)?;
    Ok(spec)
}

fn replay(rec: &Recording, spec: &RunSpec, args: &ReplayOptions, dir: &Path) -> anyhow::Result<()> {
    let node_id = args.node;
    let iox = spec.node("replay")?;
    let trigger = trigger(args.node, spec);
    let inputs = topics::inputs(&iox, spec, node_id, trigger)?;
    let mut outputs = topics::outputs(&iox, node_id)?;
    let spec_path = dir.join("run.toml");
    std::fs::write(&spec_path, toml::to_string(spec)?)?;
    let log = std::fs::File::create(dir.join(format!("{}.log", args.node)))?;
    let mut child = std::process::Command::new(std::env::current_exe()?)
        .args(["node", args.node.name(), "--spec"])
        .arg(&spec_path)
        .stdout(std::process::Stdio::piped())
        .stderr(log.try_clone()?)
        .spawn()
        .context("start the node")?;
    let lockstep = spec.topology.clock == Clock::Lockstep;
    let r = ready(&mut child, log)
        .and_then(|()| drive(rec, &inputs, trigger, &mut outputs, lockstep, args.rate));
    let status = match &r {
        Ok(_) => child.wait()?,
        Err(_) => {
            let _ = child.kill();
            child.wait()?
        }
    };
    let log_path = dir.join(format!("{}.log", args.node));
    let driven = r.map_err(|e| match last_error_line(&log_path) {
        Some(line) => anyhow::anyhow!("{e}: {line} (log {})", log_path.display()),
        None => anyhow::anyhow!("{e} (log {})", log_path.display()),
    })?;
    anyhow::ensure!(
        status.success(),
        "{} exited with {status} (log {}/{}.log)",
        args.node,
        dir.display(),
        args.node
    );
    print_report(rec, spec, args, &driven, &outputs);
    Ok(())
}

/// The topic whose sample starts the node's tick: published last of a tick's inputs (the
/// node reads its other inputs of the tick when it comes, as with the plant's sensors).
fn trigger(node: NodeId, spec: &RunSpec) -> ddev_types::TopicInfo {
    use ddev_runtime::Stage;
    match node {
        NodeId::Ampc => ddev_ampc_node::AmpcStage::trigger(spec).info(),
        NodeId::Dyc => ddev_dyc_node::DycStage::trigger(spec).info(),
        NodeId::Allocator => ddev_allocator_node::AllocatorStage::trigger(spec).info(),
        _ => ddev_estimator_node::EstimatorStage::trigger(spec).info(),
    }
}

/// Until the node says READY (its subscriptions and listeners exist: a tick published before
/// would wake nobody); its stdout goes on into its log.
fn ready(child: &mut std::process::Child, mut log: std::fs::File) -> anyhow::Result<()> {
    use std::io::{BufRead, Write};
    let stdout = child.stdout.take().context("the node's stdout")?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if line.starts_with("READY") {
                let _ = tx.send(());
            }
            let _ = writeln!(log, "{line}");
        }
    });
    rx.recv_timeout(LOCKSTEP_TIMEOUT).map_err(|e| match e {
        std::sync::mpsc::RecvTimeoutError::Timeout => {
            anyhow::anyhow!("the node did not start within {LOCKSTEP_TIMEOUT:?}")
        }
        // its stdout closed before READY: it exited
        std::sync::mpsc::RecvTimeoutError::Disconnected => {
            anyhow::anyhow!("the node exited before it was ready")
        }
    })
}

/// The node's last line that says `error` (its cause when it exited), else its last line;
/// None for an empty or unreadable log. Read within a bound: a node that ran long wrote more
/// than its start-up.
fn last_error_line(log: &Path) -> Option<String> {
    let bytes = ddev_vehicle::config::bounded::read(log, 4 << 20).ok()?;
    let text = String::from_utf8_lossy(&bytes);
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let found = lines
        .iter()
        .rev()
        .find(|l| l.to_lowercase().contains("error"))
        .or(lines.last())?;
    Some(found.to_string())
}

/// What [`drive`] did.
#[derive(Clone, Copy)]
struct Driven {
    ticks: u64,
    /// Recorded messages refused by validation (never published).
    invalid: u64,
    /// Realtime ticks the recorded node did not act on (its trigger withheld, as it was).
    skipped: u64,
}

/// Publish each tick's recorded inputs and take the node's outputs of that tick.
///
/// A realtime node that fell behind acts on its newest trigger and skips the ones before
/// (a seq gap), and a node whose side input came late skips its tick: the recording then
/// has none of its outputs of that tick. Its state (the speed controller's integral, the
/// MPC's warm start) did not step then, so the replay withholds that tick's trigger too:
/// otherwise every later tick would differ.
fn drive(
    rec: &Recording,
    inputs: &[Box<dyn Input>],
    trigger: ddev_types::TopicInfo,
    outputs: &mut [Box<dyn Output>],
    lockstep: bool,
    rate: f64,
) -> anyhow::Result<Driven> {
    for i in inputs {
        i.wait_for_node()?;
    }
    let start = Instant::now();
    let (mut invalid, mut skipped) = (0, 0);
    // realtime: the node's output of a tick is waited for up to a second before the next
    // tick's inputs go out, so a node stalled on a loaded machine is not handed two triggers
    // at once (it would act on the newer only, and its state step once less than recorded)
    let timeout = match lockstep {
        true => LOCKSTEP_TIMEOUT,
        false => REALTIME_OUTPUT_WAIT,
    };
    for k in 0..rec.ticks {
        anyhow::ensure!(
            !ddev_runtime::signals::termination_requested(),
            "interrupted at tick {k}"
        );
        if !lockstep {
            let due = Duration::from_secs_f64(rec.time_of(k) / rate);
            std::thread::sleep(due.saturating_sub(start.elapsed()));
        }
        let acted = lockstep
            || outputs
                .iter()
                .any(|o| !rec.messages(o.topic(), k).is_empty());
        for i in inputs.iter().filter(|i| !i.after_output()) {
            if acted || i.topic().name != trigger.name {
                invalid += i.publish(rec.messages(i.topic(), k))?;
            }
        }
        if acted {
            for o in outputs.iter_mut() {
                let recorded = rec.messages(o.topic(), k).first().copied();
                o.take(k, recorded, timeout)?;
            }
        } else {
            skipped += 1;
        }
        for i in inputs.iter().filter(|i| i.after_output()) {
            invalid += i.publish(rec.messages(i.topic(), k))?;
        }
    }
    Ok(Driven {
        ticks: rec.ticks,
        invalid,
        skipped,
    })
}

fn print_report(
    rec: &Recording,
    spec: &RunSpec,
    args: &ReplayOptions,
    driven: &Driven,
    outputs: &[Box<dyn Output>],
) {
    let Driven {
        ticks,
        invalid,
        skipped,
    } = *driven;
    ddev_runtime::outln!(
        "ddev replay: {} → {} ({}, prefix {}): {ticks} ticks of {} s",
        args.file.display(),
        args.node,
        format!("{:?}", spec.topology.clock).to_lowercase(),
        spec.prefix,
        rec.spec.period_s()
    );
    ddev_runtime::outln!("  recording   {}", rec.read);
    if invalid > 0 {
        ddev_runtime::outln!(
            "  refused     {invalid} recorded message(s) failed validation, not published"
        );
    }
    if skipped > 0 {
        ddev_runtime::outln!(
            "  skipped     {skipped} tick(s) the recorded {} did not act on (it fell behind, or an \
             input was late or missing): not triggered, as then",
            args.node
        );
    }
    for o in outputs {
        let c: &Comparison = o.comparison();
        ddev_runtime::outln!(
            "  {:<32} {} compared: {} identical, {} differ{}{}",
            o.topic().name,
            c.compared,
            c.identical,
            c.compared - c.identical,
            match &c.largest {
                Some((field, d, k)) => format!(" (largest |Δ| {d:.3e} in {field} at tick {k})"),
                None => String::new(),
            },
            match c.missing {
                0 => String::new(),
                n => format!("; {n} tick(s) without the node's message"),
            }
        );
    }
    ddev_runtime::outln!("  node log    {}/{}.log", args.out.display(), args.node);
}

#[cfg(test)]
mod tests {
    use super::last_error_line;

    #[test]
    fn the_last_error_line_is_the_cause_and_else_the_last_line() {
        let dir = std::env::temp_dir().join(format!("ddev-replay-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("estimator.log");
        std::fs::write(&log, "starting\nerror: run.toml: bad\nbye\n\n").unwrap();
        assert_eq!(
            last_error_line(&log).as_deref(),
            Some("error: run.toml: bad")
        );
        std::fs::write(&log, "starting\n  stopped  \n").unwrap();
        assert_eq!(last_error_line(&log).as_deref(), Some("stopped"));
        std::fs::write(&log, "").unwrap();
        assert_eq!(last_error_line(&log), None);
        assert_eq!(last_error_line(&dir.join("missing.log")), None);
        std::fs::remove_dir_all(&dir).ok();
    }
}
