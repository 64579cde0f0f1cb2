//! The CAN bridge process: wheel torques k in, the five command frames of tick k out on the
//! topology's CAN backend (virtual bus or SocketCAN), logged in candump -L format. The safety
//! rules and the DBC encoding are ddev-can's. When no valid command arrives by the deadline
//! (realtime), the bridge still sends that tick's frames: held, then zero torque once stale.
//! It measures every cycle's per-hop latency from the trace stamps and, in realtime, names
//! the hop of every cycle over budget. Each tick it first reads the ECUs' feedback frames
//! (E2E-checked, with its own timeout per ECU), zeroes the wheels it finds faulted or silent,
//! and publishes what it found (`ddev/can/actuator_status`) for the allocator's next tick.

use ddev_can::candump::format_line;
use ddev_can::{
    BridgeCommand, BridgeConfig, BridgeFile, BridgeTx, FeedbackMonitor, Frame, VehicleCodec,
    wheel_mask,
};
use ddev_runtime::can_port::{CanRx, CanTx};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::latency::HopLatency;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::observer::{LogWriter, Open};
use ddev_runtime::{Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, Sub, create_node};
use ddev_types::{
    ACTUATOR_STATUS, ActuatorStatus, CAN_BUS, CAN_FEEDBACK, Header, NodeState, Stamp,
    WHEEL_TORQUE_CMD, WheelTorqueCmd,
};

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
        steering_flags: u8::from(s.steering_fault) | (u8::from(s.steering_silent) << 1),
        _pad: [0; 4],
    }
}

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let params = vehicle(spec)?;
    let file: BridgeFile = load(&spec.bridge)?;
    let codec = VehicleCodec::ddev()?;
    let mut tx = BridgeTx::new(
        BridgeConfig::new(&params, &file, spec.period_s()),
        codec.clone(),
    );
    let mut actuators = FeedbackMonitor::new(codec, file.feedback_timeout_ticks);
    let can = &spec.topology.can;
    let node = create_node("can_bridge", &spec.prefix)?;
    let torque = Sub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD)?;
    let bus = CanTx::open(&node, can, &CAN_BUS)?;
    let feedback = CanRx::open(&node, can, &CAN_FEEDBACK)?;
    let status = Pub::<ActuatorStatus>::open(&node, &ACTUATOR_STATUS)?;
    let mut fb_frames: Vec<Frame> = Vec::with_capacity(MAX_FRAMES);
    let mut mon = Monitor::open(&node, "can-bridge", spec)?;
    let mut latency = HopLatency::new(spec.topology.budgets)?;
    // the candump log of the bus (can-utils' canplayer and python-can read it), written beside
    // the loop: a full disk is counted, never stops the frames
    let log = can.log.then(|| {
        let iface = can.interface.clone();
        // a restarted bridge carries on with the log of the one before it
        let open = match RunSpec::restarted() {
            true => Open::Append,
            false => Open::Truncate,
        };
        let line = move |(t_s, f): &(f64, Frame), out: &mut String| {
            out.push_str(&format_line(*t_s, &iface, f));
            out.push('\n');
        };
        LogWriter::start(&spec.can_log, open, None, spec.lockstep(), line)
    });
    ddev_runtime::ready("can-bridge");
    bus.wait_for_receivers(LOCKSTEP_TIMEOUT)?;
    if spec.lockstep() {
        // the allocator's next tick (and the estimator's)
        status.wait_for_subscribers(spec.subscribers_of(&ACTUATOR_STATUS), LOCKSTEP_TIMEOUT)?;
    }
    let period_ns = u64::from(spec.period_ms) * 1_000_000;
    let mut last = Header::new(0, 0);
    mon.run(&torque, Stamp::BridgeReceived, |mon, input| {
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
                Header::new(last.seq + 1, last.sim_time_ns + period_ns),
                None,
            ),
        };
        header.trace.stamp(Stamp::BridgeReceived, monotonic_ns());
        // lockstep: the feedback of this tick was sent before its state, so it is all here
        fb_frames.clear();
        feedback.drain(|_, f| {
            if fb_frames.len() < MAX_FRAMES {
                fb_frames.push(f);
            }
        })?;
        let found = actuators.receive(&fb_frames);
        tx.follow_feedback(&found);
        // before this tick's frames, so the allocator's next tick sees it (lockstep order)
        status.send(status_to_wire(header, &found))?;
        let (out, frames) = tx.send(cmd.as_ref(), found.available);
        mon.set_state(match out.safe_state {
            true => NodeState::SafeState,
            false => NodeState::Running,
        });
        for f in &frames {
            bus.send(header, f)?;
        }
        header.trace.stamp(Stamp::BridgeSent, monotonic_ns());
        if cmd.is_some() {
            let over = latency.record(&header.trace);
            if let (Some(o), false) = (over, spec.lockstep()) {
                let what = format!("hop {}", o.hop);
                mon.deadline_miss(
                    &what,
                    header.seq,
                    Some((o.budget_us, o.actual_us)),
                    "over budget",
                );
            }
        }
        if let Some(w) = &log {
            // lockstep: the simulated time of the tick; realtime: when the frames were sent
            // (CLOCK_MONOTONIC, as the deadline-miss log and the trace): never made up, never
            // backwards across a restart
            let t_ns = match spec.lockstep() {
                true => header.sim_time_ns,
                false => header
                    .trace
                    .get(Stamp::BridgeSent)
                    .unwrap_or_else(monotonic_ns),
            };
            for f in &frames {
                w.record((t_ns as f64 * 1e-9, *f));
            }
        }
        mon.publish_health(&header)?;
        last = header;
        Ok(spec.flow_after(header.seq))
    })?;
    let log = log.map(LogWriter::finish).unwrap_or_default();
    // an observer's file: a failure is reported, not an exit (the summary must not be lost)
    let latency_written = match std::fs::write(
        &spec.latency_json,
        serde_json::to_string_pretty(&latency.report())?,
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
    let c = tx.bridge().counters();
    let fb = actuators.counters();
    mon.report(&[
        ("feedback_accepted", fb.accepted),
        ("feedback_crc_errors", fb.crc_errors),
        ("feedback_counter_errors", fb.counter_errors),
        ("feedback_unknown_ids", fb.unknown_ids),
        ("feedback_malformed_frames", feedback.malformed()),
        ("feedback_timeouts", fb.timeouts),
        ("motor_faults", fb.motor_faults),
        ("accepted", c.accepted),
        ("not_finite", c.not_finite),
        ("torque_over_limit", c.torque_over_limit),
        ("steering_over_limit", c.steering_over_limit),
        ("seq_not_increasing", c.seq_not_increasing),
        ("missing", c.missing),
        ("safe_state_entries", c.safe_state_entries),
        ("can_log_write_failures", log.failed + log.dropped),
        ("latency_json_not_written", 1 - latency_written),
    ]);
    Ok(())
}
