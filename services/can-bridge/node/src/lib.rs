//! The CAN bridge process: wheel torques k in, the five command frames of tick k out on the
//! topology's CAN backend (virtual bus or SocketCAN), logged in candump -L format. The safety
//! rules and the DBC encoding are ddev-can's. When no valid command arrives by the deadline
//! (realtime), the bridge still sends that tick's frames: held, then zero torque once stale.
//! It measures every cycle's per-hop latency from the trace stamps and, in realtime, names
//! the hop of every cycle over budget.

use std::io::Write;

use ddev_can::candump::format_line;
use ddev_can::{BridgeCommand, BridgeConfig, BridgeFile, BridgeTx, VehicleCodec};
use ddev_runtime::can_port::CanTx;
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::latency::HopLatency;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{Input, LOCKSTEP_TIMEOUT, Monitor, RunSpec, Sub, create_node};
use ddev_types::{Header, NodeState, Stage, WHEEL_TORQUE_CMD, WheelTorqueCmd};

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let params = vehicle(spec)?;
    let file: BridgeFile = load(&spec.bridge)?;
    let mut tx = BridgeTx::new(
        BridgeConfig::new(&params, &file, spec.period_s()),
        VehicleCodec::ddev()?,
    );
    let can = &spec.topology.can;
    let node = create_node("can_bridge", &spec.prefix)?;
    let torque = Sub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD)?;
    let bus = CanTx::open(&node, can)?;
    let mut mon = Monitor::open(&node, "can-bridge", spec)?;
    let mut latency = HopLatency::new(spec.topology.budgets)?;
    // the candump log of the bus (can-utils' canplayer and python-can read it)
    let mut log = match can.log {
        true => Some(std::io::BufWriter::new(std::fs::File::create(
            &spec.can_log,
        )?)),
        false => None,
    };
    ddev_runtime::ready("can-bridge");
    bus.wait_for_receivers(LOCKSTEP_TIMEOUT)?;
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
        let (out, frames) = tx.send(cmd.as_ref());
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
    mon.report(&[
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
