//! The plant's loop: it is the clock of the run, so it has its own (no trigger topic).
//! [`PlantNode::open`] sets up, [`PlantNode::tick`] does one tick, [`PlantNode::finish`]
//! reports.

use std::time::Duration;

use ddev_can::{BridgeFile, Ecus, Frame, SensorCodec, SensorEcus, VehicleCodec};
use ddev_can_port::{CanRx, CanTx};
use ddev_plant::{
    Commands, PlantOutputs, SNAPSHOT_LEN, Scenario, VehicleModel, VehicleSide, trace,
};
use ddev_runtime::RuntimeError;
use ddev_runtime::clock::{PeriodicTimer, monotonic_ns};
use ddev_runtime::observer::{LogWriter, Open};
use ddev_runtime::{Clock, Flow, LOCKSTEP_TIMEOUT, Monitor, Pub, StageSpec, Sub};
use ddev_stack::RunSpec;
use ddev_stack::sensors::{SensorPorts, SensorPublisher};
use ddev_types::{
    CAN_BUS, CAN_FEEDBACK, Header, NodeId, NodeState, PLANT_CHECKPOINT, PlantCheckpoint, RECORDED,
    Stamp, VEHICLE_STATE, VehicleState,
};
use ddev_vehicle::config::load_toml;

use crate::frames::{MAX_FRAMES, lockstep_frames, next_tick, realtime_frames};
use crate::gnss_line::GnssOut;
use crate::{checkpoint, convert};

/// Whether the loop goes on after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    Tick,
    /// SIGINT/SIGTERM.
    Stop,
}

pub struct PlantNode<'a> {
    spec: &'a RunSpec,
    scenario: Scenario,
    /// The iceoryx2 node every port here lives on (kept for the plant's life).
    _node: ddev_runtime::IoxNode,
    /// The plant, its ECUs and sensors: everything of the tick but the ports.
    vehicle: VehicleSide,
    out: Pub<VehicleState>,
    /// The sensor topics (estimating; with the sensors on the bus their frames go instead).
    sensors: Option<SensorPorts>,
    /// The GNSS receiver on its serial line (`[can] sensors = "bus"`).
    gnss: Option<GnssOut>,
    bus: CanRx,
    feedback: CanTx,
    recorded: Option<Sub<Header>>,
    save: Pub<PlantCheckpoint>,
    pub mon: Monitor,
    /// The first tick (a restarted plant's checkpoint's).
    pub first_tick: u64,
    csv: LogWriter<PlantOutputs>,
    frames: Vec<Frame>,
    timer: PeriodicTimer,
}

/// The simulated sensors' ports (estimating) and, with `[can] sensors = "bus"`, the GNSS
/// receiver's serial line.
type SensorsOut = (Option<SensorPorts>, Option<GnssOut>);

impl<'a> PlantNode<'a> {
    pub fn open(spec: &'a RunSpec) -> Result<Self, RuntimeError> {
        let scenario: Scenario = load_toml(&spec.scenario)?;
        let bridge: BridgeFile = load_toml(&spec.bridge)?;
        // our two-track plant, or the scenario's [plant] fmu
        let mut plant = ddev_fmi_host::vehicle_model(&spec.vehicle_params()?, &scenario)
            .map_err(RuntimeError::build("plant: [plant] fmu"))?;
        let ecus = Ecus::new(
            VehicleCodec::ddev().map_err(RuntimeError::build("plant: the DBC"))?,
            bridge.ecu_timeout_ticks,
        );
        let node = spec.node(NodeId::Plant.name())?;
        let out = Pub::<VehicleState>::open(&node, &VEHICLE_STATE)?;
        let (sensors, gnss) = open_sensors(&node, spec)?;
        let bus = CanRx::open(&node, &spec.topology.can, &CAN_BUS)?;
        let feedback = CanTx::open(&node, &spec.topology.can, &CAN_FEEDBACK)?;
        let recorded = match spec.recorder && spec.lockstep() {
            true => Some(Sub::<Header>::open(&node, &RECORDED)?),
            false => None,
        };
        let mon = Monitor::open(&node, NodeId::Plant.name(), &spec.frame(NodeId::Plant))?;
        let save = Pub::<PlantCheckpoint>::open(&node, &PLANT_CHECKPOINT)?;
        let resumed = resume(spec, &mut plant)?;
        let (commands, first_tick) = resumed.unwrap_or((Commands::default(), 0));
        let vehicle = vehicle_side(spec, &scenario, plant, ecus)?.holding(commands);
        Ok(Self {
            spec,
            scenario,
            _node: node,
            vehicle,
            out,
            sensors,
            gnss,
            bus,
            feedback,
            recorded,
            save,
            mon,
            first_tick,
            csv: start_trace(spec, resumed.is_some()),
            frames: Vec::with_capacity(MAX_FRAMES),
            timer: PeriodicTimer::start(Duration::from_millis(u64::from(spec.period_ms))),
        })
    }

    /// After READY: the three controllers read the state (or the estimator the sensors),
    /// the bridge the feedback.
    pub fn wait_for_readers(&mut self) -> Result<(), RuntimeError> {
        let spec = self.spec;
        let n = spec.subscribers_of(&VEHICLE_STATE);
        self.out.wait_for_subscribers(n, LOCKSTEP_TIMEOUT)?;
        if let Some(ports) = &self.sensors {
            ports.wait_for_readers(spec)?;
        }
        if spec.lockstep() {
            // the bridge's command loop, and its sensor gateway when the sensors are on the bus
            let n = 1 + usize::from(spec.sensors_over_bus());
            self.feedback.wait_for_receivers(n, LOCKSTEP_TIMEOUT)?;
        }
        self.mon.set_state(NodeState::Running);
        self.timer = PeriodicTimer::start(Duration::from_millis(u64::from(spec.period_ms)));
        Ok(())
    }

    /// Tick `k`: feedback, sensors and state out; the frames of the tick in (lockstep: all
    /// five; realtime: what came by the next tick); integrate to k + 1; checkpoint.
    pub fn tick(&mut self, k: u64) -> Result<Next, RuntimeError> {
        let start = monotonic_ns();
        self.publish(k)?;
        self.mon.record_cycle(k, start, monotonic_ns());
        self.frames.clear();
        let complete = match self.spec.topology.clock {
            Clock::Lockstep => {
                let got = lockstep_frames(&self.bus, k, &mut self.frames)?;
                if let Some(r) = &self.recorded {
                    r.wait_for(LOCKSTEP_TIMEOUT, |h| h.seq == k)?;
                }
                got
            }
            Clock::Realtime => {
                if !next_tick(&mut self.timer) {
                    return Ok(Next::Stop);
                }
                realtime_frames(&self.bus, k, &mut self.frames)?
            }
        };
        if !complete {
            self.mon.deadline_miss(
                "CAN frames",
                k,
                Some((self.spec.period_s() * 1e6, None)),
                "frames of the tick not all there: holding (ZOH)",
            );
        }
        if ddev_runtime::signals::termination_requested() {
            return Ok(Next::Stop);
        }
        self.advance(k)?;
        Ok(Next::Tick)
    }

    /// The ECUs' feedback, the sensors (estimating) and the state of tick `k`. With the
    /// sensors on the vehicle's lines: the GNSS fix first (its serial line; in lockstep
    /// acknowledged by the stack's ingest before anything else goes), then the inverters' feedback
    /// (their wheel speeds the sensors' reading), the steering-angle sensor's and the IMU's
    /// frames, the IMU last (the gateway's tick ends with it).
    fn publish(&mut self, k: u64) -> Result<(), RuntimeError> {
        let v = self.vehicle.sense();
        let o = v.plant;
        self.csv.record(o);
        let mu = self.scenario.friction.nominal_mu(o.state.distance_m);
        let mut s = convert::to_wire(k, &o, mu);
        s.header.trace.stamp(Stamp::StatePublished, monotonic_ns());
        if let (Some(line), Some(f)) = (self.gnss.as_mut(), &v.reading) {
            let last = self.spec.flow_after(k) == Flow::Done;
            line.send(f.gnss.as_ref(), s.header, last)?; // the GNSS fix, before the IMU's frame
        }
        for f in v.feedback.iter().flatten() {
            self.feedback.send(s.header, f)?;
        }
        match (&self.sensors, &v.reading) {
            _ if self.spec.sensors_over_bus() => {
                for frame in v.sensor_frames.iter().flatten() {
                    self.feedback.send(s.header, frame)?;
                }
            }
            (Some(ports), Some(f)) => ports.send(s.header, f, self.spec.lockstep())?,
            _ => {}
        }
        self.out.send(s)?;
        self.mon.publish_health(&s.header)?;
        Ok(())
    }

    /// Decode the frames as the ECUs would, integrate to tick k + 1, send the checkpoint.
    fn advance(&mut self, k: u64) -> Result<(), RuntimeError> {
        self.vehicle
            .actuate(&self.frames)
            .map_err(|e| RuntimeError::build("plant: its FMU")(std::io::Error::other(e)))?;
        let (plant, held) = (self.vehicle.model(), *self.vehicle.commands());
        self.save.send(PlantCheckpoint {
            header: Header::new(k + 1, (plant.time_s() * 1e9).round() as u64),
            // an FMU has no snapshot (and no restart continues from one)
            state: plant.snapshot().unwrap_or([0.0; SNAPSHOT_LEN]),
            torque_nm: held.torque_nm,
            delta_rad: held.delta_rad,
        })?;
        Ok(())
    }

    /// The exit report: the trace's write failures and the ECUs' counters.
    pub fn finish(mut self) {
        let csv = self.csv.finish();
        if let Some(e) = &csv.error {
            self.mon.note(e.clone());
        }
        let c = self.vehicle.ecus().counters();
        let gnss_dropped = self.gnss.as_ref().map_or(0, GnssOut::dropped_bytes);
        use ddev_types::ExitCounter as C;
        self.mon.report(&C::named([
            (C::PlantTraceWriteFailures, csv.failed + csv.dropped),
            (C::EcuE2eErrors, c.e2e_errors),
            (C::EcuUnknownIds, c.unknown_ids),
            (C::EcuTimeouts, c.timeouts),
            (C::EcuMalformedFrames, self.bus.malformed()),
            (C::GnssLineDroppedBytes, gnss_dropped),
        ]));
    }
}

/// The state trace, written beside the loop (a full disk is counted, never stops the plant);
/// a restarted plant carries on with the file of the one before it.
fn start_trace(spec: &RunSpec, resumed: bool) -> LogWriter<PlantOutputs> {
    let open = match resumed {
        true => Open::Append,
        false => Open::Truncate,
    };
    let row = |o: &PlantOutputs, out: &mut String| {
        trace::write_row(o, out);
        out.push('\n');
    };
    LogWriter::start(
        &spec.plant_csv,
        open,
        Some(&trace::header()),
        spec.lockstep(),
        row,
    )
}

/// The plant's side of the tick: `plant` behind `ecus`, with the scenario's actuator faults
/// and, estimating, its sensors (on the bus with `[can] sensors = "bus"`).
fn vehicle_side(
    spec: &RunSpec,
    scenario: &Scenario,
    plant: VehicleModel,
    ecus: Ecus,
) -> Result<VehicleSide, RuntimeError> {
    let side = VehicleSide::new(plant, ecus, &scenario.faults, spec.period_s());
    if !spec.estimating() {
        return Ok(side);
    }
    let on_bus = match spec.sensors_over_bus() {
        true => Some(SensorEcus::new(
            SensorCodec::ddev().map_err(RuntimeError::build("plant: the DBC"))?,
            spec.period_s(),
        )),
        false => None,
    };
    let model = scenario.sensor_model(spec.period_s());
    Ok(side.with_sensors(model, on_bus, spec.lockstep()))
}

/// The ports of the sensors this run simulates, on `node`: their topics when they are not
/// on the bus, the GNSS receiver's line when they are.
fn open_sensors(node: &ddev_runtime::IoxNode, spec: &RunSpec) -> Result<SensorsOut, RuntimeError> {
    let sensors = match spec.estimating() {
        true => Some(SensorPorts::open(node, spec, SensorPublisher::Plant)?),
        false => None,
    };
    let gnss = match spec.sensors_over_bus() {
        true => Some(GnssOut::open(node, spec)?),
        false => None,
    };
    Ok((sensors, gnss))
}

/// A restarted plant (realtime) continues from the checkpoint `ddev run` left for it: its
/// state restored into `plant`; returns the commands it held and its first tick (None: a
/// fresh start). A plant FMU has no state to restore, so it cannot continue.
fn resume(
    spec: &RunSpec,
    plant: &mut VehicleModel,
) -> Result<Option<(Commands, u64)>, RuntimeError> {
    let c = match (&spec.plant_checkpoint, RunSpec::restarted()) {
        (Some(path), true) if path.exists() => {
            checkpoint::read(path).map_err(RuntimeError::build("plant"))?
        }
        _ => return Ok(None),
    };
    let VehicleModel::Native(native) = plant else {
        return Err(RuntimeError::build("plant: checkpoint")(
            std::io::Error::other("a plant FMU cannot continue from a checkpoint: restart the run"),
        ));
    };
    native
        .restore(&c.state)
        .map_err(RuntimeError::build("plant: checkpoint"))?;
    let first_tick = c.header.seq;
    tracing::warn!(
        tick = first_tick,
        "plant restarted: continuing from its checkpoint"
    );
    let commands = Commands {
        torque_nm: c.torque_nm,
        delta_rad: c.delta_rad,
    };
    Ok(Some((commands, first_tick)))
}
