//! `ddev run`: five OS processes over iceoryx2 in lockstep give the same plant trajectory as
//! the in-process `ddev sim`, bit for bit (both send every command through the CAN bridge's
//! rules, the DBC encoding and the emulated ECUs).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use std::path::Path;
use std::process::Command;

mod common;

use ddev_plant::trace;
use ddev_sim::{SimSetup, Simulation};
use ddev_vehicle::config::load_toml;

#[test]
fn lockstep_multi_process_equals_the_in_process_simulation_bit_for_bit() {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let out = std::env::temp_dir().join(format!("ddev-run-{}", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args([
            "run",
            "--scenario",
            "configs/scenarios/dlc_72kmh.toml",
            "--dyc",
            "--out",
        ])
        .arg(&out)
        .current_dir(root)
        .status()
        .unwrap();
    assert!(status.success());
    let multi = std::fs::read_to_string(out.join("plant_trace.csv")).unwrap();
    // the whole CSV (every stage's outputs, recorded off the topics) equals ddev sim's
    let sim_out = out.join("sim");
    let status = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["sim", "configs/scenarios/dlc_72kmh.toml", "--dyc", "--out"])
        .arg(&sim_out)
        .current_dir(root)
        .status()
        .unwrap();
    assert!(status.success());
    let a = std::fs::read(out.join("dlc_72kmh_ampc_dyc.csv")).unwrap();
    let b = std::fs::read(sim_out.join("dlc_72kmh_ampc_dyc.csv")).unwrap();
    assert!(
        a.len() > 100_000 && a == b,
        "ddev run's CSV equals ddev sim's byte for byte"
    );
    // nothing of the run's iceoryx2 resources is left behind
    let spec: toml::Table =
        toml::from_str(&std::fs::read_to_string(out.join("run.toml")).unwrap()).unwrap();
    let prefix = spec["prefix"].as_str().unwrap().to_string();
    let leftovers = common::leftovers(&prefix);
    assert!(leftovers.is_empty(), "left behind: {leftovers:?}");

    let c = root.join("configs");
    let setup = SimSetup {
        params: ddev_vehicle::VehicleParams::paper().unwrap(),
        scenario: load_toml(&c.join("scenarios/dlc_72kmh.toml")).unwrap(),
        mpc: load_toml(&c.join("controllers/ampc.toml")).unwrap(),
        dyc: load_toml(&c.join("controllers/dyc.toml")).unwrap(),
        allocator: load_toml(&c.join("controllers/allocator.toml")).unwrap(),
        bridge: load_toml(&c.join("can/bridge.toml")).unwrap(),
        dyc_enabled: true,
        control_period_s: 0.01,
        solver_fault_every: 0,
        state_source: ddev_vehicle::StateSource::Plant,
        sensor_link: ddev_vehicle::SensorLink::Bus,
        estimator: load_toml(&c.join("controllers/estimator.toml")).unwrap(),
        mismatch: ddev_sim::Mismatch::default(),
    };
    let mut single = format!("{}\n", trace::header());
    let mut allocated = Vec::new();
    Simulation::new(setup).unwrap().run(|r| {
        single.push_str(&trace::row(&r.plant));
        single.push('\n');
        allocated.push(r.torque_nm);
    });
    // the candump log decodes, with the DBC, back to the allocator's torques (0.1 N m steps)
    let codec = ddev_can::VehicleCodec::ddev().unwrap();
    let log = std::fs::read_to_string(out.join("can.log")).unwrap();
    // both directions, as `candump -L -x` logs them: each tick the feedback the bridge
    // received (R), then the commands it sent (T), stamped with the log's epoch plus the tick
    let mut decoded = 0;
    let mut count = [0; 2];
    for (n, line) in log.lines().enumerate() {
        let e = ddev_can::candump::parse_entry(line, n + 1).unwrap();
        assert_eq!(e.iface, "vcan0");
        let t = e.t_s - ddev_can::candump::LOCKSTEP_EPOCH_S as f64;
        let tick = (t / 0.01).round() as usize;
        let sent = e.direction == Some(ddev_can::candump::Direction::Sent);
        count[usize::from(sent)] += 1;
        // five feedback frames, then five commands, every tick
        assert_eq!(n / 10, tick, "line {n}: {line}");
        assert_eq!(sent, n % 10 >= 5, "line {n}: {line}");
        if let Some((ddev_can::CommandKind::Torque(w), t, _)) = codec.decode_cmd(&e.frame) {
            let want = allocated[tick][w];
            assert!(
                (t - want).abs() <= 0.05 + 1e-9,
                "tick {tick} wheel {w}: {t} vs {want}",
            );
            decoded += 1;
        }
    }
    assert_eq!(decoded, 4 * 800);
    assert_eq!(count, [5 * 800, 5 * 800], "received, sent");
    assert_eq!(multi.lines().count(), 801, "800 ticks and the header");
    for (k, (a, b)) in multi.lines().zip(single.lines()).enumerate() {
        assert_eq!(a, b, "tick {k} differs");
    }
    // the vehicle did the lane change (the trace is not trivially equal)
    let last: Vec<f64> = multi
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        last[1] > 150.0 && (last[2] + 1.65).abs() < 0.1,
        "X {} Y {}",
        last[1],
        last[2]
    );
    std::fs::remove_dir_all(&out).ok();
}

/// `ddev <cmd> <extra> --out <dir>` from the repository root; what it printed (it must succeed).
fn ddev(cmd: &[&str], extra: &[&str], dir: &Path) -> String {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(cmd)
        .args(extra)
        .arg("--out")
        .arg(dir)
        .current_dir(root)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// `ddev run` (lockstep processes) and `ddev sim` of the 62 km/h double lane change with
/// `--dyc` and `faults`: asserts the two CSVs equal byte for byte; returns what `ddev sim`
/// printed and the CSV.
fn run_equals_sim_under(name: &str, faults: &[&str]) -> (String, String) {
    let out = std::env::temp_dir().join(format!("ddev-run-{name}-{}", std::process::id()));
    let run = |cmd: &[&str], dir: &Path| ddev(cmd, faults, dir);
    let scenario = "configs/scenarios/dlc_62kmh.toml";
    run(&["run", "--scenario", scenario, "--dyc"], &out);
    let printed = run(&["sim", scenario, "--dyc"], &out.join("sim"));
    let a = std::fs::read_to_string(out.join("dlc_62kmh_ampc_dyc.csv")).unwrap();
    let b = std::fs::read_to_string(out.join("sim/dlc_62kmh_ampc_dyc.csv")).unwrap();
    assert_eq!(a.lines().count(), 901);
    for (k, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        assert_eq!(x, y, "row {k} differs");
    }
    std::fs::remove_dir_all(&out).ok();
    (printed, a)
}

/// With faults injected (`--fault`): a hub motor that fails, an inverter that falls silent
/// and a solver that hits its iteration limit every 7th tick, `ddev run`'s processes (the
/// feedback frames over the virtual bus, the bridge's actuator status to the allocator) give
/// the same CSV as `ddev sim` byte for byte, and the lost wheels show in it.
#[test]
fn lockstep_multi_process_equals_the_in_process_simulation_under_faults() {
    let faults = [
        "--fault",
        "motor:RL@1.0",
        "--fault",
        "silent:FR@2.0..3.0",
        "--fault",
        "solver:every=7",
    ];
    let (printed, a) = run_equals_sim_under("faults", &faults);
    assert!(printed.contains("fallbacks 128"), "{printed}");
    // wheels_available (FL FR RL RR): RL out from t = 1.01 s; FR out while silent
    let col = a
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "wheels_available")
        .unwrap();
    let at = |t: &str| {
        a.lines()
            .find(|l| l.starts_with(&format!("{t},")))
            .unwrap()
            .split(',')
            .nth(col)
            .unwrap()
            .to_string()
    };
    assert_eq!(at("0.500"), "1111");
    assert_eq!(at("1.500"), "1101");
    assert_eq!(at("2.500"), "1001");
    assert_eq!(at("4.000"), "1101");
}

/// The steering fails (issue 19): its ECU falls silent for half a second, comes back, and
/// later the actuator loses its torque (the wheels castor). `ddev run`'s processes (the
/// steering frames over the virtual bus, the bridge's steering flags to the DYC, the plant's
/// castoring wheels) give the same CSV as `ddev sim` byte for byte; the fallback engages
/// twice and hands back once.
#[test]
fn lockstep_multi_process_equals_the_in_process_simulation_when_the_steering_fails() {
    let faults = [
        "--fault",
        "steering:silent@0.5..1.0",
        "--fault",
        "steering:free@3.005",
    ];
    let (printed, a) = run_equals_sim_under("steering", &faults);
    assert!(
        printed.contains("steering fallback engaged at t = 0.54 s"),
        "{printed}"
    );
    let col = a
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "steering_fallback")
        .unwrap();
    let flags: String = a
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(col).unwrap())
        .collect();
    // engaged from tick 54 (silent from 50, the bridge's 3-tick timeout, the next tick),
    // handed back one second after the ECU's return, engaged again the tick after the fault
    // report of tick 301 (the first at t ≥ 3.005 s), to the end
    let edges: Vec<usize> = (1..flags.len())
        .filter(|&k| flags.as_bytes()[k] != flags.as_bytes()[k - 1])
        .collect();
    assert_eq!(edges.len(), 3, "{edges:?}");
    assert_eq!(edges[0], 54);
    assert!((200..=206).contains(&edges[1]), "{edges:?}");
    assert_eq!(edges[2], 302);
}

/// On estimated state (`--state estimator`: the estimator process on the sensor topics the
/// bridge's gateway decodes from the bus, the controllers on `ddev/estimator/vehicle_state`),
/// with sensor faults (an IMU
/// that stops, wheel speeds that send NaN, a GNSS that jumps), `ddev run` and `ddev sim`
/// give the same CSV byte for byte, truth and estimate side by side; the estimator's report
/// counts what it refused.
#[test]
fn lockstep_on_estimated_state_equals_the_in_process_simulation() {
    let out = std::env::temp_dir().join(format!("ddev-run-estimator-{}", std::process::id()));
    let args = [
        "--dyc",
        "--state",
        "estimator",
        "--fault",
        "sensor:imu=stop@3.0..3.3",
        "--fault",
        "sensor:wheel_speed=nan@2.0..2.5",
        "--fault",
        "sensor:gnss=jump@4.0..5.0",
    ];
    let run = |cmd: &[&str], dir: &Path| ddev(cmd, &args, dir);
    let scenario = "configs/scenarios/dlc_62kmh.toml";
    let printed = run(&["run", "--scenario", scenario], &out);
    // the stack with its GNSS ingest, which `ddev run` adds on estimated state over the bus
    assert!(printed.contains("7 processes"), "{printed}");
    // the sensors cross the bus (the default): the inverters send NaN wheel speeds as SNA and
    // the stopped IMU (lockstep) status Invalid; the bridge's gateway counts and drops them
    for counted in [
        "imu_lost_ticks",
        "hubmotorfb_fl_not_valid 50",
        "hubmotorfb_rr_not_valid 50",
        "imu_not_valid 30",
        "gnss_gated",
    ] {
        assert!(printed.contains(counted), "{counted}: {printed}");
    }
    run(&["sim", scenario], &out.join("sim"));
    let a = std::fs::read_to_string(out.join("dlc_62kmh_ampc_dyc.csv")).unwrap();
    let b = std::fs::read_to_string(out.join("sim/dlc_62kmh_ampc_dyc.csv")).unwrap();
    assert_eq!(a.lines().count(), 901);
    for (k, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        assert_eq!(x, y, "row {k} differs");
    }
    // the estimate is there, and its flags show the IMU's outage (lateral bit off)
    let header: Vec<&str> = a.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let row = |t: &str| -> Vec<String> {
        a.lines()
            .find(|l| l.starts_with(&format!("{t},")))
            .unwrap()
            .split(',')
            .map(String::from)
            .collect()
    };
    assert_eq!(row("1.000")[col("est_valid")], "1111");
    assert_eq!(row("3.200")[col("est_valid")], "1011");
    assert_eq!(row("3.200")[col("est_sensors_lost")], "10000");
    assert!(!row("1.000")[col("est_beta_rad")].is_empty());
    std::fs::remove_dir_all(&out).ok();
}

/// The HIL bench (`configs/deploy/hil.toml`): the vehicle computer's stack on estimated
/// state, its only inputs the bus and the GNSS serial line (a pseudo-terminal), the plant
/// beyond both. `ddev run`
/// equals `ddev sim --dyc --state estimator` byte for byte, the bridge's sensor gateway took
/// every sensor frame (six a tick, 800 ticks: four inverters, the IMU, the steering-angle sensor) and
/// refused none; and the bus's quantisation is really there: the direct link's run differs.
#[test]
fn the_hil_bench_through_the_bus_equals_the_in_process_simulation() {
    let out = std::env::temp_dir().join(format!("ddev-run-hil-{}", std::process::id()));
    let printed = ddev(&["run", "configs/deploy/hil.toml", "--dyc"], &[], &out);
    assert!(printed.contains("7 processes"), "{printed}");
    let channels = common::a_viewer_takes_every_channel(&out.join("dlc_72kmh_ampc_dyc.mcap"));
    eprintln!("REPORT HIL recording: a viewer takes all {channels} channels with messages");
    assert!(printed.contains("sensor_frames_accepted 4800"), "{printed}");
    // the GNSS over its serial line: every 10 Hz fix of the 8 s read and published
    assert!(printed.contains("gnss_fixes_accepted 80"), "{printed}");
    assert!(
        !out.join("gnss.tty").exists(),
        "the emulator's link outlived it"
    );
    for refused in [
        "gnss_checksum_errors",
        "gnss_no_fix",
        "gnss_stale",
        "gnss_incomplete",
        "_not_valid",
        "_crc_errors",
        "_counter_errors",
        "_late",
        "_out_of_range",
    ] {
        assert!(!printed.contains(refused), "{refused}: {printed}");
    }
    ddev(
        &["sim", "--dyc", "--state", "estimator"],
        &[],
        &out.join("sim"),
    );
    let direct = ["--sensors", "direct"];
    ddev(
        &["sim", "--dyc", "--state", "estimator"],
        &direct,
        &out.join("direct"),
    );
    let csv = |d: &str| std::fs::read_to_string(out.join(d).join("dlc_72kmh_ampc_dyc.csv"));
    let (a, b, c) = (
        csv("").unwrap(),
        csv("sim").unwrap(),
        csv("direct").unwrap(),
    );
    assert_eq!(a.lines().count(), 801);
    for (k, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        assert_eq!(x, y, "row {k} differs");
    }
    let differ = a.lines().zip(c.lines()).filter(|(x, y)| x != y).count();
    assert!(
        differ > 100,
        "the bus's steps change the estimate: {differ} rows differ"
    );
    replay_can_reproduces_the_run(&out);
    std::fs::remove_dir_all(&out).ok();
}

/// `ddev replay-can` on the HIL run's can.log (and its recording, for the GNSS and the
/// configs): the stack sends the log's very frames on every tick, and its estimate is the
/// run's; paced, it takes the log's time over the rate; a bad line is named.
fn replay_can_reproduces_the_run(out: &Path) {
    let log = out.join("can.log");
    let rec = out.join("dlc_72kmh_ampc_dyc.mcap");
    let (log_s, rec_s) = (log.to_str().unwrap(), rec.to_str().unwrap());
    let args = ["replay-can", log_s, "--recording", rec_s, "--fast"];
    let printed = ddev(&args, &[], &out.join("replay"));
    assert!(
        printed.contains("800 ticks (5600 frames received, 4000 sent"),
        "{printed}"
    );
    assert!(
        printed.contains("800 of 800 ticks: the log's frames byte for byte"),
        "{printed}"
    );
    assert!(
        printed.contains("4800 sensor frames accepted, 0 refused"),
        "{printed}"
    );
    let csv = std::fs::read_to_string(out.join("replay/replay_can.csv")).unwrap();
    let run = std::fs::read_to_string(out.join("dlc_72kmh_ampc_dyc.csv")).unwrap();
    let col = |text: &str, name: &str| -> Vec<f64> {
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let i = head.iter().position(|c| *c == name).unwrap();
        lines
            .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
            .collect()
    };
    // the estimate replayed is the run's (the run's CSV prints it to its digits)
    let (ours, theirs) = (col(&csv, "est_vx_mps"), col(&run, "est_vx_mps"));
    assert_eq!(ours.len(), 800);
    for (k, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        assert!((a - b).abs() < 1e-4, "tick {k}: {a} vs {b}");
    }
    assert!(col(&csv, "frames_equal").iter().all(|v| *v == 1.0));
    // paced: the first 50 ticks (0.49 s of log) at 5x take at least 0.098 s
    let head: String = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .take(50 * 12)
        .map(|l| format!("{l}\n"))
        .collect();
    let short = out.join("short.log");
    std::fs::write(&short, head).unwrap();
    let start = std::time::Instant::now();
    let short_s = short.to_str().unwrap();
    let paced = ["replay-can", short_s, "--recording", rec_s, "--rate", "5"];
    let printed = ddev(&paced, &[], &out.join("paced"));
    assert!(
        start.elapsed().as_secs_f64() >= 0.49 / 5.0,
        "{:?}",
        start.elapsed()
    );
    assert!(printed.contains("50 of 50 ticks"), "{printed}");
    // a line that is not a candump frame is named
    let bad = out.join("bad.log");
    std::fs::write(&bad, "(1767225600.000000) vcan0 200#00\n").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["replay-can", bad.to_str().unwrap(), "--fast", "--out"])
        .arg(out.join("bad"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("candump line 1"),
        "{err}"
    );
    // an empty log, and a log of the commands alone (the main job's: its sensors are not
    // on the bus), are refused with the reason, not replayed as "0 ticks"
    let main_job = out.join("main");
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["run", "--duration", "0.3", "--out"])
        .arg(&main_job)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let empty = out.join("empty.log");
    std::fs::write(&empty, "").unwrap();
    for f in [empty, main_job.join("can.log")] {
        let name = f.display().to_string();
        let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
            .args(["replay-can", f.to_str().unwrap(), "--fast", "--out"])
            .arg(out.join("nothing"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        eprintln!("REPORT replay-can {name}: {}", err.trim());
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains("no sensor frames"), "{name}: {err}");
        assert!(err.contains("configs/deploy/hil.toml"), "{name}: {err}");
    }
}
