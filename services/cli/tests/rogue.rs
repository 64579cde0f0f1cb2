//! Rogue publishers (issue 8), against the real dyc, allocator and CAN-bridge processes:
//! - a second process that tries to publish on a command topic is refused: each topic allows
//!   one publisher (`max_publishers(1)`), so a second `ddev node dyc` fails at start-up
//!   naming the topic, and the test process cannot open a publisher on it either;
//! - a process that publishes where it may (here in place of the AMPC) but sends garbage —
//!   NaN, Inf, huge values, an unknown status code, repeated, out-of-order and stale seq —
//!   has every such sample rejected and counted by the DYC, and nothing of it reaches a CAN
//!   frame (the steering frames only ever carry the valid command's angle).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use std::io::BufRead;
use std::process::Command;
use std::time::Duration;

use ddev_can::{CommandKind, Ecus, Frame, VehicleCodec};
use ddev_runtime::{Pub, Sub};
use ddev_types::{
    CAN_BUS, CAN_FEEDBACK, CHASSIS_DEMAND, CanFrame, ChassisDemand, Header, STEERING_CMD,
    SolverStatus, SteeringCmd, VEHICLE_STATE, VehicleState, WHEEL_TORQUE_CMD, WheelTorqueCmd,
};
use ddev_vehicle::{State, Validity};

fn state(k: u64) -> VehicleState {
    let state = State {
        t_s: 0.01 * k as f64,
        wheel_speed_radps: [64.0; 4],
        wheel_load_n: [4000.0; 4],
        validity: Validity(0x0F),
        mu: 0.6,
        distance_m: 0.2 * k as f64,
        ..State::at(0.2 * k as f64, 0.0, 0.0, 20.0, 0.0, 0.0)
    };
    VehicleState::new(Header::new(k, k * 10_000_000), state)
}

const DELTA: f64 = 0.01;

/// A kind of garbage and how to make it for tick k.
type Garbage = (&'static str, fn(u64) -> SteeringCmd);

fn steering(seq: u64, delta: f64) -> SteeringCmd {
    SteeringCmd {
        header: Header::new(seq, seq * 10_000_000),
        delta_rad: delta,
        np: 20,
        q_y: 1000.0,
        r_delta: 1.0,
        status: SolverStatus::Solved as u8,
        ..SteeringCmd::default()
    }
}

#[test]
fn a_second_publisher_is_refused_and_garbage_never_reaches_a_frame() {
    let out = std::env::temp_dir().join(format!("ddev-rogue-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    const TICKS: u64 = 60;
    let spec = common::realtime_spec("rogue", &out, TICKS);
    let spec_path = common::write_spec(&spec, &out);
    let node = spec.node("rogue").unwrap();
    // the test is the plant (state, inverter feedback), the rogue AMPC, and the bus reader
    let states = Pub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
    let rogue = Pub::<SteeringCmd>::open(&node, &STEERING_CMD).unwrap();
    let feedback = Pub::<CanFrame>::open(&node, &CAN_FEEDBACK).unwrap();
    let bus = Sub::<CanFrame>::open_buffered(&node, &CAN_BUS, 64).unwrap();
    let mut nodes: Vec<_> = ["can-bridge", "allocator", "dyc"]
        .iter()
        .map(|n| common::start_node(n, &spec_path))
        .collect();

    // (1) one publisher per topic: a second dyc process is refused at start-up …
    let second = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["node", "dyc", "--spec"])
        .arg(&spec_path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "a second dyc must not start");
    assert!(
        err.contains("ddev/dyc/chassis_demand"),
        "names the topic: {err}"
    );
    // … and so is a publisher of this process on the dyc's and the allocator's topics
    assert!(Pub::<ChassisDemand>::open(&node, &CHASSIS_DEMAND).is_err());
    assert!(Pub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD).is_err());

    // (2) garbage where the rogue may publish: every 4th tick, in place of the valid command
    let garbage: [Garbage; 7] = [
        ("NaN", |k| steering(k, f64::NAN)),
        ("+Inf", |k| steering(k, f64::INFINITY)),
        ("huge", |k| steering(k, 1e300)),
        ("unknown status", |k| SteeringCmd {
            status: 200,
            ..steering(k, DELTA)
        }),
        ("repeated seq", |k| steering(k - 1, 0.3)),
        ("out of order", |k| steering(k - 3, 0.3)),
        ("stale", |_| steering(1, 0.3)),
    ];
    let mut ecus = Ecus::new(VehicleCodec::ddev().unwrap(), 5);
    let mut frames: Vec<Frame> = Vec::new();
    states
        .wait_for_subscribers(2, Duration::from_secs(10))
        .unwrap();
    rogue
        .wait_for_subscribers(1, Duration::from_secs(10))
        .unwrap();
    let mut sent_garbage = 0;
    for k in 0..TICKS {
        for f in ecus.feedback([0.0; 4], [64.0; 4], 0.0).iter().flatten() {
            let c = CanFrame {
                header: Header::new(k, 0),
                id: f.id,
                len: 8,
                data: f.data,
                ..CanFrame::default()
            };
            feedback.send(c).unwrap();
        }
        states.send(state(k)).unwrap();
        std::thread::sleep(Duration::from_millis(1));
        let g = (k % 4 == 2).then(|| &garbage[(k as usize / 4) % garbage.len()]);
        match g {
            Some((_, make)) if k >= 4 => {
                rogue.send(make(k)).unwrap();
                sent_garbage += 1;
            }
            _ => {
                rogue.send(steering(k, DELTA)).unwrap();
            }
        }
        std::thread::sleep(Duration::from_millis(9));
        bus.drain(|f| {
            frames.push(Frame {
                id: f.id,
                extended: false,
                data: f.data,
            })
        })
        .unwrap();
    }
    let mut reports = Vec::new();
    for (mut child, mut stdout) in nodes.drain(..) {
        let mut line = String::new();
        while stdout.read_line(&mut line).unwrap() > 0 && !line.starts_with("DONE") {
            line.clear();
        }
        child.kill().ok();
        child.wait().unwrap();
        reports.push(line);
    }
    let dyc: serde_json::Value =
        serde_json::from_str(reports[2].trim().strip_prefix("DONE ").unwrap()).unwrap();
    assert_eq!(
        dyc["counters"]["invalid_inputs"].as_u64(),
        Some(sent_garbage),
        "every garbage sample rejected and counted: {dyc}"
    );
    assert!(sent_garbage >= 14, "each kind twice: {sent_garbage}");
    // nothing of it on the bus: steering frames only ever carry 0 … DELTA (rate-limited
    // toward it), torques within T_max
    let codec = VehicleCodec::ddev().unwrap();
    let t_max = ddev_vehicle::VehicleParams::paper()
        .unwrap()
        .motor
        .peak_torque_nm;
    let mut steer = 0;
    for f in &frames {
        match codec.decode_cmd(f) {
            Some((CommandKind::Steering, d, _)) => {
                assert!((0.0..=DELTA + 1e-4).contains(&d), "steering frame {d} rad");
                steer += 1;
            }
            Some((CommandKind::Torque(_), t, _)) => assert!(t.abs() <= t_max + 0.05, "{t} N m"),
            None => {}
        }
    }
    assert!(steer >= 40, "{steer} steering frames");
    std::fs::remove_dir_all(&out).ok();
}
