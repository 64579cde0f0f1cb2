//! The CAN bridge process: wheel torques k in, the five command frames of tick k out on the
//! virtual CAN bus (lockstep). The safety rules and the DBC encoding are ddev-can's.

use std::io::Write;

use ddev_can::candump::format_line;
use ddev_can::{BridgeCommand, BridgeConfig, BridgeFile, BridgeTx, VehicleCodec};
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{LOCKSTEP_TIMEOUT, Pub, RunSpec, Sub, create_node};
use ddev_types::{CAN_BUS, CanFrame, WHEEL_TORQUE_CMD, WheelTorqueCmd};

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    let params = vehicle(spec)?;
    let file: BridgeFile = load(&spec.bridge)?;
    let mut tx = BridgeTx::new(
        BridgeConfig::new(&params, &file, spec.period_s()),
        VehicleCodec::ddev()?,
    );
    let node = create_node("can_bridge", &spec.prefix)?;
    let torque = Sub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD)?;
    let bus = Pub::<CanFrame>::open(&node, &CAN_BUS)?;
    // the candump log of the bus (can-utils' canplayer and python-can read it)
    let mut log = std::io::BufWriter::new(std::fs::File::create(&spec.can_log)?);
    ddev_runtime::ready("can-bridge");
    bus.wait_for_subscribers(1, LOCKSTEP_TIMEOUT)?;
    for k in 0..spec.ticks {
        let c = torque.wait_for(LOCKSTEP_TIMEOUT, |c| c.header.seq == k)?;
        let cmd = BridgeCommand {
            seq: k + 1,
            torque_nm: c.torque_nm,
            delta_rad: c.delta_rad,
        };
        let (_, frames) = tx.send(Some(&cmd));
        let t_s = c.header.sim_time_ns as f64 * 1e-9;
        for f in frames {
            bus.send(CanFrame {
                header: c.header,
                id: f.id,
                len: 8,
                extended: u8::from(f.extended),
                _pad: [0; 2],
                data: f.data,
            })?;
            writeln!(log, "{}", format_line(t_s, "vcan0", &f))?;
        }
    }
    log.flush()?;
    Ok(())
}
