//! A node as a systemd `Type=notify` unit, without systemd: the test binds the notify socket
//! (NOTIFY_SOCKET) and sets WATCHDOG_USEC, starts `ddev node ampc`, feeds it vehicle states at
//! 100 Hz over iceoryx2, and stalls its loop once with `--inject-delay`. It sees READY=1,
//! STATUS=, regular WATCHDOG=1 — and none while the loop is stalled — then STOPPING=1.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ddev_runtime::{Pub, Sub};
use ddev_stack::RunSpec;
use ddev_stack::spec::Delay;
use ddev_types::{Header, STEERING_CMD, SteeringCmd, VEHICLE_STATE, VehicleState};
use ddev_vehicle::{State, Validity};

fn state(k: u64) -> VehicleState {
    let t = k as f64 * 0.01;
    let state = State {
        t_s: t,
        wheel_speed_radps: [63.0; 4],
        wheel_load_n: [3800.0; 4],
        validity: Validity(0x0F),
        mu: 0.6,
        distance_m: 20.0 * t,
        ..State::at(20.0 * t, 0.0, 0.0, 20.0, 0.0, 0.0)
    };
    VehicleState::new(Header::new(k, k * 10_000_000), state)
}

#[test]
fn the_watchdog_is_fed_only_while_the_control_loop_runs() {
    let out = std::env::temp_dir().join(format!("ddev-notify-{}", std::process::id()));
    std::fs::create_dir_all(&out).unwrap();
    // the loop stalls for 1.5 s at tick 200 and resumes on the newest state (≈ 350, not a
    // multiple of 200: it does not stall again)
    const TICKS: u64 = 399;
    const STALL_AT: u64 = 200;
    let spec = RunSpec {
        // WATCHDOG_USEC is 200 ms
        delay: Some(Delay {
            node: ddev_types::NodeId::Ampc,
            ms: 1500.0,
            every: STALL_AT,
        }),
        ..common::realtime_spec("notify", &out, TICKS)
    };
    let spec_path = common::write_spec(&spec, &out);

    let socket_path = out.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let got: Arc<Mutex<Vec<(Instant, String)>>> = Arc::default();
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (got2, done2) = (got.clone(), done.clone());
    let reader = std::thread::spawn(move || {
        let mut buf = [0u8; 512];
        while !done2.load(std::sync::atomic::Ordering::Relaxed) {
            if let Ok(n) = socket.recv(&mut buf) {
                let msg = String::from_utf8_lossy(&buf[..n]).to_string();
                got2.lock().unwrap().push((Instant::now(), msg));
            }
        }
    });

    let node = spec.node("tester").unwrap();
    let states = Pub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
    let _steering = Sub::<SteeringCmd>::open(&node, &STEERING_CMD).unwrap();
    let mut ampc = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["node", "ampc", "--spec"])
        .arg(&spec_path)
        .env("NOTIFY_SOCKET", &socket_path)
        .env("WATCHDOG_USEC", "200000")
        .env_remove("WATCHDOG_PID")
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = BufReader::new(ampc.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    assert!(line.starts_with("READY"), "{line}");
    states
        .wait_for_subscribers(1, Duration::from_secs(10))
        .unwrap();
    let mut stall = None;
    for k in 0..TICKS {
        if k == STALL_AT {
            stall = Some(Instant::now());
        }
        states.send(state(k)).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(ampc.wait().unwrap().success());
    std::thread::sleep(Duration::from_millis(100));
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    reader.join().unwrap();

    let msgs = got.lock().unwrap().clone();
    let all: Vec<&str> = msgs.iter().map(|(_, m)| m.as_str()).collect();
    assert!(all[0].contains("READY=1"), "{all:?}");
    assert!(
        all.iter().any(|m| m.contains("STATUS=ampc: running")),
        "{all:?}"
    );
    assert!(all.last().unwrap().contains("STOPPING=1"), "{all:?}");
    let stall = stall.unwrap();
    let pings: Vec<Instant> = msgs
        .iter()
        .filter(|(_, m)| m.contains("WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    let before = pings.iter().filter(|t| **t < stall).count();
    assert!(
        before >= 12,
        "{before} pings in the first 2 s (one every 100 ms)"
    );
    // while the loop sleeps (the delay starts when tick 200 arrives and lasts 1.5 s), no ping
    // beyond the one for the last cycles before it
    let quiet = (
        stall + Duration::from_millis(250),
        stall + Duration::from_millis(1400),
    );
    let during = pings
        .iter()
        .filter(|t| **t > quiet.0 && **t < quiet.1)
        .count();
    assert_eq!(during, 0, "no WATCHDOG=1 while the loop is stalled");
    assert!(
        all.iter().any(|m| m.contains("control loop stalled")),
        "{all:?}"
    );
    assert!(
        pings
            .iter()
            .any(|t| *t > stall + Duration::from_millis(1600)),
        "the pings resume once the loop runs again"
    );
    std::fs::remove_dir_all(&out).ok();
}
