//! The sensors over the bus: the sensor ECUs' frames through the bridge's gateway, and every
//! class of bad frame counted for its message and never published.

#![allow(clippy::unwrap_used)]

use ddev_can::e2e;
use ddev_can::{Ecus, Frame, SensorCodec, SensorEcus, SensorGateway, VehicleCodec};
use ddev_can::{Layout, wheel_speeds_sent};
use ddev_vehicle::sensors::{ImuReading, SensorFrame, SteeringReading, WheelSpeedReading};

const IMU: usize = 4;
const SAS: usize = 5;

fn gateway() -> SensorGateway {
    SensorGateway::new(
        VehicleCodec::ddev().unwrap(),
        SensorCodec::ddev().unwrap(),
        3,
    )
}

fn reading(ax: f64) -> SensorFrame {
    SensorFrame {
        t_s: 0.0,
        imu: Some(ImuReading {
            ax_mps2: ax,
            ay_mps2: -4.56789,
            yaw_rate_radps: 0.123456,
        }),
        wheels: Some(WheelSpeedReading {
            omega_radps: [60.004, 60.016, -1.234, 299.0],
        }),
        steering: Some(SteeringReading { delta_rad: 0.04321 }),
        gnss: None,
        torque_nm: None,
    }
}

/// One tick's frames as the vehicle sends them: the inverters' feedback (their wheel speeds
/// the sensors' reading), then the steering-angle sensor's and the IMU's.
fn tick_frames(ecus: &mut Ecus, sensors: &mut SensorEcus, f: &SensorFrame) -> Vec<Frame> {
    let fb = ecus.feedback([10.0; 4], wheel_speeds_sent(Some(f), [0.0; 4]), 0.0);
    fb.iter()
        .flatten()
        .chain(sensors.frames(f, true).iter().flatten())
        .copied()
        .collect()
}

fn vehicle() -> (Ecus, SensorEcus) {
    (
        Ecus::new(VehicleCodec::ddev().unwrap(), 3),
        SensorEcus::new(SensorCodec::ddev().unwrap(), 0.01),
    )
}

#[test]
fn readings_cross_the_bus_to_the_dbcs_step() {
    let (mut ecus, mut sensors) = vehicle();
    let mut gw = gateway();
    for k in 0..3 {
        let f = reading(1.0 + 0.1 * k as f64);
        let got = gw.receive(&tick_frames(&mut ecus, &mut sensors, &f));
        let (i, j) = (got.imu.unwrap(), f.imu.unwrap());
        // the DBC's steps: 0.001 m/s², 0.0002 rad/s, 0.01 rad/s, 0.0001 rad
        assert!((i.ax_mps2 - j.ax_mps2).abs() <= 0.0005 + 1e-12);
        assert!((i.ay_mps2 - j.ay_mps2).abs() <= 0.0005 + 1e-12);
        assert!((i.yaw_rate_radps - j.yaw_rate_radps).abs() <= 0.0001 + 1e-12);
        assert_ne!(i.ay_mps2, j.ay_mps2, "quantised");
        let w = got.wheels.unwrap().omega_radps;
        for (a, b) in w.iter().zip(f.wheels.unwrap().omega_radps) {
            assert!((a - b).abs() <= 0.005 + 1e-12, "{a} {b}");
        }
        let d = got.steering.unwrap().delta_rad;
        assert!((d - 0.04321).abs() <= 0.00005 + 1e-12);
    }
    let c = gw.counters();
    assert!(c.iter().all(|m| m.accepted == 3), "{c:?}");
    assert!(
        c.iter()
            .all(|m| m.crc_errors + m.counter_errors + m.not_valid + m.out_of_range == 0)
    );
}

#[test]
fn a_stopped_sensor_sends_nothing_in_real_time_and_invalid_in_lockstep() {
    let (_, mut sensors) = vehicle();
    let mut f = reading(1.0);
    f.imu = None;
    f.steering = None;
    assert_eq!(sensors.frames(&f, false), [None, None]);
    let [sas, imu] = sensors.frames(&f, true);
    assert!(sas.is_none());
    let mut gw = gateway();
    let got = gw.receive(&[imu.unwrap()]);
    assert!(got.imu.is_none(), "status Invalid is not a reading");
    assert_eq!(gw.counters()[IMU].not_valid, 1);
    // a wheel-speed reading that is not there goes out as SNA: no wheel speeds, counted
    let (mut ecus, mut sensors) = vehicle();
    f.wheels = None;
    let got = gateway().receive(&tick_frames(&mut ecus, &mut sensors, &f));
    assert!(got.wheels.is_none());
    let mut gw = gateway();
    gw.receive(&tick_frames(&mut ecus, &mut sensors, &f));
    assert!((0..4).all(|i| gw.counters()[i].not_valid == 1));
}

#[test]
fn values_the_dbc_cannot_carry_go_out_as_a_fault() {
    let (mut ecus, mut sensors) = vehicle();
    let mut gw = gateway();
    for bad in [f64::NAN, 31.0, -1e9] {
        let got = gw.receive(&tick_frames(&mut ecus, &mut sensors, &reading(bad)));
        assert!(got.imu.is_none(), "{bad}");
        assert!(got.steering.is_some() && got.wheels.is_some());
    }
    assert_eq!(gw.counters()[IMU].not_valid, 3);
}

/// A vehicle and a gateway that has read one good tick (the alive counters in step).
fn synced() -> (Ecus, SensorEcus, SensorGateway) {
    let (mut ecus, mut sensors) = vehicle();
    let mut gw = gateway();
    assert!(
        gw.receive(&tick_frames(&mut ecus, &mut sensors, &reading(1.0)))
            .imu
            .is_some()
    );
    (ecus, sensors, gw)
}

fn imu_id() -> u32 {
    Layout::parse(ddev_can::DDEV_DBC)
        .unwrap()
        .message("Imu")
        .unwrap()
        .id
}

/// Every bad-frame class of the IMU: its reading is not published, the IMU's own counter
/// counts it, the other messages' stay at zero.
#[test]
fn each_bad_frame_is_counted_for_its_message_and_not_published() {
    let layout = Layout::parse(ddev_can::DDEV_DBC).unwrap();
    let imu = layout.message("Imu").unwrap();
    let only_imu = |gw: &SensorGateway| {
        let c = gw.counters();
        let others = c.iter().enumerate().filter(|(i, _)| *i != IMU);
        others.for_each(|(i, m)| {
            assert_eq!(
                m.crc_errors + m.counter_errors + m.out_of_range + m.not_valid,
                0,
                "{i}: {m:?}"
            )
        });
        c[IMU]
    };
    // bad CRC
    let (mut ecus, mut sensors, mut gw) = synced();
    let mut fs = tick_frames(&mut ecus, &mut sensors, &reading(1.0));
    fs.last_mut().unwrap().data[0] ^= 0x10;
    assert!(gw.receive(&fs).imu.is_none());
    assert_eq!(only_imu(&gw).crc_errors, 1);
    // the alive counter repeated: the IMU's frame of a tick sent twice
    let (mut ecus, mut sensors, mut gw) = synced();
    let fs = tick_frames(&mut ecus, &mut sensors, &reading(1.0));
    let imu_frame = *fs.last().unwrap();
    assert_eq!(imu_frame.id, imu_id());
    let got = gw.receive(&[imu_frame, imu_frame]);
    assert_eq!(only_imu(&gw).counter_errors, 1);
    assert_eq!(only_imu(&gw).accepted, 2, "the first of the two is good");
    assert!(got.imu.is_some());
    let got = gw.receive(&[imu_frame]);
    assert!(got.imu.is_none(), "the repeat alone is refused");
    // a value beyond the DBC's range with a valid E2E: AccelX 31 m/s² (range ±30)
    let (mut ecus, mut sensors, mut gw) = synced();
    let mut f = *tick_frames(&mut ecus, &mut sensors, &reading(1.0))
        .last()
        .unwrap();
    imu.signal("AccelX")
        .unwrap()
        .encode_raw(&mut f.data, 31_000);
    let counter = f.data[6] & 0x0F;
    e2e::protect(f.id, &mut f.data, counter);
    assert!(gw.receive(&[f]).imu.is_none());
    assert_eq!(only_imu(&gw).out_of_range, 1);
    // a status other than Valid (the IMU reports a fault)
    let (mut ecus, mut sensors, mut gw) = synced();
    let fs = tick_frames(&mut ecus, &mut sensors, &reading(f64::INFINITY));
    assert!(gw.receive(&fs).imu.is_none());
    assert_eq!(only_imu(&gw).not_valid, 1);
    // late and wrong length: the node finds them, the gateway counts them per message
    gw.late(imu.id);
    gw.wrong_length(layout.message("SteeringAngleSensor").unwrap().id);
    let c = gw.counters();
    assert_eq!((c[IMU].late, c[SAS].wrong_length), (1, 1));
    assert!(c[..4].iter().all(|m| m.late + m.wrong_length == 0));
    // silence: each message's timeout (3 ticks) counts once per episode
    for _ in 0..6 {
        gw.receive(&[]);
    }
    assert!(gw.counters().iter().all(|m| m.timeouts == 1));
    // frames the gateway does not read (the bridge's commands) are skipped, not counted
    let cmd = VehicleCodec::ddev()
        .unwrap()
        .torque_cmd(0, 1.0, true, 0)
        .unwrap();
    assert!(!gw.reads(cmd.id));
    let before = gw.counters();
    gw.receive(&[cmd]);
    assert_eq!(
        before.map(|m| m.accepted),
        gw.counters().map(|m| m.accepted)
    );
}

/// An id the DBC does not declare, among a tick's sensor frames (one class of bad sensor
/// frame, beside late, short, bad counter, bad CRC and out of range): the bridge's feedback check
/// counts it as unknown, and the gateway's readings are exactly those of the tick without it.
#[test]
fn an_unknown_id_is_counted_and_publishes_nothing() {
    let (mut ecus, mut sensors, mut gw) = synced();
    let (mut ecus2, mut sensors2, mut gw2) = synced();
    let fs = tick_frames(&mut ecus, &mut sensors, &reading(1.5));
    let fs2 = tick_frames(&mut ecus2, &mut sensors2, &reading(1.5));
    let mut with_stranger = fs.clone();
    let stranger = Frame {
        id: 0x7A5,
        extended: false,
        data: [0xFF; 8],
    };
    let layout = Layout::parse(ddev_can::DDEV_DBC).unwrap();
    assert!(layout.by_id(stranger.id).is_none());
    with_stranger.insert(2, stranger);
    assert_eq!(gw.receive(&with_stranger), gw2.receive(&fs2));
    let c = gw.counters();
    assert_eq!(c, gw2.counters(), "not taken for any message");
    let mut fb = ddev_can::FeedbackMonitor::new(VehicleCodec::ddev().unwrap(), 3);
    fb.receive(&with_stranger);
    assert_eq!(fb.counters().unknown_ids, 1);
}
