//! The plant process (simulation) and the clock of the run: publishes vehicle state k, takes
//! the CAN frames of tick k, decodes them as the emulated inverters and steering ECU would,
//! and integrates to k + 1. Lockstep: it waits for all five frames of tick k. Realtime: it
//! ticks on an absolute periodic timer and applies what arrived by the next tick (zero-order
//! hold); frames of tick k not there by then are a deadline miss. Before each state it sends
//! the ECUs' feedback frames (actual torque, wheel speed, fault; the scenario's `[[faults]]`
//! make an inverter fail or fall silent). Writes its state trace.

use ddev_can::{BridgeFile, Ecus, Frame, VehicleCodec};
use ddev_plant::{Commands, Plant, Scenario, trace};
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::observer::{LogWriter, Open};
use std::time::Duration;

use ddev_runtime::can_port::{CanRx, CanTx};
use ddev_runtime::clock::{PeriodicTimer, Wake, monotonic_ns};
use ddev_runtime::{Clock, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, Sub, create_node};
use ddev_types::{
    CAN_BUS, CAN_FEEDBACK, GNSS, GnssFix, Header, IMU, ImuSample, NodeState, PLANT_CHECKPOINT,
    PlantCheckpoint, RECORDED, STEERING_ANGLE, Stamp, SteeringAngle, VEHICLE_STATE, VehicleState,
    WHEEL_SPEED, WheelSpeeds,
};
use iceoryx2::prelude::*;

/// Plant outputs ↔ wire (the recorder of `ddev run` reads the state back).
pub mod convert {
    use ddev_plant::PlantOutputs;
    use ddev_types::{Header, VehicleState};

    /// The ground truth of tick `k` as it goes on the wire.
    pub fn to_wire(k: u64, o: &PlantOutputs, mu: f64) -> VehicleState {
        let header = Header::new(k, (o.state.t_s * 1e9).round() as u64);
        VehicleState::from_state(header, &o.ground_truth(mu))
    }

    /// What the wire carries of the outputs back (the wheels' forces and slips stay in the
    /// plant).
    pub fn from_wire(s: &VehicleState) -> PlantOutputs {
        PlantOutputs {
            state: s.state(),
            ..Default::default()
        }
    }
}

/// The plant's checkpoint file (`ddev run` writes the last one before restarting a killed
/// plant): one line, `seq sim_time_ns` then the 19 state values, 4 torques and the steering
/// angle; Rust prints an f64 so that it parses back to the same bits.
pub mod checkpoint {
    use ddev_types::{Header, PlantCheckpoint};
    use std::path::Path;

    pub fn write(path: &Path, c: &PlantCheckpoint) -> std::io::Result<()> {
        let mut line = format!("{} {}", c.header.seq, c.header.sim_time_ns);
        for v in c.state.iter().chain(&c.torque_nm).chain([&c.delta_rad]) {
            line.push_str(&format!(" {v}"));
        }
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, line + "\n")?;
        std::fs::rename(tmp, path)
    }

    pub fn read(path: &Path) -> anyhow::Result<PlantCheckpoint> {
        let text = std::fs::read_to_string(path)?;
        let mut it = text.split_whitespace();
        let mut next = || {
            it.next()
                .ok_or_else(|| anyhow::anyhow!("{}: too short", path.display()))
        };
        let seq: u64 = next()?.parse()?;
        let t_ns: u64 = next()?.parse()?;
        let mut v = [0.0; 24];
        for x in &mut v {
            *x = next()?.parse()?;
        }
        let mut c = PlantCheckpoint {
            header: Header::new(seq, t_ns),
            ..PlantCheckpoint::default()
        };
        c.state.copy_from_slice(&v[..19]);
        c.torque_nm.copy_from_slice(&v[19..23]);
        c.delta_rad = v[23];
        c.validate()
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(c)
    }
}

/// The simulated sensors' topics (with `state_source = "estimator"`).
struct SensorPorts {
    imu: Pub<ImuSample>,
    wheels: Pub<WheelSpeeds>,
    steering: Pub<SteeringAngle>,
    gnss: Pub<GnssFix>,
}

impl SensorPorts {
    fn open(node: &Node<ipc::Service>) -> anyhow::Result<Self> {
        Ok(Self {
            imu: Pub::open(node, &IMU)?,
            wheels: Pub::open(node, &WHEEL_SPEED)?,
            steering: Pub::open(node, &STEERING_ANGLE)?,
            gnss: Pub::open(node, &GNSS)?,
        })
    }

    /// What the sensors report of tick `header.seq`; the IMU last (the estimator's trigger).
    /// A silent IMU sends nothing in real time; in lockstep it sends `fresh = 0`, so that
    /// the run goes on deterministically.
    fn send(
        &self,
        header: Header,
        f: &ddev_vehicle::SensorFrame,
        lockstep: bool,
    ) -> anyhow::Result<()> {
        let m = ddev_types::sensors::sensors_to_wire(header, f);
        if let Some(w) = m.wheels {
            self.wheels.send(w)?;
        }
        if let Some(s) = m.steering {
            self.steering.send(s)?;
        }
        if let Some(g) = m.gnss {
            self.gnss.send(g)?;
        }
        if m.imu.fresh == 1 || lockstep {
            self.imu.send(m.imu)?;
        }
        Ok(())
    }
}

/// Frames that may arrive in one tick (five per tick; more only after a late tick).
const MAX_FRAMES: usize = 32;

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let params = vehicle(spec)?;
    let scenario: Scenario = load(&spec.scenario)?;
    let bridge: BridgeFile = load(&spec.bridge)?;
    let mut plant = Plant::for_scenario(&params, &scenario);
    let mut ecus = Ecus::new(VehicleCodec::ddev()?, bridge.ecu_timeout_ticks);
    let steps = plant.steps_per(spec.period_s());
    let node = create_node("plant", &spec.prefix)?;
    let out = Pub::<VehicleState>::open(&node, &VEHICLE_STATE)?;
    let mut sensors = match spec.estimating() {
        true => Some((
            scenario.sensor_model(spec.period_s()),
            SensorPorts::open(&node)?,
        )),
        false => None,
    };
    let bus = CanRx::open(&node, &spec.topology.can, &CAN_BUS)?;
    let feedback = CanTx::open(&node, &spec.topology.can, &CAN_FEEDBACK)?;
    let recorded = match spec.recorder && spec.lockstep() {
        true => Some(Sub::<Header>::open(&node, &RECORDED)?),
        false => None,
    };
    let mut mon = Monitor::open(&node, "plant", spec)?;
    let save = Pub::<PlantCheckpoint>::open(&node, &PLANT_CHECKPOINT)?;
    let mut commands = Commands::default();
    let mut first_tick = 0;
    // a restarted plant (realtime) continues from the checkpoint `ddev run` left for it
    let resume = match (&spec.plant_checkpoint, RunSpec::restarted()) {
        (Some(path), true) if path.exists() => Some(checkpoint::read(path)?),
        _ => None,
    };
    if let Some(c) = &resume {
        plant.restore(&c.state)?;
        commands = Commands {
            torque_nm: c.torque_nm,
            delta_rad: c.delta_rad,
        };
        first_tick = c.header.seq;
        tracing::warn!(
            tick = first_tick,
            "plant restarted: continuing from its checkpoint"
        );
    }
    // the state trace, written beside the loop (a full disk is counted, never stops the
    // plant); a restarted plant carries on with the file of the one before it
    let open = match resume {
        Some(_) => Open::Append,
        None => Open::Truncate,
    };
    let csv = LogWriter::start(
        &spec.plant_csv,
        open,
        Some(trace::HEADER),
        spec.lockstep(),
        |o: &ddev_plant::PlantOutputs, out: &mut String| {
            out.push_str(&trace::row(o));
            out.push('\n');
        },
    );
    ddev_runtime::ready("plant");
    // the three controllers read the state (or the estimator the sensors), the bridge the
    // feedback
    out.wait_for_subscribers(spec.subscribers_of(&VEHICLE_STATE), LOCKSTEP_TIMEOUT)?;
    if let Some((_, ports)) = &sensors {
        ports
            .imu
            .wait_for_subscribers(spec.subscribers_of(&IMU), LOCKSTEP_TIMEOUT)?;
    }
    if spec.lockstep() {
        feedback.wait_for_receivers(LOCKSTEP_TIMEOUT)?;
    }
    mon.set_state(NodeState::Running);
    let mut frames: Vec<Frame> = Vec::with_capacity(MAX_FRAMES);
    let mut timer = PeriodicTimer::start(Duration::from_millis(u64::from(spec.period_ms)));
    for k in first_tick..spec.tick_limit() {
        let start = monotonic_ns();
        let o = plant.outputs(&commands);
        csv.record(o);
        let mut s = convert::to_wire(k, &o, plant.friction().nominal_mu(o.state.distance_m));
        ecus.set_faults(scenario.faults_at(o.state.t_s));
        for f in ecus
            .feedback(
                o.wheels.motor_torque_nm,
                o.state.wheel_speed_radps,
                o.state.delta_rad,
            )
            .iter()
            .flatten()
        {
            feedback.send(s.header, f)?;
        }
        s.header.trace.stamp(Stamp::StatePublished, monotonic_ns());
        if let Some((model, ports)) = sensors.as_mut() {
            ports.send(s.header, &model.sample(&o), spec.lockstep())?;
        }
        out.send(s)?;
        mon.publish_health(&s.header)?;
        mon.record_cycle(k, start, monotonic_ns());
        frames.clear();
        let complete = match spec.topology.clock {
            Clock::Lockstep => {
                let got = lockstep_frames(&bus, k, &mut frames)?;
                if let Some(r) = &recorded {
                    r.wait_for(LOCKSTEP_TIMEOUT, |h| h.seq == k)?;
                }
                got
            }
            Clock::Realtime => {
                if !next_tick(&node, &mut timer) {
                    break; // SIGINT/SIGTERM
                }
                realtime_frames(&bus, k, &mut frames)?
            }
        };
        if !complete {
            mon.deadline_miss(
                "CAN frames",
                k,
                Some((spec.period_s() * 1e6, f64::NAN)),
                "frames of the tick not all there: holding (ZOH)",
            );
        }
        if node.wait(Duration::ZERO).is_err() {
            break; // SIGINT/SIGTERM
        }
        let (torque_nm, delta_rad) = ecus.receive(&frames);
        commands = Commands {
            torque_nm,
            delta_rad,
        };
        plant.advance(&commands, steps);
        save.send(PlantCheckpoint {
            header: Header::new(k + 1, (plant.time_s() * 1e9).round() as u64),
            state: plant.snapshot(),
            torque_nm: commands.torque_nm,
            delta_rad: commands.delta_rad,
        })?;
    }
    let csv = csv.finish();
    if let Some(e) = &csv.error {
        mon.note(e.clone());
    }
    let c = ecus.counters();
    mon.report(&[
        ("plant_trace_write_failures", csv.failed + csv.dropped),
        ("ecu_e2e_errors", c.e2e_errors),
        ("ecu_unknown_ids", c.unknown_ids),
        ("ecu_timeouts", c.timeouts),
        ("ecu_malformed_frames", bus.malformed()),
    ]);
    Ok(())
}

/// Lockstep: wait until all five frames of tick `k` are there (a frame per id).
fn lockstep_frames(bus: &CanRx, k: u64, frames: &mut Vec<Frame>) -> anyhow::Result<bool> {
    let start = std::time::Instant::now();
    while frames.len() < 5 {
        bus.drain(|seq, f| {
            if seq.is_none_or(|s| s == k) && !frames.iter().any(|g| g.id == f.id) {
                frames.push(f);
            }
        })?;
        if frames.len() < 5 {
            anyhow::ensure!(
                start.elapsed() < LOCKSTEP_TIMEOUT,
                "tick {k}: {} of 5 CAN frames after {LOCKSTEP_TIMEOUT:?}",
                frames.len()
            );
            bus.wait(Duration::from_millis(5))?;
        }
    }
    Ok(true)
}

/// Realtime: whatever arrived by now, oldest first (late frames of earlier ticks included:
/// the ECUs see them as real ones would); `true` when all five of tick `k` are among them.
fn realtime_frames(bus: &CanRx, k: u64, frames: &mut Vec<Frame>) -> anyhow::Result<bool> {
    let mut of_k = 0;
    bus.drain(|seq, f| {
        if frames.len() < MAX_FRAMES {
            frames.push(f);
            of_k += usize::from(seq.is_none_or(|s| s == k));
        }
    })?;
    Ok(of_k >= 5)
}

/// Sleep until the next tick; `false` on SIGINT/SIGTERM.
fn next_tick(node: &Node<ipc::Service>, timer: &mut PeriodicTimer) -> bool {
    loop {
        match timer.wait() {
            Wake::Interrupted => {
                if node.wait(Duration::ZERO).is_err() {
                    return false;
                }
            }
            Wake::Tick { .. } | Wake::Overrun { .. } => return true,
        }
    }
}
