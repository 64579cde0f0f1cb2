//! CAN faults, both directions of the vehicle bus: bad CRC, wrong alive counter,
//! unknown ids and a silent ECU are detected and counted; a silent or faulted inverter makes
//! its wheel unavailable, and the bridge then sends that wheel zero torque with its enable bit
//! cleared. (A wrong length never reaches these decoders: the bus ports drop and count it,
//! `services/can-bridge/port/src/lib.rs`.)

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_can::{
    BridgeCommand, BridgeConfig, BridgeTx, EcuFaults, Ecus, FeedbackMonitor, Frame, VehicleCodec,
};

const TIMEOUT: u32 = 3;

fn cfg() -> BridgeConfig {
    BridgeConfig {
        t_max_nm: 500.0,
        torque_rate_max_nmps: 50_000.0,
        delta_max_rad: 0.5,
        delta_rate_max_radps: 1.0,
        stale_ticks: 3,
        period_s: 0.01,
    }
}

fn cmd(seq: u64) -> BridgeCommand {
    BridgeCommand {
        seq,
        torque_nm: [100.0, 100.0, 100.0, 100.0],
        delta_rad: 0.0,
    }
}

/// One tick of both ends: the ECUs' feedback (with `tamper` applied) to the bridge's monitor;
/// the bridge's command frames to the ECUs. Returns what the inverters now drive.
struct Bus {
    tx: BridgeTx,
    ecus: Ecus,
    fb: FeedbackMonitor,
    codec: VehicleCodec,
    seq: u64,
}

impl Bus {
    fn new() -> Self {
        let codec = VehicleCodec::ddev().unwrap();
        Self {
            tx: BridgeTx::new(cfg(), codec.clone()),
            ecus: Ecus::new(codec.clone(), 5),
            fb: FeedbackMonitor::new(codec.clone(), TIMEOUT),
            codec,
            seq: 0,
        }
    }

    fn tick(&mut self, tamper: impl FnOnce(&mut Vec<Frame>)) -> [f64; 4] {
        let mut fb: Vec<Frame> = self
            .ecus
            .feedback([100.0; 4], [50.0; 4], 0.0)
            .into_iter()
            .flatten()
            .collect();
        tamper(&mut fb);
        let status = self.fb.receive(&fb);
        self.seq += 1;
        let (_, frames) = self.tx.send(Some(&cmd(self.seq)), status.available);
        self.ecus.receive(&frames).0
    }
}

#[test]
fn good_feedback_is_accepted_and_all_wheels_stay_available() {
    let mut bus = Bus::new();
    for _ in 0..20 {
        assert_eq!(bus.tick(|_| {}), [100.0; 4]);
    }
    let c = bus.fb.counters();
    assert_eq!(c.accepted, 100, "5 feedback frames a tick");
    assert_eq!(
        c.crc_errors + c.counter_errors + c.unknown_ids + c.timeouts,
        0
    );
    let s = bus.fb.status();
    assert_eq!(s.available, [true; 4]);
    assert_eq!(s.torque_actual_nm, [100.0; 4]);
    assert_eq!(s.wheel_speed_radps, [50.0; 4]);
}

#[test]
fn bad_crc_wrong_counter_and_unknown_ids_are_counted_and_never_used() {
    let mut bus = Bus::new();
    bus.tick(|_| {});
    // a flipped payload bit: CRC mismatch; the frame's value is not taken
    bus.tick(|fb| {
        fb[0].data[0] ^= 0x01;
    });
    assert_eq!(bus.fb.counters().crc_errors, 1);
    // the same frame twice (a repeated alive counter)
    bus.tick(|fb| {
        let again = fb[1];
        fb.push(again);
    });
    assert_eq!(
        bus.fb.counters().counter_errors,
        2,
        "FR's repeat, and FL's first frame after its lost one (its counter jumped by 2)"
    );
    // an id nobody declared in the DBC (counted), and a command id (the bridge's own frame,
    // looped back on SocketCAN: skipped, not counted)
    bus.tick(|fb| {
        fb.push(Frame {
            id: 0x7AB,
            extended: false,
            data: [0xFF; 8],
        });
        fb.push(Frame {
            id: 0x100,
            extended: false,
            data: [0; 8],
        });
    });
    assert_eq!(bus.fb.counters().unknown_ids, 1);
    // one bad frame does not make a wheel unavailable (that takes the timeout)
    assert_eq!(bus.fb.status().available, [true; 4]);
    // a frame with a corrupted torque but a recomputed CRC and a skipped counter
    bus.tick(|fb| {
        fb[2].data[6] = (fb[2].data[6] + 2) & 0x0F;
        fb[2].data[7] = ddev_can::e2e::frame_crc(fb[2].id, &fb[2].data);
    });
    assert_eq!(bus.fb.counters().counter_errors, 3);
}

#[test]
fn a_silent_inverter_is_detected_after_the_timeout_and_its_wheel_gets_zero_torque() {
    let mut bus = Bus::new();
    bus.tick(|_| {});
    bus.ecus.set_faults(EcuFaults {
        silent_inverter: [false, true, false, false],
        ..EcuFaults::default()
    });
    for n in 1..=TIMEOUT {
        assert_eq!(
            bus.tick(|_| {}),
            [100.0; 4],
            "tick {n} of silence: still within the timeout"
        );
    }
    let t = bus.tick(|_| {});
    assert_eq!(
        t,
        [100.0, 0.0, 100.0, 100.0],
        "FR silent: zero torque, enable cleared"
    );
    let s = bus.fb.status();
    assert_eq!(s.motor_silent, [false, true, false, false]);
    assert_eq!(s.available, [true, false, true, true]);
    assert_eq!(bus.fb.counters().timeouts, 1);
    // the frame the bridge sent FR has its enable bit cleared
    bus.seq += 1;
    let (_, frames) = bus.tx.send(Some(&cmd(bus.seq)), s.available);
    let (_, value, enable) = bus.codec.decode_cmd(&frames[1]).unwrap();
    assert_eq!((value, enable), (0.0, false));
    // feedback returns: the first frame's counter jumped (counted), then FR is back
    bus.ecus.set_faults(EcuFaults::default());
    bus.tick(|_| {});
    bus.tick(|_| {});
    assert_eq!(bus.fb.status().available, [true; 4]);
    assert_eq!(bus.fb.counters().counter_errors, 1);
}

#[test]
fn a_motor_fault_is_latched_and_the_failed_motor_drives_nothing() {
    let mut bus = Bus::new();
    bus.tick(|_| {});
    bus.ecus.set_faults(EcuFaults {
        motor: [false, false, true, false],
        ..EcuFaults::default()
    });
    let t = bus.tick(|_| {});
    assert_eq!(t[2], 0.0, "the failed inverter drives nothing");
    assert_eq!(bus.fb.status().available, [true, true, false, true]);
    assert_eq!(bus.fb.counters().motor_faults, 1);
    // the inverter stops reporting the fault: the bridge keeps the wheel out (latched)
    bus.ecus.set_faults(EcuFaults::default());
    for _ in 0..10 {
        assert_eq!(bus.tick(|_| {}), [100.0, 100.0, 0.0, 100.0]);
    }
    assert_eq!(bus.fb.counters().motor_faults, 1, "one fault, counted once");
}

#[test]
fn the_vehicle_side_counts_bad_command_frames_and_times_out_to_zero_torque() {
    let codec = VehicleCodec::ddev().unwrap();
    let mut ecus = Ecus::new(codec.clone(), 2);
    let mut tx = BridgeTx::new(cfg(), codec);
    let (_, good) = tx.send(Some(&cmd(1)), [true; 4]);
    assert_eq!(ecus.receive(&good).0, [100.0; 4]);
    let (_, mut bad) = tx.send(Some(&cmd(2)), [true; 4]);
    bad[0].data[7] ^= 0xFF; // CRC
    bad[1] = good[1]; // stale copy: repeated counter
    bad[2].id = 0x7AB; // unknown id
    let t = ecus.receive(&bad).0;
    assert_eq!(
        t, [100.0; 4],
        "bad frames are not taken; the last good value holds"
    );
    let c = ecus.counters();
    assert_eq!((c.e2e_errors, c.unknown_ids), (2, 1));
    for _ in 0..2 {
        ecus.receive(&[]);
    }
    assert_eq!(ecus.receive(&[]).0, [0.0; 4], "CAN timeout: zero torque");
}
