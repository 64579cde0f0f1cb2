//! `ddev run`: the stack as separate OS processes over iceoryx2 in lockstep — plant, AMPC,
//! DYC, allocator and CAN bridge, each `ddev node <name>` (the same code as the `ddev-<name>`
//! binaries). Starts them downstream first, waits for each to report its ports, lets the plant
//! drive the ticks, and stops everything cleanly.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Instant;

use anyhow::Context;
use ddev_runtime::{LOCKSTEP_TIMEOUT, Pub, RunSpec, Sub, create_node};
use ddev_types::{
    CHASSIS_DEMAND, ChassisDemand, Header, RECORDED, STEERING_CMD, SteeringCmd, VEHICLE_STATE,
    VehicleState, WHEEL_TORQUE_CMD, WheelTorqueCmd,
};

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

/// `ddev run`'s own iceoryx2 node: subscribes to the control topics and records every tick
/// as `ddev sim` does (the same CSV and summary).
struct Recorder {
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    state: Sub<VehicleState>,
    steering: Sub<SteeringCmd>,
    demand: Sub<ChassisDemand>,
    torque: Sub<WheelTorqueCmd>,
    ack: Pub<Header>,
}

impl Recorder {
    fn open(prefix: &str) -> anyhow::Result<Self> {
        let node = create_node("recorder", prefix)?;
        const N: usize = 64;
        Ok(Self {
            state: Sub::open_buffered(&node, &VEHICLE_STATE, N)?,
            steering: Sub::open_buffered(&node, &STEERING_CMD, N)?,
            demand: Sub::open_buffered(&node, &CHASSIS_DEMAND, N)?,
            torque: Sub::open_buffered(&node, &WHEEL_TORQUE_CMD, N)?,
            ack: Pub::open(&node, &RECORDED)?,
            _node: node,
        })
    }

    fn record(
        &self,
        spec: &RunSpec,
        setup: &ddev_sim::SimSetup,
        csv_path: &Path,
    ) -> anyhow::Result<ddev_sim::Summary> {
        let path = setup.scenario.build_path();
        let mut summary = ddev_sim::SummaryBuilder::new(setup.control_period_s);
        let mut w = csv::Writer::from_path(csv_path)
            .with_context(|| format!("{}: cannot create", csv_path.display()))?;
        w.write_record(sim::CSV_HEADER)?;
        self.ack.wait_for_subscribers(1, LOCKSTEP_TIMEOUT)?;
        for k in 0..spec.ticks {
            let s = self
                .state
                .wait_for(LOCKSTEP_TIMEOUT, |m| m.header.seq == k)?;
            let c = self
                .steering
                .wait_for(LOCKSTEP_TIMEOUT, |m| m.header.seq == k)?;
            let d = self
                .demand
                .wait_for(LOCKSTEP_TIMEOUT, |m| m.header.seq == k)?;
            let t = self
                .torque
                .wait_for(LOCKSTEP_TIMEOUT, |m| m.header.seq == k)?;
            let ampc = ddev_ampc_node::convert::from_wire(&c);
            let nearest = path.at(ampc.s_m);
            let (target, _) = setup.scenario.speed.target_and_accel(
                s.distance_m,
                s.time_s,
                s.vx_mps,
                setup.control_period_s,
            );
            let row = ddev_sim::SimRow {
                tick: k,
                plant: ddev_plant::PlantOutputs {
                    t_s: s.time_s,
                    x_m: s.x_m,
                    y_m: s.y_m,
                    yaw_rad: s.yaw_rad,
                    vx_mps: s.vx_mps,
                    vy_mps: s.vy_mps,
                    yaw_rate_radps: s.yaw_rate_radps,
                    beta_rad: s.beta_rad,
                    beta_rate_radps: s.beta_rate_radps,
                    ax_mps2: s.ax_mps2,
                    ay_mps2: s.ay_mps2,
                    delta_rad: s.delta_rad,
                    distance_m: s.distance_m,
                    wheel_speed_radps: s.wheel_speed_radps,
                    wheel_load_n: s.wheel_load_n,
                    ..Default::default()
                },
                ampc,
                dyc: ddev_dyc_node::convert::from_wire(&d),
                torque_nm: t.torque_nm,
                allocation: ddev_allocator::AllocationStatus::Exact,
                target_speed_mps: target,
                x_ref_m: nearest.x,
                y_ref_m: nearest.y,
            };
            summary.add(&row);
            w.write_record(sim::csv_record(&row))?;
            self.ack.send(Header::new(k, s.header.sim_time_ns))?;
        }
        w.flush()?;
        Ok(summary.finish())
    }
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
        recorder: true,
    };
    let spec_path = dir.join("run.toml");
    std::fs::write(&spec_path, toml::to_string(&spec)?)?;
    let exe = std::env::current_exe()?;
    let mut children = Children(Vec::new());
    let wall = Instant::now();
    let label = v.label();
    let csv_path = dir.join(format!("{}_{label}.csv", setup.scenario.name));
    let mut recorder = None;
    for name in ["can-bridge", "allocator", "dyc", "ampc", "plant"] {
        if name == "plant" {
            // the recorder's subscriptions exist before the plant starts the first tick, and
            // it reads beside the loop (iceoryx2 ports stay in the thread that made them)
            let (spec2, setup2, csv2) = (spec.clone(), setup.clone(), csv_path.clone());
            let (ready_tx, ready_rx) = std::sync::mpsc::channel();
            recorder = Some(std::thread::spawn(
                move || -> anyhow::Result<ddev_sim::Summary> {
                    let r = Recorder::open(&spec2.prefix);
                    let _ = ready_tx.send(r.is_ok());
                    r?.record(&spec2, &setup2, &csv2)
                },
            ));
            anyhow::ensure!(
                ready_rx.recv().unwrap_or(false),
                "the recorder could not subscribe"
            );
        }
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
    let summary = recorder
        .context("recorder")?
        .join()
        .map_err(|_| anyhow::anyhow!("the recorder panicked"))??;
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
    sim::print_summary(&label, &summary);
    println!("  csv         {}", csv_path.display());
    println!("  plant trace {}", spec.plant_csv.display());
    println!(
        "  CAN log     {} (candump -L; replay with canplayer on a machine with vcan)",
        spec.can_log.display()
    );
    Ok(())
}
