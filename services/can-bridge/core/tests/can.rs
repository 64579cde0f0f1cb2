//! DBC codec, E2E, candump and the bridge's safety rules.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_can::bridge::{Bridge, BridgeCommand, BridgeConfig, Rejection};
use ddev_can::candump::{Direction, LOCKSTEP_EPOCH_S, format_line, parse_entry, parse_line};
use ddev_can::dbc::{DbcLoadError, Layout, SignalLayout};
use ddev_can::e2e::E2eReceiver;
use ddev_can::{BridgeTx, CommandKind, DDEV_DBC, Ecus, FeedbackMonitor, VehicleCodec};
use proptest::prelude::*;

#[test]
fn the_dbc_parses_and_names_every_message() {
    let layout = Layout::parse(DDEV_DBC).unwrap();
    assert_eq!(layout.messages.len(), 12);
    assert_eq!(layout.message("HubMotorCmd_RR").unwrap().id, 0x103);
    VehicleCodec::new(&layout).unwrap();
    let missing = DDEV_DBC.replace("BO_ 272 SteeringCmd", "BO_ 272 SteerCmd");
    let e = VehicleCodec::new(&Layout::parse(&missing).unwrap()).unwrap_err();
    assert_eq!(e, DbcLoadError::MissingMessage("SteeringCmd".into()));
    let no_crc = DDEV_DBC.replacen(" SG_ CRC : 56|8@1+ (1,0) [0|255] \"\" INV_FL\n", "", 1);
    assert!(matches!(
        VehicleCodec::new(&Layout::parse(&no_crc).unwrap()),
        Err(DbcLoadError::MissingSignal { .. })
    ));
    assert!(Layout::parse("BO_ nonsense").is_err());
}

/// The shipped DBC is a vehicle-grade file: every message has its sender, a cycle time and a
/// send type and a comment; every signal a comment, and a unit unless it is an enumeration or
/// flag (then a `VAL_` table names its states) or the E2E counter/CRC; the signals of a message
/// do not overlap, and each one's [min, max] is within what its bits can carry.
#[test]
fn the_dbc_is_vehicle_grade() {
    let layout = Layout::parse(DDEV_DBC).unwrap();
    for m in &layout.messages {
        let at = &m.name;
        assert!(!m.sender.is_empty(), "{at}: no sender");
        assert_eq!(m.cycle_ms, Some(10), "{at}: GenMsgCycleTime");
        assert_eq!(
            m.send_type.as_deref(),
            Some("Cyclic"),
            "{at}: GenMsgSendType"
        );
        assert!(
            m.comment.as_ref().is_some_and(|c| c.len() > 10),
            "{at}: no comment"
        );
        let mut used = 0u64;
        for s in &m.signals {
            let at = format!("{}.{}", m.name, s.name);
            assert!(
                s.comment.as_ref().is_some_and(|c| c.len() > 10),
                "{at}: no comment"
            );
            let e2e = s.name == "AliveCounter" || s.name == "CRC";
            assert!(
                !s.unit.is_empty() || !s.values.is_empty() || e2e,
                "{at}: neither a unit nor a value table"
            );
            if s.size == 1 {
                assert_eq!(s.values.len(), 2, "{at}: a flag names both states");
            }
            assert!(s.little_endian && s.start_bit + s.size <= 64, "{at}");
            let bits = ((1u64 << s.size) - 1) << s.start_bit;
            assert_eq!(used & bits, 0, "{at} overlaps another signal");
            used |= bits;
            let (lo, hi) = match s.signed {
                true => (-(1i64 << (s.size - 1)), (1i64 << (s.size - 1)) - 1),
                false => (0, (1i64 << s.size) - 1),
            };
            let (lo, hi) = (
                lo as f64 * s.factor + s.offset,
                hi as f64 * s.factor + s.offset,
            );
            assert!(
                s.min >= lo - 1e-9 && s.max <= hi + 1e-9,
                "{at}: [{}, {}]",
                s.min,
                s.max
            );
        }
    }
}

/// The IMU and the steering-angle sensor, encoded and decoded from the DBC: each physical
/// signal at its limits, zero and between, back to half a step; the status names its states.
#[test]
fn the_sensor_messages_round_trip_from_the_dbc() {
    let layout = Layout::parse(DDEV_DBC).unwrap();
    for (name, id, sender) in [("Imu", 0x220, "IMU"), ("SteeringAngleSensor", 0x230, "SAS")] {
        let m = layout.message(name).unwrap();
        assert_eq!((m.id, m.sender.as_str()), (id, sender));
        let status = m.signal("Status").unwrap();
        let states: Vec<&str> = status.values.iter().map(|(_, n)| n.as_str()).collect();
        assert_eq!(states, ["Valid", "Initialising", "Fault", "Invalid"]);
        for s in m.signals.iter().filter(|s| !s.unit.is_empty()) {
            for v in [s.min, s.max, 0.0, 0.37 * s.max, 0.61 * s.min] {
                let mut data = [0xA5u8; 8];
                s.encode(&mut data, v, "x").unwrap();
                let back = s.decode(&data);
                assert!(
                    (back - v).abs() <= s.factor / 2.0 + 1e-12,
                    "{name}.{}: {v} -> {back}",
                    s.name
                );
                // the other signals' bits are untouched
                for o in m.signals.iter().filter(|o| o.name != s.name) {
                    let mut fresh = [0xA5u8; 8];
                    let before = o.decode(&fresh);
                    s.encode(&mut fresh, v, "x").unwrap();
                    assert_eq!(
                        o.decode(&fresh),
                        before,
                        "{name}: {} moved {}",
                        s.name,
                        o.name
                    );
                }
            }
            assert!(
                s.encode(&mut [0u8; 8], s.max + 10.0 * s.factor, "x")
                    .is_err()
            );
        }
    }
}

#[test]
fn torque_and_steering_round_trip_at_the_dbc_resolution() {
    let c = VehicleCodec::ddev().unwrap();
    let mut rx = E2eReceiver::default();
    for (k, t) in [0.0, 123.45, -499.96, 500.0, -0.04].into_iter().enumerate() {
        let f = c.torque_cmd(2, t, true, k as u8).unwrap();
        assert_eq!(f.id, 0x102);
        rx.check(f.id, &f.data).unwrap();
        let (kind, v, enable) = c.decode_cmd(&f).unwrap();
        assert_eq!(kind, CommandKind::Torque(2));
        assert!(enable && (v - t).abs() <= 0.05 + 1e-9, "{t} → {v}");
    }
    let f = c.steering_cmd(-0.12345, true, 0).unwrap();
    let (kind, v, _) = c.decode_cmd(&f).unwrap();
    assert_eq!(kind, CommandKind::Steering);
    assert!((v + 0.12345).abs() <= 0.00005 + 1e-12);
    let fb = c.motor_feedback(1, -250.0, 61.25, true, 3).unwrap();
    assert_eq!(c.decode_motor_feedback(&fb), Some((1, -250.0, 61.25, true)));
    // out of the DBC's range or NaN: refused, never wrapped
    assert!(c.torque_cmd(0, 4000.0, true, 0).is_err());
    assert!(c.steering_cmd(f64::NAN, true, 0).is_err());
}

#[test]
fn big_endian_signals_use_the_dbc_bit_numbering() {
    // Motorola signal, MSB at bit 7 of byte 0, 12 bits: bytes 0 and the high nibble of 1
    let s = SignalLayout {
        name: "x".into(),
        start_bit: 7,
        size: 12,
        little_endian: false,
        signed: false,
        factor: 1.0,
        offset: 0.0,
        min: 0.0,
        max: 4095.0,
        ..Default::default()
    };
    let mut d = [0u8; 8];
    s.encode(&mut d, f64::from(0xABC), "x").unwrap();
    assert_eq!(&d[..2], &[0xAB, 0xC0]);
    assert_eq!(s.decode(&d), f64::from(0xABC));
}

#[test]
fn a_candump_log_decodes_back_to_the_torques() {
    let c = VehicleCodec::ddev().unwrap();
    let torques = [101.3, -55.0, 0.0, 499.9];
    let dir = |i: usize| [Direction::Sent, Direction::Received][i % 2];
    let log: Vec<String> = (0..4)
        .map(|i| {
            format_line(
                LOCKSTEP_EPOCH_S * 1_000_000_000 + 1_250_000_000 + i as u64 * 100_000,
                "vcan0",
                &c.torque_cmd(i, torques[i], true, 7).unwrap(),
                dir(i),
            )
        })
        .collect();
    assert!(
        log[1].starts_with("(1767225601.250100) vcan0 101#"),
        "{}",
        log[1]
    );
    assert!(log[0].ends_with(" T") && log[1].ends_with(" R"));
    assert_eq!(log[0].split_whitespace().nth(2).unwrap().len(), 3 + 1 + 16);
    for (i, line) in log.iter().enumerate() {
        let e = parse_entry(line, i + 1).unwrap();
        let t = e.t_s - LOCKSTEP_EPOCH_S as f64;
        assert!((t - (1.25 + i as f64 * 1e-4)).abs() < 1e-6 && e.iface == "vcan0");
        assert_eq!(e.direction, Some(dir(i)));
        let t_ns = LOCKSTEP_EPOCH_S * 1_000_000_000 + 1_250_000_000 + i as u64 * 100_000;
        assert_eq!(e.t_ns, t_ns, "the time exactly, to the ns");
        let (kind, v, _) = c.decode_cmd(&e.frame).unwrap();
        assert_eq!(kind, CommandKind::Torque(i));
        assert!((v - torques[i]).abs() <= 0.05 + 1e-9);
    }
    // plain `candump -L` lines (no direction) parse too; anything else after the frame fails
    assert_eq!(
        parse_entry("(1.0) vcan0 100#0102030405060708", 1)
            .unwrap()
            .direction,
        None
    );
    assert!(parse_entry("(1.0) vcan0 100#0102030405060708 X", 1).is_err());
    assert!(
        parse_line("(1.0) vcan0 100#0102", 9)
            .unwrap_err()
            .to_string()
            .contains("line 9")
    );
}

/// can-utils' own reader takes our log: `log2asc` (Vector ASC) reads every line, in order,
/// each with its direction (Tx, Rx) and its bytes. `canplayer` needs a CAN interface, which
/// this machine's kernel lacks. Without can-utils installed the test says so and passes only
/// outside CI (`.ci/run` installs it).
#[test]
fn can_utils_log2asc_reads_our_log() {
    let c = VehicleCodec::ddev().unwrap();
    let frames = [
        (c.torque_cmd(0, 12.3, true, 0).unwrap(), Direction::Sent),
        (
            c.motor_feedback(1, 5.0, 60.0, false, 3).unwrap(),
            Direction::Received,
        ),
        (c.steering_cmd(0.01, true, 1).unwrap(), Direction::Sent),
    ];
    let text: String = frames
        .iter()
        .enumerate()
        .map(|(i, (f, d))| {
            let t = LOCKSTEP_EPOCH_S * 1_000_000_000 + i as u64 * 10_000_000;
            format_line(t, "vcan0", f, *d) + "\n"
        })
        .collect();
    let path = std::env::temp_dir().join(format!("ddev-log2asc-{}.log", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let out = match std::process::Command::new("log2asc")
        .arg("-I")
        .arg(&path)
        .arg("vcan0")
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "log2asc: {e} (CI installs can-utils)"
            );
            eprintln!("log2asc not installed ({e}): skipped");
            return;
        }
    };
    std::fs::remove_file(&path).ok();
    assert!(out.status.success(), "{out:?}");
    let asc = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = asc.lines().filter(|l| l.contains(" d 8 ")).collect();
    assert_eq!(rows.len(), 3, "{asc}");
    for (row, (f, d)) in rows.iter().zip(&frames) {
        let want_dir = match d {
            Direction::Sent => "Tx",
            Direction::Received => "Rx",
        };
        let bytes: String = f.data.iter().map(|b| format!(" {b:02X}")).collect();
        assert!(
            row.contains(want_dir) && row.ends_with(&bytes),
            "{row} vs {f:?}"
        );
        assert!(row.contains(&format!(" {:X} ", f.id)), "{row}");
    }
    assert!(rows[1].trim_start().starts_with("0.010000"), "{}", rows[1]);
}

fn cfg() -> BridgeConfig {
    BridgeConfig {
        t_max_nm: 500.0,
        torque_rate_max_nmps: 20_000.0,
        delta_max_rad: 0.5,
        delta_rate_max_radps: 0.6,
        stale_ticks: 5,
        period_s: 0.01,
    }
}

#[test]
fn stale_input_gives_zero_torque_within_stale_ticks_and_holds_the_steering() {
    let mut b = Bridge::new(cfg(), 0.0);
    let mut seq = 0;
    for _ in 0..40 {
        seq += 1;
        b.tick(Some(&BridgeCommand {
            seq,
            torque_nm: [300.0; 4],
            delta_rad: 0.05,
        }));
    }
    let held = b.tick(None);
    assert_eq!(
        held.torque_nm, [300.0; 4],
        "zero-order hold while fresh enough"
    );
    let mut zero_at = None;
    for k in 2..=10 {
        let o = b.tick(None);
        if o.torque_nm == [0.0; 4] && zero_at.is_none() {
            zero_at = Some(k);
            assert!(
                o.safe_state && (o.delta_rad - 0.05).abs() < 1e-12,
                "steering held"
            );
        }
    }
    assert_eq!(
        zero_at,
        Some(6),
        "zero torque on the first tick past stale_ticks = 5"
    );
    // only a fresh valid command leaves the safe state, and torque then ramps up
    let o = b.tick(Some(&BridgeCommand {
        seq: seq + 1,
        torque_nm: [300.0; 4],
        delta_rad: 0.05,
    }));
    assert!(!o.safe_state && o.torque_nm[0] <= 200.0 + 1e-9);
    assert_eq!(b.counters().safe_state_entries, 1);
}

#[test]
fn invalid_commands_are_rejected_and_counted() {
    let mut b = Bridge::new(cfg(), 0.0);
    let ok = BridgeCommand {
        seq: 10,
        torque_nm: [100.0; 4],
        delta_rad: 0.0,
    };
    b.tick(Some(&ok));
    for (cmd, why) in [
        (
            BridgeCommand {
                seq: 11,
                torque_nm: [f64::NAN, 0.0, 0.0, 0.0],
                ..ok
            },
            Rejection::NotFinite,
        ),
        (
            BridgeCommand {
                seq: 12,
                torque_nm: [600.0, 0.0, 0.0, 0.0],
                ..ok
            },
            Rejection::TorqueOverLimit,
        ),
        (
            BridgeCommand {
                seq: 13,
                delta_rad: 0.7,
                ..ok
            },
            Rejection::SteeringOverLimit,
        ),
        (BridgeCommand { seq: 10, ..ok }, Rejection::SeqNotIncreasing),
        (BridgeCommand { seq: 9, ..ok }, Rejection::SeqNotIncreasing),
    ] {
        assert_eq!(b.tick(Some(&cmd)).rejected, Some(why));
    }
    let c = b.counters();
    assert_eq!(
        (
            c.not_finite,
            c.torque_over_limit,
            c.steering_over_limit,
            c.seq_not_increasing
        ),
        (1, 1, 1, 2)
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, rng_seed: proptest::test_runner::RngSeed::Fixed(7), failure_persistence: None, .. ProptestConfig::default() })]

    /// Whatever arrives (garbage, NaN, huge, out of order, missing), no output exceeds T_max
    /// or δ_max, |T| never grows faster than its rate limit, δ never faster than its own.
    #[test]
    fn no_garbage_reaches_the_motors(cmds in prop::collection::vec(
        (any::<bool>(), 0u64..50, prop::array::uniform4(prop_oneof![-2000.0..2000.0f64, Just(f64::NAN), Just(f64::INFINITY)]), -1.0..1.0f64),
        1..120,
    )) {
        let c = cfg();
        let mut b = Bridge::new(c, 0.0);
        let mut last = b.tick(None);
        for (present, seq, torque_nm, delta_rad) in cmds {
            let cmd = BridgeCommand { seq, torque_nm, delta_rad };
            let o = b.tick(present.then_some(&cmd));
            for i in 0..4 {
                prop_assert!(o.torque_nm[i].is_finite() && o.torque_nm[i].abs() <= c.t_max_nm);
                let grew = o.torque_nm[i].abs() - last.torque_nm[i].abs();
                prop_assert!(grew <= c.torque_rate_max_nmps * c.period_s + 1e-9);
            }
            prop_assert!(o.delta_rad.abs() <= c.delta_max_rad);
            prop_assert!((o.delta_rad - last.delta_rad).abs() <= c.delta_rate_max_radps * c.period_s + 1e-12);
            last = o;
        }
    }
}

/// A restarted bridge takes the steering ECU's reported angle as its limiter's start (the
/// wheel at −0.0685 rad, the first command −0.0100 rad): the first frame moves at most one
/// rate step from the wheel, never jumps to 0 rad.
#[test]
fn a_restarted_bridge_starts_its_steering_limiter_from_the_ecus_angle() {
    let codec = VehicleCodec::ddev().unwrap();
    let cfg = BridgeConfig {
        // 0.01 rad per 10 ms tick: one step well short of the 0.0585 rad to the command
        delta_rate_max_radps: 1.0,
        ..cfg()
    };
    let step = cfg.delta_rate_max_radps * cfg.period_s;
    let wheel = -0.0685;
    let mut ecus = Ecus::new(codec.clone(), 5);
    let mut monitor = FeedbackMonitor::new(codec.clone(), 5);
    let mut tx = BridgeTx::new(cfg, codec.clone());
    // the ECUs report before the first command of the restarted bridge
    let fb = ecus.feedback([0.0; 4], [60.0; 4], wheel);
    let found = monitor.receive(fb.iter().flatten());
    let reported = found.steering_angle_rad.unwrap();
    assert!((reported - wheel).abs() < 1e-4, "{reported}");
    tx.follow_feedback(&found);
    let cmd = BridgeCommand {
        seq: 1,
        torque_nm: [0.0; 4],
        delta_rad: -0.0100,
    };
    let (out, _) = tx.send(Some(&cmd), found.available);
    assert!(
        (out.delta_rad - reported).abs() <= step + 1e-12,
        "first frame {} rad with the wheel at {reported} rad: a step of {} rad",
        out.delta_rad,
        (out.delta_rad - reported).abs()
    );
    assert!(out.delta_rad > reported, "it moves toward the command");
    // without the feedback (today's behaviour) the limiter starts at 0 rad
    let mut fresh = BridgeTx::new(cfg, codec);
    let (cold, _) = fresh.send(Some(&cmd), [true; 4]);
    assert!(
        (cold.delta_rad - reported).abs() > 5.0 * step,
        "{}",
        cold.delta_rad
    );
    // once a command was accepted, feedback no longer moves the limiter
    tx.follow_feedback(&ddev_can::ActuatorStatus {
        steering_angle_rad: Some(0.3),
        ..found
    });
    let (next, _) = tx.send(Some(&BridgeCommand { seq: 2, ..cmd }), found.available);
    assert!((next.delta_rad - out.delta_rad).abs() <= step + 1e-12);
}

/// A restarted bridge whose first command comes before any steering feedback holds it (safe
/// state) until the ECU reports the wheel, then starts from there; with a silent steering
/// ECU it waits no more than `WAIT_FOR_WHEEL_TICKS`.
#[test]
fn the_first_command_waits_for_the_wheels_angle() {
    let codec = VehicleCodec::ddev().unwrap();
    let cfg = BridgeConfig {
        delta_rate_max_radps: 1.0,
        ..cfg()
    };
    let step = cfg.delta_rate_max_radps * cfg.period_s;
    let cmd = |seq| BridgeCommand {
        seq,
        torque_nm: [50.0; 4],
        delta_rad: -0.01,
    };
    let mut tx = BridgeTx::new(cfg, codec.clone());
    let mut monitor = FeedbackMonitor::new(codec.clone(), 5);
    // tick 1: no feedback yet
    let none = monitor.receive(std::iter::empty());
    tx.follow_feedback(&none);
    let (out, _) = tx.send(Some(&cmd(1)), none.available);
    assert!(out.safe_state && out.torque_nm == [0.0; 4], "held: {out:?}");
    // tick 2: the wheel is at -0.0685 rad
    let mut ecus = Ecus::new(codec.clone(), 5);
    let fb = ecus.feedback([0.0; 4], [60.0; 4], -0.0685);
    let found = monitor.receive(fb.iter().flatten());
    tx.follow_feedback(&found);
    let (out, _) = tx.send(Some(&cmd(2)), found.available);
    assert!(!out.safe_state);
    assert!(
        (out.delta_rad - -0.0685).abs() <= step + 1e-4,
        "{}",
        out.delta_rad
    );
    // a silent steering ECU: the bridge takes a command after WAIT_FOR_WHEEL_TICKS
    let mut tx = BridgeTx::new(cfg, codec);
    let mut taken = None;
    for k in 0..20 {
        tx.follow_feedback(&none);
        let (out, _) = tx.send(Some(&cmd(k + 1)), [true; 4]);
        if !out.safe_state {
            taken = Some(k);
            break;
        }
    }
    assert_eq!(taken, Some(u64::from(ddev_can::bus::WAIT_FOR_WHEEL_TICKS)));
}
