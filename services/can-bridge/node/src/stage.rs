//! The bridge's [`Stage`]: wheel torques k in, feedback read, actuator status out, the five
//! command frames of tick k sent and logged, per-hop latency measured.

use ddev_can::candump::{Direction, LOCKSTEP_EPOCH_S, format_line};
use ddev_can::{
    BridgeCommand, BridgeConfig, BridgeFile, BridgeSide, Frame, VehicleCodec, wheel_mask,
};
use ddev_can_port::{CanRx, CanTx};
use ddev_runtime::clock::{monotonic_ns, realtime_ns};
use ddev_runtime::observer::{LogWriter, Open};
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RuntimeError, Stage};
use ddev_stack::RunSpec;
use ddev_stack::latency::HopLatency;
use ddev_types::{
    ACTUATOR_STATUS, ActuatorStatus, CAN_BUS, CAN_FEEDBACK, Header, NodeId, NodeState, Stamp,
    Topic, WHEEL_TORQUE_CMD, WheelTorqueCmd,
};
use ddev_vehicle::config::load_toml;

use crate::gateway::GatewayThread;

/// Feedback frames that may wait in one tick (five per tick; more only after a late tick).
const MAX_FRAMES: usize = 32;

/// The bridge's view of the actuators, as it goes on the wire.
fn status_to_wire(header: Header, s: &ddev_can::ActuatorStatus) -> ActuatorStatus {
    ActuatorStatus {
        header,
        torque_actual_nm: s.torque_actual_nm,
        wheel_speed_radps: s.wheel_speed_radps,
        available_mask: wheel_mask(&s.available),
        motor_fault_mask: wheel_mask(&s.motor_fault),
        motor_silent_mask: wheel_mask(&s.motor_silent),
        steering_flags: s.steering_flags(),
        _pad: [0; 4],
    }
}

/// The candump log of the bus as can-utils write it (both directions, epoch stamps: see
/// [`ddev_can::candump`]), written beside the loop: a full disk is counted, never stops the
/// frames.
type CanLog = LogWriter<(u64, Frame, Direction)>;

pub struct BridgeStage {
    /// The feedback read and the command sent: the bridge's side of the tick.
    side: BridgeSide,
    bus: CanTx,
    feedback: CanRx,
    status: Pub<ActuatorStatus>,
    fb_frames: Vec<Frame>,
    latency: HopLatency,
    log: Option<CanLog>,
    period_ns: u64,
    last: Header,
    /// The sensor gateway's thread (the sensors' frames on the bus).
    gateway: Option<GatewayThread>,
}

fn start_log(spec: &RunSpec) -> Option<CanLog> {
    let can = &spec.topology.can;
    can.log.then(|| {
        let iface = can.interface.clone();
        // a restarted bridge carries on with the log of the one before it
        let open = match RunSpec::restarted() {
            true => Open::Append,
            false => Open::Truncate,
        };
        let line = move |(t_ns, f, dir): &(u64, Frame, Direction), out: &mut String| {
            out.push_str(&format_line(*t_ns, &iface, f, *dir));
            out.push('\n');
        };
        LogWriter::start(&spec.can_log, open, None, spec.lockstep(), line)
    })
}

impl Stage for BridgeStage {
    const NODE: NodeId = NodeId::CanBridge;
    const RECEIVED: Stamp = Stamp::BridgeReceived;
    type Trigger = WheelTorqueCmd;
    type Spec = RunSpec;

    fn trigger(_spec: &RunSpec) -> Topic<Self::Trigger> {
        WHEEL_TORQUE_CMD
    }

    fn open(spec: &RunSpec, node: &ddev_runtime::IoxNode) -> Result<Self, RuntimeError> {
        let file: BridgeFile = load_toml(&spec.bridge)?;
        let codec = VehicleCodec::ddev().map_err(RuntimeError::build("CAN layout"))?;
        let config = BridgeConfig::new(&spec.vehicle_params()?, &file, spec.period_s());
        let can = &spec.topology.can;
        Ok(Self {
            side: BridgeSide::new(config, codec, file.feedback_timeout_ticks),
            bus: CanTx::open(node, can, &CAN_BUS)?,
            feedback: CanRx::open(node, can, &CAN_FEEDBACK)?,
            status: Pub::open(node, &ACTUATOR_STATUS)?,
            fb_frames: Vec::with_capacity(MAX_FRAMES),
            latency: HopLatency::new(spec.topology.budgets)?,
            log: start_log(spec),
            period_ns: u64::from(spec.period_ms) * 1_000_000,
            last: Header::new(0, 0),
            gateway: GatewayThread::start(spec, file.feedback_timeout_ticks)?,
        })
    }

    fn wait_for_readers(&self, spec: &RunSpec) -> Result<(), RuntimeError> {
        self.bus.wait_for_receivers(1, LOCKSTEP_TIMEOUT)?;
        if spec.lockstep() {
            // the allocator's next tick (and the estimator's)
            let n = spec.subscribers_of(&ACTUATOR_STATUS);
            self.status.wait_for_subscribers(n, LOCKSTEP_TIMEOUT)?;
        }
        Ok(())
    }

    fn tick(
        &mut self,
        mon: &mut Monitor,
        spec: &RunSpec,
        input: Input<WheelTorqueCmd>,
    ) -> Result<Flow, RuntimeError> {
        let (mut header, cmd) = match input {
            Input::Sample(c) => (
                c.header,
                Some(BridgeCommand {
                    seq: c.header.seq + 1,
                    torque_nm: c.torque_nm,
                    delta_rad: c.delta_rad,
                }),
            ),
            // nothing valid in time: this tick's frames go out all the same
            Input::Missed => (
                Header::new(self.last.seq + 1, self.last.sim_time_ns + self.period_ns),
                None,
            ),
        };
        header.trace.stamp(Stamp::BridgeReceived, monotonic_ns());
        // lockstep: the feedback of this tick was sent before its state, so it is all here
        self.fb_frames.clear();
        let frames_in = &mut self.fb_frames;
        self.feedback.drain(|_, f| {
            if frames_in.len() < MAX_FRAMES {
                frames_in.push(f);
            }
        })?;
        log_frames(
            &self.log,
            spec,
            header.sim_time_ns,
            &self.fb_frames,
            Direction::Received,
        );
        let tick = self.side.tick(&self.fb_frames, cmd.as_ref());
        // before this tick's frames, so the allocator's next tick sees it (lockstep order)
        self.status.send(status_to_wire(header, &tick.status))?;
        mon.set_state(match tick.out.safe_state {
            true => NodeState::SafeState,
            false => NodeState::Running,
        });
        for f in &tick.frames {
            self.bus.send(header, f)?;
        }
        header.trace.stamp(Stamp::BridgeSent, monotonic_ns());
        if cmd.is_some() {
            let lockstep = spec.lockstep();
            self.latency.record(&header.trace, |o| {
                if !lockstep {
                    let what = format!("hop {}", o.hop);
                    mon.deadline_miss(
                        &what,
                        header.seq,
                        Some((o.budget_us, Some(o.actual_us))),
                        "over budget",
                    );
                }
            });
        }
        log_frames(
            &self.log,
            spec,
            header.sim_time_ns,
            &tick.frames,
            Direction::Sent,
        );
        mon.publish_health(&header)?;
        self.last = header;
        Ok(spec.flow_after(header.seq))
    }

    /// The log and the latency report are observers' files: a failure is a note in the
    /// report, not an exit (the summary must not be lost).
    fn finish(self, mon: &mut Monitor, spec: &RunSpec) -> Vec<(String, u64)> {
        let log = self.log.map(LogWriter::finish).unwrap_or_default();
        let sensors = match self.gateway.map(GatewayThread::finish) {
            Some(Ok(counters)) => counters,
            Some(Err(e)) => {
                mon.note(e);
                Vec::new()
            }
            None => Vec::new(),
        };
        // an observer's file: a failure is reported, not an exit (the summary must not be lost)
        let latency_written = match ddev_vehicle::config::output::write(
            &spec.latency_json,
            serde_json::to_string_pretty(&self.latency.report()).unwrap_or_default(),
        ) {
            Ok(()) => 1,
            Err(e) => {
                mon.note(format!("{}: {e}", spec.latency_json.display()));
                0
            }
        };
        if let Some(e) = &log.error {
            mon.note(e.clone());
        }
        let c = self.side.bridge().counters();
        let fb = self.side.feedback_counters();
        use ddev_types::ExitCounter as C;
        C::named([
            (C::FeedbackAccepted, fb.accepted),
            (C::FeedbackCrcErrors, fb.crc_errors),
            (C::FeedbackCounterErrors, fb.counter_errors),
            (C::FeedbackUnknownIds, fb.unknown_ids),
            (C::FeedbackMalformedFrames, self.feedback.malformed()),
            (C::FeedbackTimeouts, fb.timeouts),
            (C::MotorFaults, fb.motor_faults),
            (C::Accepted, c.accepted),
            (C::NotFinite, c.not_finite),
            (C::TorqueOverLimit, c.torque_over_limit),
            (C::SteeringOverLimit, c.steering_over_limit),
            (C::SeqNotIncreasing, c.seq_not_increasing),
            (C::Missing, c.missing),
            (C::SafeStateEntries, c.safe_state_entries),
            (C::CanLogWriteFailures, log.failed + log.dropped),
            (C::LatencyJsonNotWritten, 1 - latency_written),
        ])
        .into_iter()
        .map(|(name, v)| (name.to_string(), v))
        .chain(sensors)
        .collect()
    }
}

/// Log a tick's frames, all at one time: lockstep, the tick's; realtime, now (they were just
/// sent or received).
fn log_frames(
    log: &Option<CanLog>,
    spec: &RunSpec,
    sim_time_ns: u64,
    frames: &[Frame],
    dir: Direction,
) {
    if let Some(w) = log {
        let t_ns = log_time_ns(spec, sim_time_ns);
        for f in frames {
            w.record((t_ns, *f, dir));
        }
    }
}

/// A logged frame's time: lockstep, the log's epoch plus the tick's simulated time
/// (deterministic); realtime, the wall clock now (the frame was just sent or received).
fn log_time_ns(spec: &RunSpec, sim_time_ns: u64) -> u64 {
    match spec.lockstep() {
        true => LOCKSTEP_EPOCH_S * 1_000_000_000 + sim_time_ns,
        false => realtime_ns(),
    }
}
