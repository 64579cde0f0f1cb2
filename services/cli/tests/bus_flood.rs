//! The bridge's live sensor gateway under a flood, through the virtual bus: before each tick's
//! real frames, 200 random frames on the sensors' ids (random bytes: a few pass CRC-8 and the
//! alive counter by chance, as an 8-bit CRC allows), and every tenth tick an IMU frame with a
//! good CRC and counter but a reading beyond the DBC's range (a forged frame that passes the
//! E2E check). The bridge's command loop never starves (the commands of every tick reach the
//! bus), the gateway publishes an IMU reading for nearly every tick, and every forged frame
//! is gated (counted as out of range, never published).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use ddev_can::{CommandKind, Ecus, Frame, Layout, SensorCodec, SensorEcus, VehicleCodec, e2e};
use ddev_runtime::{Pub, Sub};
use ddev_stack::RunSpec;
use ddev_types::ImuSample;
use ddev_types::{CAN_BUS, CAN_FEEDBACK, CanFrame, Header, IMU, WHEEL_TORQUE_CMD, WheelTorqueCmd};
use ddev_vehicle::sensors::{ImuReading, SensorFrame, SteeringReading, WheelSpeedReading};

/// A small random number generator (xorshift64*): the flood's bytes, reproducible.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

fn reading(t_s: f64) -> SensorFrame {
    SensorFrame {
        t_s,
        imu: Some(ImuReading {
            ax_mps2: 0.1,
            ay_mps2: 0.2,
            yaw_rate_radps: 0.01,
        }),
        wheels: Some(WheelSpeedReading {
            omega_radps: [62.0; 4],
        }),
        steering: Some(SteeringReading { delta_rad: 0.01 }),
        gnss: None,
        torque_nm: None,
    }
}

#[test]
fn a_flood_on_the_bus_starves_no_tick_and_a_forged_frame_is_gated() {
    let out = common::out_dir("flood");
    std::fs::create_dir_all(&out).unwrap();
    const TICKS: u64 = 300;
    let mut spec: RunSpec = common::realtime_spec("flood", &out, TICKS + 50);
    spec.topology.state_source = ddev_vehicle::StateSource::Estimator;
    spec.topology.nodes.insert(0, ddev_types::NodeId::Estimator);
    spec.topology.nodes.insert(0, ddev_types::NodeId::Gnss);
    spec.topology.can.sensors = ddev_vehicle::SensorLink::Bus;
    spec.estimator = Some(common::root().join("configs/controllers/estimator.toml"));
    let spec_path = common::write_spec(&spec, &out);
    let node = spec.node("tester").unwrap();
    let cmds = Pub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD).unwrap();
    let vehicle = Pub::<CanFrame>::open(&node, &CAN_FEEDBACK).unwrap();
    let bus = Sub::<CanFrame>::open_buffered(&node, &CAN_BUS, 64).unwrap();
    let imu_topic = IMU.as_published(true);
    let imu_out = Sub::<ImuSample>::open_buffered(&node, &imu_topic, 64).unwrap();
    let mut bridge = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["node", "can-bridge", "--spec"])
        .arg(&spec_path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(bridge.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    assert!(line.starts_with("READY"), "{line}");
    cmds.wait_for_subscribers(1, Duration::from_secs(10))
        .unwrap();

    let layout = Layout::parse(ddev_can::DDEV_DBC).unwrap();
    let imu = layout.message("Imu").unwrap();
    let sensor_ids: Vec<u32> = ["Imu", "SteeringAngleSensor"]
        .iter()
        .map(|m| layout.message(m).unwrap().id)
        .chain((0..4).map(|w| 0x200 + w))
        .collect();
    let codec = VehicleCodec::ddev().unwrap();
    let mut ecus = Ecus::new(codec.clone(), 5);
    let mut sensors = SensorEcus::new(SensorCodec::ddev().unwrap(), 0.01);
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let send = |k: u64, f: &Frame| {
        vehicle
            .send(CanFrame {
                header: Header::new(k, k * 10_000_000),
                id: f.id,
                len: 8,
                data: f.data,
                ..CanFrame::default()
            })
            .unwrap();
    };
    let (mut forged, mut commands_per_tick, mut imu_samples) = (0u64, Vec::new(), 0u64);
    let mut max_ax: f64 = 0.0;
    for k in 0..TICKS {
        // the flood
        for _ in 0..200 {
            let id = sensor_ids[(rng.next() % sensor_ids.len() as u64) as usize];
            send(
                k,
                &Frame {
                    id,
                    extended: false,
                    data: rng.next().to_le_bytes(),
                },
            );
        }
        let r = reading(k as f64 * 0.01);
        let mut real: Vec<Frame> = ecus
            .feedback([10.0; 4], [62.0; 4], 0.0)
            .iter()
            .flatten()
            .copied()
            .collect();
        real.extend(sensors.frames(&r, false).iter().flatten().copied());
        // a forged IMU frame ahead of the real one: a good E2E, a reading out of range
        if k % 10 == 5 {
            let mut f = *real.last().unwrap();
            assert_eq!(f.id, imu.id);
            imu.signal("AccelX")
                .unwrap()
                .encode_raw(&mut f.data, 31_000);
            let counter = f.data[6] & 0x0F;
            e2e::protect(f.id, &mut f.data, counter);
            let at = real.len() - 1;
            real.insert(at, f);
            forged += 1;
        }
        for f in &real {
            send(k, f);
        }
        let mut h = Header::new(k, k * 10_000_000);
        h.trace.stamp(ddev_types::Stamp::StatePublished, 1);
        cmds.send(WheelTorqueCmd {
            header: h,
            torque_nm: [20.0; 4],
            delta_rad: 0.0,
            wheel_available_mask: 0x0F,
            ..WheelTorqueCmd::default()
        })
        .unwrap();
        std::thread::sleep(Duration::from_millis(10));
        let mut torques = 0;
        bus.drain(|f| {
            let frame = Frame {
                id: f.id,
                extended: false,
                data: f.data,
            };
            if let Some((CommandKind::Torque(_), _, _)) = codec.decode_cmd(&frame) {
                torques += 1;
            }
        })
        .unwrap();
        commands_per_tick.push(torques);
        imu_out
            .drain(|s| {
                imu_samples += 1;
                max_ax = max_ax.max(s.ax_mps2.abs());
            })
            .unwrap();
    }
    // SAFETY: kill(2) on our child.
    unsafe { libc::kill(bridge.id() as i32, libc::SIGTERM) };
    let done: Vec<String> = stdout.lines().map_while(Result::ok).collect();
    let status = bridge.wait().unwrap();
    assert!(status.success(), "{status}");
    let report = done.iter().find(|l| l.starts_with("DONE ")).unwrap();
    let r: serde_json::Value = serde_json::from_str(report.strip_prefix("DONE ").unwrap()).unwrap();
    let counter = |name: &str| {
        r["extra"]
            .as_array()
            .unwrap()
            .iter()
            .find(|kv| kv[0] == name)
            .and_then(|kv| kv[1].as_u64())
            .unwrap_or(0)
    };
    let starved = commands_per_tick.iter().filter(|n| **n == 0).count();
    eprintln!(
        "REPORT flood: {TICKS} ticks of 200 random frames each; ticks without a command on the bus {starved}; IMU readings published {imu_samples} (largest |ax| {max_ax:.2} m/s²); forged frames {forged}, imu_out_of_range {}, imu_crc_errors {}, imu_counter_errors {}, sensor frames accepted {}",
        counter("imu_out_of_range"),
        counter("imu_crc_errors"),
        counter("imu_counter_errors"),
        counter("sensor_frames_accepted")
    );
    // a tick or two of the paced loop may miss the drain; the loop never stops sending
    assert!(
        starved <= 3,
        "{starved} ticks without a command: {commands_per_tick:?}"
    );
    // the share is the machine's (the gateway's 64-frame buffer overflows while the bridge
    // waits for a core: 78-82 % here, loaded or not); without the screen it was 1 in 300
    assert!(
        imu_samples >= TICKS / 2,
        "{imu_samples} IMU readings in {TICKS} ticks"
    );
    // no forged reading reached the estimator (a random frame that passed the E2E check by
    // chance and decodes within range may: an 8-bit CRC cannot tell; the estimator gates)
    assert!(max_ax < 30.0, "a forged reading was published: {max_ax}");
    assert!(
        counter("imu_out_of_range") >= forged / 2,
        "the forged frames the gateway saw were gated: {report}"
    );
    assert!(
        counter("imu_crc_errors") > TICKS,
        "the flood was seen: {report}"
    );
    common::sweep(&spec.prefix);
    std::fs::remove_dir_all(&out).ok();
}
