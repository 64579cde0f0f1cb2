//! The vehicle bus through the DBC (`configs/can/ddev.dbc`, compiled in): encode the front
//! right hub motor's torque command as the bridge sends it, with its alive counter and
//! CRC-8, and decode an inverter's feedback frame as a candump log line holds it, after its
//! end-to-end check.
//!
//! Run: `cargo run -p ddev-examples --example can_frames`

use ddev_can::e2e::E2eReceiver;
use ddev_can::{CommandKind, Frame, VehicleCodec, candump};

/// The wheels in the codec's order (its wheel index).
const WHEELS: [&str; 4] = ["FL", "FR", "RL", "RR"];

/// A frame's id and bytes as candump writes them.
fn hex(f: &Frame) -> String {
    let data: Vec<String> = f.data.iter().map(|b| format!("{b:02X}")).collect();
    format!("id 0x{:03X}  data {}", f.id, data.join(" "))
}

fn main() -> anyhow::Result<()> {
    let codec = VehicleCodec::ddev()?;

    // wheel 1 (FR): 152.4 N m, enabled, alive counter 5
    let cmd = codec.torque_cmd(1, 152.4, true, 5)?;
    println!("torque command   {}", hex(&cmd));
    if let Some((CommandKind::Torque(wheel), torque, enable)) = codec.decode_cmd(&cmd) {
        println!(
            "  decoded: wheel {}, TorqueCmd {torque:.1} N m, Enable {enable}",
            WHEELS[wheel]
        );
    }

    // the rear left inverter's feedback (id 0x202), a line of a run's candump log
    let line = "(1767225600.010000) vcan0 202#12FB421D0000035E R";
    let (_, iface, fb) = candump::parse_line(line, 1)?;
    println!("inverter feedback {} ({iface})", hex(&fb));
    E2eReceiver::default().check(fb.id, &fb.data)?;
    let Some((wheel, torque, speed, fault)) = codec.decode_motor_feedback(&fb) else {
        anyhow::bail!("0x{:03X} is no hub-motor feedback frame", fb.id);
    };
    println!(
        "  decoded: wheel {}, TorqueActual {torque:.1} N m, WheelSpeed {speed:.2} rad/s, \
         Fault {fault} (alive counter {}, CRC ok)",
        WHEELS[wheel],
        fb.data[6] & 0x0F
    );
    Ok(())
}
