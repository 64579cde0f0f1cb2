//! The CAN bridge process: wheel torques k in, the five command frames of tick k out on the
//! topology's CAN backend (virtual bus or SocketCAN), logged in candump -L format. The safety
//! rules and the DBC encoding are ddev-can's. When no valid command arrives by the deadline
//! (realtime), the bridge still sends that tick's frames: held, then zero torque once stale.
//! It measures every cycle's per-hop latency from the trace stamps and, in realtime, names
//! the hop of every cycle over budget. Each tick it first reads the ECUs' feedback frames
//! (E2E-checked, with its own timeout per ECU), zeroes the wheels it finds faulted or silent,
//! and publishes what it found (`ddev/can/actuator_status`) for the allocator's next tick.

use std::io::Write;

use ddev_can::candump::format_line;
use ddev_can::{
    BridgeCommand, BridgeConfig, BridgeFile, BridgeTx, FeedbackMonitor, Frame, VehicleCodec,
    wheel_mask,
};
use ddev_runtime::can_port::{CanRx, CanTx};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::latency::HopLatency;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, Sub, create_node};
use ddev_types::{
    ACTUATOR_STATUS, ActuatorStatus, CAN_BUS, CAN_FEEDBACK, Header, NodeState, Stage,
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
    // the candump log of the bus (can-utils' canplayer and python-can read it)
    let mut log = match can.log {
        // a restarted bridge carries on with the log of the one before it
        true => Some(std::io::BufWriter::new(
            std::fs::File::options()
                .create(true)
                .write(true)
                .append(RunSpec::restarted())
                .truncate(!RunSpec::restarted())
                .open(&spec.can_log)?,
        )),
        false => None,
    };
    ddev_runtime::ready("can-bridge");
    bus.wait_for_receivers(LOCKSTEP_TIMEOUT)?;
    if spec.lockstep() {
        status.wait_for_subscribers(1, LOCKSTEP_TIMEOUT)?; // the allocator's next tick
    }
    let period_ns = u64::from(spec.period_ms) * 1_000_000;
    let mut last = Header::new(0, 0);
    let mut log_err = None;
    mon.run(&torque, Stage::BridgeReceived, |mon, input| {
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
        header.trace.stamp(Stage::BridgeReceived, monotonic_ns());
        // lockstep: the feedback of this tick was sent before its state, so it is all here
        fb_frames.clear();
        feedback.drain(|_, f| {
            if fb_frames.len() < MAX_FRAMES {
                fb_frames.push(f);
            }
        })?;
        let found = actuators.receive(&fb_frames);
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
        header.trace.stamp(Stage::BridgeSent, monotonic_ns());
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
        if let Some(w) = &mut log {
            let t_s = header.sim_time_ns as f64 * 1e-9;
            for f in &frames {
                if let Err(e) = writeln!(w, "{}", format_line(t_s, &can.interface, f)) {
                    log_err.get_or_insert(e);
                }
            }
        }
        mon.publish_health(&header)?;
        last = header;
        Ok(spec.flow_after(header.seq))
    })?;
    if let Some(mut w) = log {
        w.flush()?;
    }
    if let Some(e) = log_err {
        anyhow::bail!("{}: {e}", spec.can_log.display());
    }
    std::fs::write(
        &spec.latency_json,
        serde_json::to_string_pretty(&latency.report())?,
    )?;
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
    ]);
    Ok(())
}
