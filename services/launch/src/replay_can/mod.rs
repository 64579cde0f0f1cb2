//! `ddev replay-can FILE.log`: a recorded drive's bus traffic into the vehicle computer's
//! stack, open loop, like can-utils' canplayer: each tick, the frames the bridge received
//! (the inverters' and the steering ECU's feedback, the IMU's and the steering-angle
//! sensor's frames) go through the sensor gateway, the estimator, AMPC, DYC, the allocator
//! and the bridge, at the log's pace (`--rate`, `--fast`). Written beside each other in a
//! CSV: the estimate, the commands the stack would have sent and the log's own.
//!
//! The GNSS is not on the bus: `--recording RUN.mcap` (the run's or the car's recording)
//! gives its fixes, and the run's configs with them; without it the embedded configs apply
//! and the position stays invalid (AMPC holds δ).

mod computer;
mod ticks;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use ddev_can::{CommandKind, Frame, Layout, VehicleCodec};
use ddev_sim::SimSetup;
use ddev_stack::RunSpec;
use ddev_types::{GNSS, GnssFix};
use ddev_vehicle::config::load_toml;
use ddev_vehicle::sensors::GnssReading;
use ddev_vehicle::{SensorLink, StateSource};

use crate::replay::Recording;
use computer::VehicleComputer;
use ticks::{LogTick, LogTicks};

#[derive(Clone, Debug)]
pub struct ReplayCanOptions {
    /// The bus log (candump -L; `ddev run`'s can.log, or `candump -L -x can0` in a car).
    pub file: PathBuf,
    /// The drive's MCAP recording: its configs and its GNSS fixes.
    pub recording: Option<PathBuf>,
    /// Without --recording: the scenario (its road is the path to follow).
    pub scenario: Option<PathBuf>,
    /// Without --recording: add the direct yaw moment control.
    pub dyc: bool,
    /// Replay this many times faster than recorded (0.01..=1000).
    pub rate: f64,
    /// As fast as the stack computes (no pacing).
    pub fast: bool,
    /// Output folder (the CSV).
    pub out: PathBuf,
}

/// The CSV's header.
const HEADER: &str = "tick,t_s,est_vx_mps,est_beta_rad,est_yaw_rate_radps,est_x_m,est_y_m,est_yaw_rad,est_valid,\
torque_fl_nm,torque_fr_nm,torque_rl_nm,torque_rr_nm,delta_rad,\
log_torque_fl_nm,log_torque_fr_nm,log_torque_rl_nm,log_torque_rr_nm,log_delta_rad,frames_equal";

pub fn run(args: &ReplayCanOptions) -> anyhow::Result<()> {
    anyhow::ensure!(
        (0.01..=1000.0).contains(&args.rate),
        "--rate {}: allowed 0.01..=1000",
        args.rate
    );
    std::fs::create_dir_all(&args.out).with_context(|| args.out.display().to_string())?;
    let recording = args
        .recording
        .as_ref()
        .map(|p| Recording::read(p))
        .transpose()?;
    let setup = setup_for(args, recording.as_ref())?;
    let file = ddev_vehicle::config::bounded::open(&args.file)?;
    let codec = VehicleCodec::ddev()?;
    let imu = Layout::parse(ddev_can::DDEV_DBC)?.message("Imu")?.id;
    let mut log = LogTicks::new(std::io::BufReader::new(file), codec.clone(), imu);
    let mut stack = VehicleComputer::new(&setup)?;
    let csv_path = args.out.join("replay_can.csv");
    let mut csv = std::io::BufWriter::new(
        std::fs::File::create(&csv_path).with_context(|| csv_path.display().to_string())?,
    );
    writeln!(csv, "{HEADER}")?;
    let mut sum = Summary::default();
    let started = Instant::now();
    let mut first_ns = None;
    while let Some(tick) = log.next_tick()? {
        let k = sum.ticks;
        let t_ns = tick.t_ns - *first_ns.get_or_insert(tick.t_ns);
        if !args.fast {
            let due = Duration::from_nanos((t_ns as f64 / args.rate) as u64);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                std::thread::sleep(wait);
            }
        }
        let gnss = recording.as_ref().and_then(|r| gnss_of(r, k));
        let step = stack.step(&tick.received, t_ns, gnss);
        sum.add(&tick, &step.frames);
        let ours = commands(&codec, &step.frames);
        let theirs = commands(&codec, &tick.sent);
        sum.track(&ours, &theirs);
        writeln!(
            csv,
            "{}",
            csv_line(k, t_ns, &step, &tick.sent, &ours, &theirs)
        )?;
        if (k + 1).is_multiple_of(6000) {
            ddev_runtime::errln!(
                "ddev replay-can: tick {} ({:.0} s of the log)",
                k + 1,
                t_ns as f64 * 1e-9
            );
        }
    }
    csv.flush()?;
    if sum.ticks == 0 {
        drop(csv);
        let _ = std::fs::remove_file(&csv_path);
        anyhow::bail!(
            "{}: no sensor frames (not one IMU frame, id {imu:#x}, in {} line(s)): nothing to \
             replay. A log with the sensors' frames comes from a run with the sensors on the bus: \
             `ddev run configs/deploy/hil.toml` or `ddev run --state estimator`",
            args.file.display(),
            log.lines_read()
        );
    }
    sum.print(&args.file, stack.gateway(), &csv_path);
    Ok(())
}

/// The vehicle computer's set-up: the recording's (its configs extracted into the output
/// folder), or the defaults on estimated state.
fn setup_for(args: &ReplayCanOptions, recording: Option<&Recording>) -> anyhow::Result<SimSetup> {
    let setup = match recording {
        Some(r) => {
            let mut spec = r.spec.clone();
            r.extract_configs(&mut spec, &args.out.join("configs"))?;
            setup_of(&spec)?
        }
        None => {
            let variant = ddev_variant::Variant {
                dyc: args.dyc,
                state: ddev_vehicle::StateSource::Estimator,
                ..Default::default()
            };
            variant.setup(args.scenario.as_ref())?
        }
    };
    if recording.is_none() {
        ddev_runtime::errln!(
            "ddev replay-can: no --recording: no GNSS fixes (position invalid: AMPC holds δ)"
        );
    }
    Ok(setup)
}

/// The run spec's configs as an in-process set-up on estimated state, over the bus.
fn setup_of(spec: &RunSpec) -> anyhow::Result<SimSetup> {
    let estimator = spec
        .estimator
        .as_ref()
        .context("the recording's spec names no estimator config")?;
    Ok(SimSetup {
        params: spec.vehicle_params()?,
        scenario: load_toml(&spec.scenario)?,
        mpc: load_toml(&spec.mpc)?,
        dyc: load_toml(&spec.dyc)?,
        allocator: load_toml(&spec.allocator)?,
        bridge: load_toml(&spec.bridge)?,
        dyc_enabled: spec.dyc_enabled,
        control_period_s: spec.period_s(),
        solver_fault_every: 0,
        state_source: StateSource::Estimator,
        sensor_link: SensorLink::Bus,
        estimator: load_toml(estimator)?,
        mismatch: ddev_sim::Mismatch::default(),
    })
}

/// The recording's GNSS fix delivered at tick `k`, if one was.
fn gnss_of(r: &Recording, k: u64) -> Option<GnssReading> {
    let m = r.messages(&GNSS, k);
    let g: GnssFix = serde_json::from_slice(m.first()?).ok()?;
    Some(GnssReading {
        measured_s: g.measured_s,
        x_m: g.x_m,
        y_m: g.y_m,
        heading_rad: g.heading_rad,
        speed_mps: g.speed_mps,
    })
}

/// One row of `replay_can.csv`: tick, time, the estimate, its validity, our commands and the
/// log's, and whether our frames equal the log's.
fn csv_line(
    k: u64,
    t_ns: u64,
    step: &computer::Step,
    sent: &[Frame],
    ours: &[Option<f64>; 5],
    theirs: &[Option<f64>; 5],
) -> String {
    let e = &step.estimate;
    let row = [
        e.vx_mps,
        e.beta_rad,
        e.yaw_rate_radps,
        e.x_m,
        e.y_m,
        e.yaw_rad,
    ];
    let mut line = format!("{k},{:.3}", t_ns as f64 * 1e-9);
    for v in row {
        line.push_str(&format!(",{v}"));
    }
    line.push_str(&format!(",{:04b}", e.validity.0));
    for v in ours.iter().chain(theirs) {
        line.push_str(&v.map_or(",".to_string(), |v| format!(",{v}")));
    }
    line.push_str(&format!(",{}", u8::from(step.frames[..] == sent[..])));
    line
}

/// The four torques and the steering angle the command frames carry (None: not there).
fn commands(codec: &VehicleCodec, frames: &[Frame]) -> [Option<f64>; 5] {
    let mut out = [None; 5];
    for f in frames {
        match codec.decode_cmd(f) {
            Some((CommandKind::Torque(i), v, _)) => out[i] = Some(v),
            Some((CommandKind::Steering, v, _)) => out[4] = Some(v),
            None => {}
        }
    }
    out
}

/// What the replay found, for its closing lines.
#[derive(Default)]
struct Summary {
    ticks: u64,
    received: u64,
    sent: u64,
    dropped: u64,
    equal: u64,
    max_dt_nm: f64,
    max_ddelta_rad: f64,
    compared: u64,
}

impl Summary {
    fn add(&mut self, tick: &LogTick, ours: &[Frame]) {
        self.ticks += 1;
        self.received += tick.received.len() as u64;
        self.sent += tick.sent.len() as u64;
        self.dropped += tick.dropped;
        self.equal += u64::from(ours[..] == tick.sent[..]);
    }

    fn track(&mut self, ours: &[Option<f64>; 5], theirs: &[Option<f64>; 5]) {
        if theirs.iter().all(Option::is_some) {
            self.compared += 1;
        }
        for (i, (a, b)) in ours.iter().zip(theirs).enumerate() {
            if let (Some(a), Some(b)) = (a, b) {
                let d = (a - b).abs();
                match i {
                    4 => self.max_ddelta_rad = self.max_ddelta_rad.max(d),
                    _ => self.max_dt_nm = self.max_dt_nm.max(d),
                }
            }
        }
    }

    fn print(&self, file: &Path, gateway: &ddev_can::SensorGateway, csv: &Path) {
        ddev_runtime::outln!(
            "ddev replay-can: {}: {} ticks ({} frames received, {} sent by the recorded stack{})",
            file.display(),
            self.ticks,
            self.received,
            self.sent,
            match self.dropped {
                0 => String::new(),
                n => format!(", {n} beyond {} a tick not used", ticks::MAX_TICK_FRAMES),
            }
        );
        ddev_runtime::outln!(
            "  commands    {} of {} ticks: the log's frames byte for byte; over the {} ticks with all five: max |ΔT| {:.1} N m, max |Δδ| {:.4} rad",
            self.equal,
            self.ticks,
            self.compared,
            self.max_dt_nm,
            self.max_ddelta_rad
        );
        let c = gateway.counters();
        let refused: u64 = c
            .iter()
            .map(|m| m.crc_errors + m.counter_errors + m.out_of_range + m.not_valid)
            .sum();
        ddev_runtime::outln!(
            "  gateway     {} sensor frames accepted, {refused} refused (bad E2E, out of range, not valid)",
            c.iter().map(|m| m.accepted).sum::<u64>()
        );
        ddev_runtime::outln!("  csv         {}", csv.display());
    }
}
