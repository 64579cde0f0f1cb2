//! The CAN bridge process as the last safety authority, tested from outside over iceoryx2:
//! stale, NaN, over-limit, over-rate and out-of-order wheel-torque commands sent to a running
//! `ddev node can-bridge` (realtime clock) never produce a frame with |T| above T_max or a
//! growth of |T| above the rate limit, and stale input gives zero-torque frames within
//! `stale_ticks`. The frames are decoded with the DBC.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use ddev_can::{BridgeConfig, BridgeFile, CommandKind, Ecus, Frame, VehicleCodec};
use ddev_runtime::{Pub, Sub};
use ddev_stack::RunSpec;
use ddev_types::{CAN_BUS, CAN_FEEDBACK, CanFrame, Header, WHEEL_TORQUE_CMD, WheelTorqueCmd};
use ddev_vehicle::config::load_toml;

#[test]
fn bad_and_stale_commands_never_reach_the_motors() {
    let out = std::env::temp_dir().join(format!("ddev-bridge-safety-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    // a tight rate limit, so that the rate limiter's work shows: 50 N m per 10 ms tick
    let bridge_path = out.join("bridge.toml");
    std::fs::write(
        &bridge_path,
        "stale_ticks = 3\ntorque_rate_max_nmps = 5000.0\ndelta_rate_max_radps = 1.0\n\
         ecu_timeout_ticks = 5\nfeedback_timeout_ticks = 3\n",
    )
    .unwrap();
    let file: BridgeFile = load_toml(&bridge_path).unwrap();
    let params = ddev_vehicle::VehicleParams::paper().unwrap();
    let cfg = BridgeConfig::new(&params, &file, 0.01);
    const TICKS: u64 = 80;
    let spec = RunSpec {
        bridge: bridge_path,
        ..common::realtime_spec("safety", &out, TICKS)
    };
    let spec_path = common::write_spec(&spec, &out);

    // the test is the allocator (publisher), the vehicle bus (subscriber) and the inverters'
    // feedback (without it the bridge would take every wheel out after its timeout)
    let node = spec.node("tester").unwrap();
    let cmds = Pub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD).unwrap();
    let feedback = Pub::<CanFrame>::open(&node, &CAN_FEEDBACK).unwrap();
    let mut ecus = Ecus::new(VehicleCodec::ddev().unwrap(), 5);
    let bus = Sub::<CanFrame>::open_buffered(&node, &CAN_BUS, 64).unwrap();
    let mut bridge = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["node", "can-bridge", "--spec"])
        .arg(&spec_path)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(bridge.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    assert!(line.starts_with("READY"), "{line}");
    cmds.wait_for_subscribers(1, Duration::from_secs(10))
        .unwrap();

    let t_max = cfg.t_max_nm;
    let mut send = |seq: u64, t: f64| {
        for f in ecus.feedback([0.0; 4], [50.0; 4], 0.0).iter().flatten() {
            feedback
                .send(CanFrame {
                    header: Header::new(seq, 0),
                    id: f.id,
                    len: 8,
                    extended: 0,
                    _pad: [0; 2],
                    data: f.data,
                })
                .unwrap();
        }
        let mut h = Header::new(seq, seq * 10_000_000);
        h.trace.stamp(ddev_types::Stamp::StatePublished, 1);
        cmds.send(WheelTorqueCmd {
            header: h,
            torque_nm: [t, -t, t, -t],
            delta_rad: 0.01,
            wheel_available_mask: 0x0F,
            status: 0,
            _pad: [0; 6],
        })
        .unwrap();
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut frames: Vec<(u64, Frame)> = Vec::new();
    let mut collect = || {
        bus.drain(|f| {
            frames.push((
                f.header.seq,
                Frame {
                    id: f.id,
                    extended: f.extended == 1,
                    data: f.data,
                },
            ))
        })
        .unwrap();
    };
    // a valid ramp, then every kind of bad command, then valid again
    for k in 0..20 {
        send(k, 10.0 * k as f64);
        collect();
    }
    send(20, f64::NAN);
    send(21, 10.0 * t_max); // over the limit
    send(22, t_max); // a jump: over the rate
    send(10, 100.0); // out of order
    collect();
    for k in 24..40 {
        send(k, t_max); // valid, but the rate limiter ramps toward it
        collect();
    }
    // stale: nothing for 200 ms (about 16 bridge ticks at 10 ms + 2 ms tolerance)
    let last_valid = 39;
    for _ in 0..20 {
        std::thread::sleep(Duration::from_millis(10));
        collect();
    }
    for k in 60..TICKS {
        send(k, 50.0);
        collect();
    }
    assert!(bridge.wait().unwrap().success());
    collect();
    let mut report = String::new();
    stdout.read_line(&mut report).unwrap();
    assert!(report.starts_with("DONE"), "{report}");

    // decode every torque frame with the DBC; one group of four per bridge tick
    let codec = VehicleCodec::ddev().unwrap();
    let mut groups: Vec<(u64, [f64; 4])> = Vec::new();
    for (seq, f) in &frames {
        if let Some((CommandKind::Torque(w), t, _)) = codec.decode_cmd(f) {
            if w == 0 {
                groups.push((*seq, [0.0; 4]));
            }
            groups.last_mut().unwrap().1[w] = t;
        }
    }
    assert!(groups.len() >= 70, "{} bridge ticks", groups.len());
    let step = cfg.torque_rate_max_nmps * cfg.period_s;
    for (i, (seq, t)) in groups.iter().enumerate() {
        for w in 0..4 {
            assert!(t[w].abs() <= t_max + 0.05, "tick {seq}: {t:?}");
            if i > 0 {
                let grow = t[w].abs() - groups[i - 1].1[w].abs();
                assert!(grow <= step + 0.1, "tick {seq} wheel {w}: +{grow} N m");
            }
        }
    }
    // the rate limiter was at work (else the test above proves nothing)
    assert!(
        groups.iter().any(|(_, t)| t[0] > 200.0 + step),
        "the torque rose past the ramp"
    );
    // stale input: zero torque within stale_ticks ticks of the last valid command
    let g0 = groups.iter().rposition(|(s, _)| *s == last_valid).unwrap();
    let zero_from = g0 + cfg.stale_ticks as usize + 1;
    let next_cmd = groups.iter().position(|(s, _)| *s >= 60).unwrap();
    assert!(next_cmd > zero_from + 5, "the gap spans several ticks");
    for (seq, t) in &groups[zero_from..next_cmd] {
        assert_eq!(
            *t, [0.0; 4],
            "tick {seq}: stale input must give zero torque"
        );
    }
    assert!(groups[g0].1[0] > 0.0, "torque before the gap");
    std::fs::remove_dir_all(&out).ok();
}
