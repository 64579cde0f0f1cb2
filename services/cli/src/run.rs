//! `ddev run`: the stack as separate OS processes over iceoryx2 in lockstep — plant, AMPC,
//! DYC, allocator and CAN bridge, each `ddev node <name>` (the same code as the `ddev-<name>`
//! binaries). Starts them downstream first, waits for each to report its ports, lets the plant
//! drive the ticks, and stops everything cleanly.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Instant;

use anyhow::Context;
use ddev_runtime::RunSpec;

use crate::{embedded, sim};

#[derive(clap::Args)]
pub struct Args {
    /// Scenario TOML; default: the embedded 72 km/h double lane change.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    #[command(flatten)]
    pub variant: sim::VariantArgs,
    /// Output folder (run spec, configs, the plant's state trace).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
}

/// The hidden `ddev node <name> --spec FILE`.
#[derive(clap::Args)]
pub struct NodeArgs {
    #[arg(value_parser = ["plant", "ampc", "dyc", "allocator", "can-bridge"])]
    pub name: String,
    #[arg(long)]
    pub spec: PathBuf,
}

pub fn node(args: &NodeArgs) -> anyhow::Result<()> {
    let spec = RunSpec::from_args()?;
    match args.name.as_str() {
        "plant" => ddev_plant_node::run(&spec),
        "ampc" => ddev_ampc_node::run(&spec),
        "dyc" => ddev_dyc_node::run(&spec),
        "allocator" => ddev_allocator_node::run(&spec),
        _ => ddev_can_bridge_node::run(&spec),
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

struct Children(Vec<(String, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        // stop whatever still runs: SIGKILL is what is left after an error
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// After every node has exited, iceoryx2 leaves one 16-byte management segment per prefix in
/// /dev/shm by design; a run's prefix is its own, so the run removes it.
fn remove_management_segment(prefix: &str) {
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for e in entries.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            if name.starts_with(prefix) && name.ends_with(".global_mgmt") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create", args.out.display()))?;
    let dir = std::fs::canonicalize(&args.out)?;
    let setup = args.variant.setup(args.scenario.as_ref())?;
    let v = &args.variant;
    let mpc_default = match v.controller {
        sim::Controller::Ampc => embedded::AMPC,
        sim::Controller::LtvMpc => embedded::LTV_MPC_40,
    };
    let spec = RunSpec {
        prefix: format!("ddev_{}_", std::process::id()),
        ticks: (setup.scenario.duration_s / setup.control_period_s).round() as u64,
        period_ms: v.period_ms,
        vehicle: v.vehicle.clone(),
        scenario: materialise(&dir, args.scenario.as_ref(), embedded::SCENARIO_DLC_72)?,
        mpc: materialise(&dir, v.mpc_config.as_ref(), mpc_default)?,
        dyc: materialise(&dir, v.dyc_config.as_ref(), embedded::DYC)?,
        allocator: materialise(&dir, v.allocator_config.as_ref(), embedded::ALLOCATOR)?,
        bridge: materialise(&dir, None, embedded::BRIDGE)?,
        dyc_enabled: v.dyc,
        plant_csv: dir.join("plant_trace.csv"),
        can_log: dir.join("can.log"),
    };
    let spec_path = dir.join("run.toml");
    std::fs::write(&spec_path, toml::to_string(&spec)?)?;
    let exe = std::env::current_exe()?;
    let mut children = Children(Vec::new());
    let wall = Instant::now();
    for name in ["can-bridge", "allocator", "dyc", "ampc", "plant"] {
        let mut child = Command::new(&exe)
            .args(["node", name, "--spec"])
            .arg(&spec_path)
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start node {name}"))?;
        let stdout = child.stdout.take().context("child stdout")?;
        let mut line = String::new();
        BufReader::new(stdout).read_line(&mut line)?;
        anyhow::ensure!(
            line.starts_with("READY"),
            "node {name} did not start (said {line:?})"
        );
        children.0.push((name.to_string(), child));
    }
    let mut failed = Vec::new();
    for (name, child) in &mut children.0 {
        let status = child.wait()?;
        if !status.success() {
            failed.push(format!("{name} ({status})"));
        }
    }
    children.0.clear();
    anyhow::ensure!(failed.is_empty(), "nodes failed: {}", failed.join(", "));
    remove_management_segment(&spec.prefix);
    let elapsed = wall.elapsed().as_secs_f64();
    let sim_s = spec.ticks as f64 * setup.control_period_s;
    println!(
        "ddev run: {} ({}), 5 processes in lockstep over iceoryx2 (prefix {}): {} ticks, {:.1} s simulated in {:.2} s ({:.1}x real time)",
        setup.scenario.name,
        v.label(),
        spec.prefix,
        spec.ticks,
        sim_s,
        elapsed,
        sim_s / elapsed.max(1e-9)
    );
    println!("  plant trace {}", spec.plant_csv.display());
    println!(
        "  CAN log     {} (candump -L; replay with canplayer on a machine with vcan)",
        spec.can_log.display()
    );
    Ok(())
}
