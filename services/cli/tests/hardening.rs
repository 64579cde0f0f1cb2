//! Deployment hardening (issue 14), against the real node processes and `ddev run`:
//! - a rogue notifier that wakes the bridge without publishing cannot keep its deadline from
//!   firing (it is measured from the last valid sample): the bridge goes on sending, and
//!   zero torque;
//! - a process that grabs a killed node's publisher slot is not the producer: its samples are
//!   counted as `foreign_publisher` and never reach a frame, and the node's restart is retried
//!   until it is back;
//! - another (unprivileged) user can neither subscribe, publish nor notify;
//! - a full disk under the recorder, the plant trace and the CAN log stops nothing;
//! - a killed or early-signalled supervisor leaves no node running;
//! - bad flags are refused up front, naming the flag, leaving nothing behind.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use ddev_can::candump::parse_line;
use ddev_can::{CommandKind, Ecus, VehicleCodec};
use ddev_runtime::ports::BareNotifier;
use ddev_runtime::{Pub, Sub};
use ddev_types::ExitCounter;
use ddev_types::{
    CAN_BUS, CAN_FEEDBACK, CHASSIS_DEMAND, CanFrame, ChassisDemand, Header, VEHICLE_STATE,
    VehicleState, WHEEL_TORQUE_CMD, WheelTorqueCmd,
};

/// The torques (FL, FR, RL, RR) of each tick in a candump log, in order.
fn torques_in(log: &Path) -> Vec<[f64; 4]> {
    let codec = VehicleCodec::ddev().unwrap();
    let text = std::fs::read_to_string(log).unwrap();
    let mut ticks = Vec::new();
    let mut cur = [0.0; 4];
    for (i, l) in text.lines().enumerate() {
        let (_, _, f) = parse_line(l, i + 1).unwrap();
        match codec.decode_cmd(&f) {
            Some((CommandKind::Torque(w), t, _)) => cur[w] = t,
            Some((CommandKind::Steering, ..)) => ticks.push(cur),
            None => {}
        }
    }
    ticks
}

fn wheel_torque(k: u64, t: f64) -> WheelTorqueCmd {
    WheelTorqueCmd {
        header: Header::new(k, k * 10_000_000),
        torque_nm: [t; 4],
        wheel_available_mask: 0x0F,
        ..WheelTorqueCmd::default()
    }
}

/// Defect 2: with the allocator gone and a rogue notifying the torque topic every 2 ms
/// without publishing, the bridge still sends every tick's frames and goes to zero torque.
/// (Before: the WaitSet deadline was reset by each wake-up and no frame went out at all.)
#[test]
fn an_empty_wake_up_does_not_reset_the_bridges_deadline() {
    let out = common::out_dir("notifier");
    std::fs::create_dir_all(&out).unwrap();
    let spec = common::realtime_spec("notifier", &out, 10_000);
    let spec_path = common::write_spec(&spec, &out);
    let node = spec.node("test_plant").unwrap();
    let feedback = Pub::<CanFrame>::open(&node, &CAN_FEEDBACK).unwrap();
    let bus = Sub::<CanFrame>::open_buffered(&node, &CAN_BUS, 64).unwrap();
    let torque = Pub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD).unwrap();
    let (mut bridge, _stdout) = common::start_node("can-bridge", &spec_path);
    torque
        .wait_for_subscribers(1, Duration::from_secs(10))
        .unwrap();
    let codec = VehicleCodec::ddev().unwrap();
    let mut ecus = Ecus::new(codec.clone(), 5);
    let send_feedback = |ecus: &mut Ecus, k: u64| {
        for f in ecus.feedback([0.0; 4], [64.0; 4], 0.0).iter().flatten() {
            feedback
                .send(CanFrame {
                    header: Header::new(k, 0),
                    id: f.id,
                    len: 8,
                    data: f.data,
                    ..CanFrame::default()
                })
                .unwrap();
        }
    };
    // what the bus carried: (when, torque of FL) per torque frame of FL
    let mut fl: Vec<(Instant, f64)> = Vec::new();
    let read_bus = |fl: &mut Vec<(Instant, f64)>| {
        bus.drain(|f| {
            let frame = ddev_can::Frame {
                id: f.id,
                extended: false,
                data: f.data,
            };
            if let Some((CommandKind::Torque(0), t, _)) = codec.decode_cmd(&frame) {
                fl.push((Instant::now(), t));
            }
        })
        .unwrap();
    };
    // 0.5 s of valid commands: 100 N m on every wheel
    for k in 0..50 {
        send_feedback(&mut ecus, k);
        torque.send(wheel_torque(k, 100.0)).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        read_bus(&mut fl);
    }
    assert!(
        fl.last().is_some_and(|(_, t)| *t > 90.0),
        "the valid commands reached the frames: {:?}",
        fl.iter().map(|(_, t)| *t).collect::<Vec<_>>()
    );
    // the allocator stops; a rogue takes the freed notifier slot and wakes the bridge every
    // 2 ms without publishing anything
    drop(torque);
    let rogue = BareNotifier::open(&node, &WHEEL_TORQUE_CMD).unwrap();
    let stopped = Instant::now();
    let mut k = 50;
    while stopped.elapsed() < Duration::from_millis(1000) {
        for _ in 0..5 {
            rogue.notify().unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        send_feedback(&mut ecus, k);
        k += 1;
        read_bus(&mut fl);
    }
    let after: Vec<f64> = fl
        .iter()
        .filter(|(t, _)| *t > stopped)
        .map(|(_, v)| *v)
        .collect();
    bridge.kill().ok();
    bridge.wait().unwrap();
    eprintln!(
        "REPORT rogue notifier: {} notifications in 1 s without a sample; the bridge sent {} FL torque frames in that second; zero torque from frame {:?} on",
        5 * (k - 50),
        after.len(),
        after.iter().position(|t| *t == 0.0)
    );
    assert!(
        after.len() >= 60,
        "the bridge kept sending every tick without input: {} frames in 1 s",
        after.len()
    );
    assert!(
        after.iter().rev().take(20).all(|t| *t == 0.0),
        "and went to zero torque (safe state): {:?}",
        &after[after.len().saturating_sub(20)..]
    );
    std::fs::remove_dir_all(&out).ok();
}

/// `kill -9` of the dyc; in its restart delay this test process, a process of the stack's
/// user, writes its own PID where the supervisor once kept the dyc's (`<out>/pids/dyc`),
/// grabs the freed publisher slot of `ddev/dyc/chassis_demand` and publishes M_z = 3000 N m
/// for 0.3 s, each sample notified (a semaphore post with semaphore events), its seq the
/// plant's current one plus `seq_ahead`. The allocator takes nothing of it (a foreign
/// publisher: not a child of the supervisor), the dyc's restart is retried until the slot is
/// free, and the restarted dyc, a verified new publisher, is taken at once whatever seq the
/// rogue sent: control is back within 1 s of the restart.
fn hijack(tag: &str, seq_ahead: u64) {
    let out = common::out_dir(tag);
    let prefix = common::prefix(tag);
    let run = common::ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--duration",
            "4",
            "--fault",
            "kill:dyc@1.0",
        ],
        &out,
        &prefix,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let node = common::node_of_run("rogue", &prefix, &out);
    let state = {
        let start = Instant::now();
        loop {
            if let Ok(s) = Sub::<VehicleState>::open(&node, &VEHICLE_STATE) {
                break s;
            }
            assert!(start.elapsed() < Duration::from_secs(30), "no state topic");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    // just before the kill at 1.0 s; the slot frees once iceoryx2 has cleaned up the dead dyc
    let start = Instant::now();
    while state.latest().unwrap().is_none_or(|s| s.header.seq < 90) {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the run never got to 0.9 s"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let pids = out.join("pids");
    std::fs::create_dir_all(&pids).unwrap();
    std::fs::write(pids.join("dyc"), std::process::id().to_string()).unwrap();
    let rogue = loop {
        if let Ok(p) = Pub::<ChassisDemand>::open(&node, &CHASSIS_DEMAND) {
            break p;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "slot never free");
        std::thread::sleep(Duration::from_millis(1));
    };
    let grabbed = Instant::now();
    let mut sent = 0;
    while grabbed.elapsed() < Duration::from_millis(300) {
        if let Some(s) = state.latest().unwrap() {
            let d = ChassisDemand {
                header: Header::new(s.header.seq + seq_ahead, s.header.sim_time_ns),
                fx_n: 0.0,
                mz_nm: 3000.0,
                delta_rad: 0.05,
                ..ChassisDemand::default()
            };
            rogue.send(d).unwrap();
            sent += 1;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(rogue);
    let o = run.wait_with_output().unwrap();
    let text = common::text(&o);
    assert!(o.status.success(), "{text}");
    let torques = torques_in(&out.join("can.log"));
    let worst = torques
        .iter()
        .map(|t| (t[0] - t[1]).abs().max((t[2] - t[3]).abs()))
        .fold(0.0, f64::max);
    // the genuine restart: "restarted dyc after it failed (…); up again after N ms"
    let up_ms: f64 = text
        .lines()
        .find_map(|l| l.split("up again after ").nth(1))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("the dyc came back: {text}"));
    // the kill is at tick 100; the restart `up_ms` later; the last tick without torque
    let last_zero = torques
        .iter()
        .rposition(|t| t.iter().all(|v| *v == 0.0))
        .unwrap_or(0);
    let back_after_restart_s = (last_zero as f64 + 1.0 - 100.0) * 0.01 - up_ms * 1e-3;
    eprintln!(
        "REPORT hijacked slot (seq +{seq_ahead}): the rogue published {sent} demands of M_z = 3000 N m; allocator foreign_publisher {}, invalid inputs {}; {}; largest left-right torque difference on CAN {worst:.1} N m over {} ticks; torque back {back_after_restart_s:.2} s after the restart",
        common::extra(&text, "allocator", "foreign_publisher"),
        common::extra(&text, "allocator", "invalid inputs"),
        text.lines()
            .filter(|l| l.contains("supervisor: re"))
            .map(str::trim)
            .collect::<Vec<_>>()
            .join(" | "),
        torques.len()
    );
    assert!(sent >= 10, "the rogue published {sent} demands");
    assert!(
        common::extra(&text, "allocator", "foreign_publisher") >= 1,
        "the allocator counted the rogue's samples: {text}"
    );
    assert!(
        text.contains(&format!("slot is held by pid {}", std::process::id())),
        "the failed restart names the slot's holder: {text}"
    );
    // no M_z on the wheels: without --dyc the left and right torques stay equal
    for (k, t) in torques.iter().enumerate() {
        assert!(
            (t[0] - t[1]).abs() < 5.0 && (t[2] - t[3]).abs() < 5.0,
            "tick {k}: a yaw moment reached the frames: {t:?}"
        );
    }
    assert!(
        back_after_restart_s < 1.0,
        "torque back {back_after_restart_s:.2} s after the dyc's restart (last tick without torque {last_zero} of {}): {text}",
        torques.len()
    );
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn a_hijacked_publisher_slot_reaches_no_frame_and_the_restart_is_retried() {
    hijack("hijack", 0);
}

/// The same with the rogue's seq a million ticks ahead: a refused publisher moves no
/// consumer's sequence (before, the genuine dyc was refused as "seq not increasing" to the
/// end of the run and the wheels got zero torque).
#[test]
fn a_rogue_far_ahead_in_seq_does_not_lock_the_restarted_producer_out() {
    hijack("hijackahead", 1_000_000);
}

/// iceoryx2's files are the stack user's alone: an unprivileged other user (`nobody`) can
/// neither subscribe, publish nor notify on a running stack's topics, cannot list the folder
/// that holds them, open one of them by its name, or see a single name in /dev/shm.
#[test]
fn another_user_can_neither_subscribe_publish_nor_notify() {
    if std::env::var("DDEV_PROBE_PREFIX").is_ok() {
        return; // the probe below, run as nobody
    }
    let has_setpriv = Command::new("setpriv").arg("--version").output().is_ok();
    // SAFETY: getuid(2) has no preconditions.
    if !has_setpriv || unsafe { libc::getuid() } != 0 {
        eprintln!("skipped: needs root and setpriv to run a probe as nobody");
        return;
    }
    let prefix = common::prefix("perm");
    let node = common::node("stack", &prefix);
    let _torque = Pub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD).unwrap();
    let _bus = Sub::<CanFrame>::open(&node, &CAN_BUS).unwrap();
    let root = ddev_runtime::ports::process_root().unwrap();
    let segment = ddev_runtime::ports::management_segments(&root, &prefix)
        .pop()
        .expect("the prefix's management segment");
    let o = Command::new("setpriv")
        .args([
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            "--inh-caps=-all",
        ])
        .arg(std::env::current_exe().unwrap())
        .args(["--exact", "probe_as_another_user", "--nocapture"])
        .env("DDEV_PROBE_PREFIX", &prefix)
        .env("DDEV_PROBE_ROOT", &root)
        .env("DDEV_PROBE_FILE", &segment)
        .output()
        .unwrap();
    let text = common::text(&o);
    assert!(o.status.success(), "the probe ran as nobody: {text}");
    for l in text.lines().filter(|l| l.starts_with("PROBE")) {
        eprintln!("REPORT another user: {l}");
    }
    for what in ["subscribe", "publish", "notify"] {
        assert!(
            text.contains(&format!("PROBE {what}: refused")),
            "nobody could {what}: {text}"
        );
    }
    for what in ["list the folder", "open a file", "node in the folder"] {
        assert!(
            text.contains(&format!("PROBE {what}: refused")),
            "nobody could {what}: {text}"
        );
    }
    assert!(
        text.contains("PROBE /dev/shm: 0 names of the prefix"),
        "{text}"
    );
}

/// Another user cannot keep the stack from starting: as `nobody`, the file iceoryx2 would make
/// first for the run's prefix (its management segment, 16 bytes, 0666) is put in /dev/shm
/// under the name iceoryx2 gives it, and a folder under the name of this user's iceoryx2
/// folder elsewhere; the run starts and runs to its end (its files are in a folder of its own
/// that no one else can name), and a folder of another user where ours should be is named
/// with its owner, never used.
#[test]
fn another_user_cannot_keep_the_stack_from_starting() {
    // SAFETY: getuid(2) has no preconditions.
    let has_setpriv = Command::new("setpriv").arg("--version").output().is_ok();
    if !has_setpriv || unsafe { libc::getuid() } != 0 {
        eprintln!("skipped: needs root and setpriv to act as nobody");
        return;
    }
    let prefix = common::prefix("squat");
    // iceoryx2 0.10's name of a prefix's management segment: the prefix, the hash of "node",
    // the version
    let squat = format!(
        "/dev/shm/{prefix}9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_10_0.global_mgmt"
    );
    let o = Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups"])
        .args([
            "sh",
            "-c",
            &format!("head -c 16 /dev/urandom > {squat} && chmod 0666 {squat}"),
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "nobody made {squat}: {}",
        common::text(&o)
    );
    let out = common::out_dir("squat");
    let o = common::ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "1"],
        &out,
        &prefix,
    )
    .output()
    .unwrap();
    let text = common::text(&o);
    std::fs::remove_file(&squat).ok();
    eprintln!(
        "REPORT squatted prefix: nobody's {squat} in place; ddev run {}",
        o.status
    );
    assert!(
        o.status.success(),
        "the run started beside nobody's file: {text}"
    );
    assert!(
        text.contains("recorded    100 ticks") || text.contains("recorded     "),
        "{text}"
    );
    // a folder of nobody's where this user's folder would be: named, with its owner
    let theirs = common::out_dir("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::os::unix::fs::chown(&theirs, Some(65534), Some(65534)).unwrap();
    let e = ddev_runtime::ports::root::ensure_private(&theirs)
        .unwrap_err()
        .to_string();
    eprintln!("REPORT another user's folder in the way: {e}");
    assert!(e.contains("owned by uid 65534"), "{e}");
    assert!(e.contains(&theirs.display().to_string()), "{e}");
    std::fs::remove_dir_all(&theirs).ok();
    std::fs::remove_dir_all(&out).ok();
}

/// Run by the test above as `nobody`: try each access and say what happened.
#[test]
fn probe_as_another_user() {
    let (Ok(prefix), Ok(root), Ok(file)) = (
        std::env::var("DDEV_PROBE_PREFIX"),
        std::env::var("DDEV_PROBE_ROOT"),
        std::env::var("DDEV_PROBE_FILE"),
    ) else {
        return;
    };
    let verdict = |ok: bool| if ok { "ALLOWED" } else { "refused" };
    let names = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .count();
    println!("PROBE /dev/shm: {names} names of the prefix");
    println!(
        "PROBE list the folder: {}",
        verdict(std::fs::read_dir(&root).is_ok())
    );
    let opened = std::fs::File::open(&file).is_ok()
        || std::fs::OpenOptions::new().write(true).open(&file).is_ok();
    println!("PROBE open a file: {}", verdict(opened));
    let theirs = ddev_runtime::create_node_in(
        "probe",
        &prefix,
        common::events(),
        std::path::Path::new(&root),
    );
    println!(
        "PROBE node in the folder: {}",
        match &theirs {
            Ok(_) => "ALLOWED".to_string(),
            Err(e) => format!("refused ({e})"),
        }
    );
    // a node of its own where it may make one: the topics are not there
    let node = ddev_runtime::create_node_with("probe", &prefix, common::events());
    let Ok(node) = node else {
        for what in ["subscribe", "publish", "notify"] {
            println!("PROBE {what}: refused (no node)");
        }
        return;
    };
    let sub = Sub::<WheelTorqueCmd>::attach(&node, &WHEEL_TORQUE_CMD, 2).is_ok();
    println!("PROBE subscribe: {}", verdict(sub));
    let publ = BareNotifier::open(&node, &CAN_BUS).is_ok();
    println!("PROBE publish: {}", verdict(publ));
    let notify = BareNotifier::open(&node, &WHEEL_TORQUE_CMD).is_ok_and(|n| n.notify().is_ok());
    println!("PROBE notify: {}", verdict(notify));
    drop(node);
    if let Ok(own) = ddev_runtime::ports::root::user_folder() {
        std::fs::remove_dir_all(own).ok();
    }
}

/// Defects 4 and 9: the recorder's CSV, the plant trace and the CAN log all on `/dev/full`:
/// the realtime run goes to its last tick (the control loop never stops), names each file
/// once, counts the failures, and the frames still reach the bus.
#[test]
fn a_full_disk_stops_no_control_and_names_the_file() {
    let out = common::out_dir("full");
    std::fs::create_dir_all(&out).unwrap();
    for f in ["dlc_72kmh_ampc.csv", "plant_trace.csv", "can.log"] {
        let _ = std::fs::remove_file(out.join(f));
        std::os::unix::fs::symlink("/dev/full", out.join(f)).unwrap();
    }
    let prefix = common::prefix("full");
    let o = common::ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "1"],
        &out,
        &prefix,
    )
    .output()
    .unwrap();
    let text = common::text(&o);
    for l in text
        .lines()
        .filter(|l| l.contains("recorded") || l.contains("INCOMPLETE") || l.starts_with("error"))
    {
        eprintln!("REPORT full disk: {}", l.trim());
    }
    eprintln!(
        "REPORT full disk: bridge accepted {} commands; can_log_write_failures {}; plant_trace_write_failures {}",
        common::extra(&text, "can-bridge", ExitCounter::Accepted.name()),
        common::extra(&text, "can-bridge", ExitCounter::CanLogWriteFailures.name()),
        common::extra(&text, "plant", ExitCounter::PlantTraceWriteFailures.name())
    );
    assert!(
        !o.status.success(),
        "an incomplete recording is an error at the end"
    );
    // every tick ran (a tick whose messages came late under load counts as incomplete)
    let seen: u64 = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("recorded"))
        .map(|r| {
            let n: Vec<u64> = r
                .split(|c: char| !c.is_ascii_digit())
                .filter_map(|w| w.parse().ok())
                .collect();
            n[0] + n[1]
        })
        .unwrap_or(0);
    assert_eq!(seen, 100, "every tick ran and was seen: {text}");
    assert!(
        text.contains("dlc_72kmh_ampc.csv: No space left on device"),
        "{text}"
    );
    // a device where a node's file goes is refused (written only to a regular file), and
    // counted as every failed write is
    assert!(
        text.contains("plant_trace.csv: not a regular file (a character device)"),
        "{text}"
    );
    assert!(
        text.contains("can.log: not a regular file (a character device)"),
        "{text}"
    );
    assert!(
        common::extra(&text, "plant", ExitCounter::PlantTraceWriteFailures.name()) >= 99,
        "{text}"
    );
    assert!(
        common::extra(&text, "can-bridge", ExitCounter::CanLogWriteFailures.name()) >= 490,
        "{text}"
    );
    assert!(
        common::extra(&text, "can-bridge", ExitCounter::Accepted.name()) >= 95,
        "{text}"
    );
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 9: the CAN log and the plant trace are on disk within a tick: after a SIGKILL of the
/// whole run the files hold the frames and rows up to the kill, in whole lines; in realtime
/// the CAN log's stamps are the send times (CLOCK_MONOTONIC), strictly increasing per tick.
#[test]
fn logs_are_whole_and_current_after_a_sigkill_and_never_go_backwards() {
    let out = common::out_dir("sigkill");
    let prefix = common::prefix("sigkill");
    let mut run = common::ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--duration",
            "30",
            "--fault",
            "kill:plant@1.0",
        ],
        &out,
        &prefix,
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    // kill once 2.5 s of ticks are on disk (not after a fixed wall time: a loaded machine
    // starts the processes later), at most 30 s on
    let trace_path = out.join("plant_trace.csv");
    let rows_on_disk =
        || std::fs::read_to_string(&trace_path).map_or(0, |t| t.lines().count().saturating_sub(1));
    let wall = Instant::now();
    while rows_on_disk() < 250 && wall.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let seen = rows_on_disk();
    // SAFETY: kill(2) on our child.
    unsafe { libc::kill(run.id() as i32, libc::SIGKILL) };
    run.wait().unwrap();
    let wall = Instant::now();
    // every node follows its supervisor (PR_SET_PDEATHSIG)
    while !common::leftovers(&prefix)
        .iter()
        .all(|n| n.ends_with(".global_mgmt"))
        && wall.elapsed() < Duration::from_secs(5)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    let ps = Command::new("pgrep").args(["-f", &prefix]).output();
    if let Ok(ps) = ps {
        assert!(
            String::from_utf8_lossy(&ps.stdout).trim().is_empty(),
            "nodes left running after kill -9 of ddev run"
        );
    }
    let trace = std::fs::read_to_string(out.join("plant_trace.csv")).unwrap();
    let rows = trace.lines().count() - 1;
    assert!(trace.ends_with('\n'), "whole rows only");
    assert!(seen >= 250, "2.5 s of 10 ms ticks within 30 s: {seen} rows");
    assert!(
        rows >= seen,
        "rows on disk before the kill lost: {rows} < {seen}"
    );
    let log = std::fs::read_to_string(out.join("can.log")).unwrap();
    assert!(log.ends_with('\n'));
    let mut last = 0.0;
    let mut lines = 0;
    for (i, l) in log.lines().enumerate() {
        let (t, _, _) = parse_line(l, i + 1).unwrap();
        assert!(
            t >= last,
            "line {}: {t} after {last}: the stamps went backwards",
            i + 1
        );
        last = t;
        lines += 1;
    }
    assert!(lines >= 5 * 250, "{lines} frames on disk");
    eprintln!(
        "REPORT killed supervisor: kill -9 of ddev run at 3 s: no node left running; plant_trace.csv {rows} whole rows, can.log {lines} frames, stamps never backwards"
    );
    // what the killed run left for a next run of its prefix to sweep
    common::sweep(&prefix);
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 7: SIGTERM in the first moments of a run (while the nodes start) is a clean stop:
/// no node left running, no file of the prefix left, not the default action (exit 143).
/// Three moments: 30 ms (before any node), 300 ms (among the controllers), and while the
/// last controller (ampc) comes up — the run then opens its recorder before it sees the
/// signal at the plant's start, and the recorder's node must be gone before the run's files
/// are swept (it was not: its node and 27 service tags were left, under load).
#[test]
fn an_early_sigterm_stops_everything_cleanly() {
    for (tag, delay_ms, after_log) in [
        ("early30", 30, None),
        ("early300", 300, None),
        ("earlyampc", 0, Some("ampc.log")),
    ] {
        let out = common::out_dir(tag);
        let prefix = common::prefix(tag);
        let run = common::ddev_run(
            &["configs/deploy/realtime.toml", "--duration", "30"],
            &out,
            &prefix,
        )
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        if let Some(log) = after_log {
            let waiting = std::time::Instant::now();
            while !out.join(log).exists() {
                assert!(waiting.elapsed() < Duration::from_secs(60), "no {log}");
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        // SAFETY: kill(2) on our child.
        unsafe { libc::kill(run.id() as i32, libc::SIGTERM) };
        let signalled = std::time::Instant::now();
        let o = run.wait_with_output().unwrap();
        eprintln!(
            "REPORT early SIGTERM ({tag}): exit {:?} {:.2} s after the signal: {}",
            o.status.code(),
            signalled.elapsed().as_secs_f64(),
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        );
        assert_ne!(
            o.status.code(),
            Some(143),
            "the default action ran: no handler"
        );
        assert_eq!(o.status.code(), Some(1), "{}", common::text(&o));
        let ps = Command::new("pgrep").args(["-f", &prefix]).output();
        if let Ok(ps) = ps {
            assert!(String::from_utf8_lossy(&ps.stdout).trim().is_empty());
        }
        assert_eq!(common::leftovers(&prefix), Vec::<String>::new());
        std::fs::remove_dir_all(&out).ok();
    }
}

/// Defect 8: every flag's range is checked before anything starts: the error names the flag
/// (`field = value: allowed: …`), and nothing of the run is left in /dev/shm.
#[test]
fn bad_flags_are_refused_up_front_naming_the_flag() {
    let cases: [(&[&str], &str); 6] = [
        (
            &["--duration", "0.001"],
            "--duration = 0.001: allowed: [0.01, 86400] s",
        ),
        (&["--duration", "1e300"], "--duration = 1e300: allowed:"),
        (&["--period-ms", "0"], "--period-ms = 0: allowed: 1..=1000"),
        (
            &["--prefix", "a/b"],
            "--prefix = \"a/b\": allowed: 1 to 40 characters",
        ),
        (&["--prefix", ""], "--prefix = \"\": allowed:"),
        (&["--prefix", &"x".repeat(300)], "--prefix = \"xxxx"),
    ];
    for (i, (args, expected)) in cases.iter().enumerate() {
        let out = common::out_dir(&format!("flag{i}"));
        let prefix = common::prefix(&format!("flag{i}"));
        let mut c = Command::new(env!("CARGO_BIN_EXE_ddev"));
        c.arg("run")
            .args(*args)
            .arg("--out")
            .arg(&out)
            .current_dir(common::root());
        if !args.contains(&"--prefix") {
            c.args(["--prefix", &prefix]);
        }
        let o = c.output().unwrap();
        let text = common::text(&o);
        eprintln!(
            "REPORT bad flag {args:?}: {}",
            text.trim().chars().take(150).collect::<String>()
        );
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(text.contains(expected), "{args:?}: {text}");
        assert_eq!(text.trim().lines().count(), 1, "one line: {text}");
        assert_eq!(common::leftovers(&prefix), Vec::<String>::new(), "{args:?}");
        std::fs::remove_dir_all(&out).ok();
    }
}

/// Defect 8: huge supervision values in a topology are refused when it is read (before:
/// `restart_delay_ms = 1e11` hung `ddev run` in a sleep, deaf to SIGTERM).
#[test]
fn huge_supervision_values_are_refused() {
    let text =
        std::fs::read_to_string(common::root().join("configs/deploy/realtime.toml")).unwrap();
    for (from, to, expected) in [
        (
            "restart_delay_ms = 100",
            "restart_delay_ms = 100000000000",
            "supervision.restart_delay_ms = 100000000000: allowed: 0..=60000",
        ),
        (
            "stop_timeout_ms = 2000",
            "stop_timeout_ms = 18446744073709551615",
            "supervision.stop_timeout_ms = 18446744073709551615: allowed: 1..=60000",
        ),
        (
            "deadline_tolerance_ms = 2.0",
            "deadline_tolerance_ms = 1e300",
            "deadline_tolerance_ms = 1e300: allowed: (0, 1000]",
        ),
    ] {
        let out = common::out_dir("huge");
        std::fs::create_dir_all(&out).unwrap();
        let topo = out.join("huge.toml");
        std::fs::write(&topo, text.replace(from, to)).unwrap();
        let started = Instant::now();
        let o = common::ddev_run(&[topo.to_str().unwrap()], &out, &common::prefix("huge"))
            .output()
            .unwrap();
        let t = common::text(&o);
        eprintln!(
            "REPORT huge value `{to}`: refused in {:.2} s: {}",
            started.elapsed().as_secs_f64(),
            t.trim().chars().take(200).collect::<String>()
        );
        assert!(!o.status.success());
        assert!(t.contains(expected), "{t}");
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "refused, not slept"
        );
        std::fs::remove_dir_all(&out).ok();
    }
}

/// Defect 8: two runs on one `--out` folder: the second is refused while the first runs.
#[test]
fn a_second_run_on_the_same_out_folder_is_refused() {
    let out = common::out_dir("twice");
    let prefix = common::prefix("twice1");
    let mut first = common::ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "3"],
        &out,
        &prefix,
    )
    .stdout(Stdio::null())
    .stderr(Stdio::null())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let o = common::ddev_run(&["--duration", "1"], &out, &common::prefix("twice2"))
        .output()
        .unwrap();
    let text = common::text(&o);
    first.kill().ok();
    first.wait().unwrap();
    assert!(!o.status.success());
    assert!(
        text.contains("another run is using this folder (pid"),
        "{text}"
    );
    // the killed run's nodes follow it (PR_SET_PDEATHSIG); its files stay for a next run of
    // the prefix to sweep, which this test is not
    std::thread::sleep(Duration::from_millis(500));
    common::sweep(&prefix);
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 8: a compare variant's label names files under --out: one that would leave it is
/// refused when the experiment is read.
#[test]
fn a_compare_label_cannot_leave_the_out_folder() {
    let out = common::out_dir("label");
    std::fs::create_dir_all(&out).unwrap();
    let exp = std::fs::read_to_string(common::root().join("configs/experiments/tab3.toml"))
        .unwrap()
        .replacen("label = \"ltv_mpc\"", "label = \"../../x\"", 1);
    let file = out.join("exp.toml");
    std::fs::write(&file, exp).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .arg("compare")
        .arg(&file)
        .arg("--out")
        .arg(out.join("cmp"))
        .current_dir(common::root())
        .output()
        .unwrap();
    let text = common::text(&o);
    assert!(!o.status.success());
    assert!(
        text.contains("variant.label = \"../../x\": allowed: 1 to 64 characters"),
        "{text}"
    );
    assert!(!out.join("x.csv").exists() && !out.parent().unwrap().join("x.csv").exists());
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 5, end to end: the bridge is killed mid lane change (δ ≠ 0) and restarted by the
/// supervisor; in the CAN log the restarted bridge's first steering command continues from
/// the wheel (the ECU's reported angle), within one rate-limit step plus the actuator's lag —
/// not a jump to 0 rad.
#[test]
fn a_restarted_bridge_does_not_step_the_steering() {
    let out = common::out_dir("bridge_restart");
    let prefix = common::prefix("bridge_restart");
    let o = common::ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--duration",
            "4",
            "--fault",
            "kill:can-bridge@2.3",
        ],
        &out,
        &prefix,
    )
    .output()
    .unwrap();
    let text = common::text(&o);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("restarted can-bridge"), "{text}");
    let codec = VehicleCodec::ddev().unwrap();
    let log = std::fs::read_to_string(out.join("can.log")).unwrap();
    let deltas: Vec<f64> = log
        .lines()
        .enumerate()
        .filter_map(|(i, l)| {
            let (_, _, f) = parse_line(l, i + 1).unwrap();
            // an enabled frame only: a disabled one (the restarted bridge before the ECU has
            // reported the wheel's angle) the ECU holds against, whatever angle it carries
            match codec.decode_cmd(&f) {
                Some((CommandKind::Steering, d, true)) => Some(d),
                _ => None,
            }
        })
        .collect();
    let (at, jump) = deltas
        .windows(2)
        .enumerate()
        .map(|(i, w)| (i, (w[1] - w[0]).abs()))
        .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    let bridge: ddev_can::BridgeFile =
        ddev_vehicle::config::load_toml(&common::root().join("configs/can/bridge.toml")).unwrap();
    let step = bridge.delta_rate_max_radps * 0.01;
    eprintln!(
        "REPORT restarted bridge: largest steering step between two frames: {jump:.4} rad at frame {at} (rate step {step:.4} rad); around it: {:?}",
        &deltas[at.saturating_sub(2)..(at + 3).min(deltas.len())]
    );
    assert!(
        jump <= 2.0 * step + 2e-4,
        "a {jump:.4} rad step at steering frame {at}: {:?}",
        &deltas[at.saturating_sub(3)..(at + 3).min(deltas.len())]
    );
    std::fs::remove_dir_all(&out).ok();
}

/// Defect 7: a run that fails to start (here the vcan topology on a kernel without CAN: the
/// bridge cannot open `vcan0`) leaves nothing of its prefix behind, the management segment
/// included.
#[test]
fn a_failed_start_leaves_no_file_behind() {
    let out = common::out_dir("failed_start");
    let prefix = common::prefix("failed_start");
    let o = common::ddev_run(
        &["configs/deploy/vcan.toml", "--duration", "1"],
        &out,
        &prefix,
    )
    .output()
    .unwrap();
    let text = common::text(&o);
    if o.status.success() {
        eprintln!("skipped: this machine has vcan0 ({text})");
        return;
    }
    assert!(text.contains("node can-bridge did not start"), "{text}");
    eprintln!(
        "REPORT failed start: {}",
        text.trim().lines().last().unwrap_or("")
    );
    assert_eq!(common::leftovers(&prefix), Vec::<String>::new());
    std::fs::remove_dir_all(&out).ok();
}

/// A run's folder is private by default: the folder 0750, every file 0640 (a vehicle's logs,
/// configs and recordings are nobody else's), also where an earlier run left it open;
/// `--umask 022` opens it.
#[test]
fn a_runs_folder_is_private_unless_told_otherwise() {
    use std::os::unix::fs::PermissionsExt;
    let out = common::out_dir("private");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o777)).unwrap();
    std::fs::write(out.join("can.log"), "").unwrap();
    std::fs::set_permissions(out.join("can.log"), std::fs::Permissions::from_mode(0o666)).unwrap();
    let modes = |out: &Path| {
        let mut m: Vec<(String, u32)> = std::fs::read_dir(out)
            .unwrap()
            .flatten()
            .filter(|e| e.file_type().is_ok_and(|t| !t.is_symlink()))
            .map(|e| {
                let mode = e.metadata().unwrap().permissions().mode() & 0o777;
                (e.file_name().to_string_lossy().to_string(), mode)
            })
            .collect();
        m.push((
            ".".into(),
            std::fs::metadata(out).unwrap().permissions().mode() & 0o777,
        ));
        m
    };
    let prefix = common::prefix("private");
    let o = common::ddev_run(&["--duration", "0.2"], &out, &prefix)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", common::text(&o));
    let private = modes(&out);
    eprintln!("REPORT run folder modes: {private:?}");
    for (name, mode) in &private {
        assert_eq!(mode & 0o027, 0, "{name}: {mode:o}");
    }
    assert!(
        private.iter().any(|(n, m)| n == "run.toml" && *m == 0o640),
        "{private:?}"
    );
    assert!(
        private.iter().any(|(n, m)| n == "." && *m == 0o750),
        "{private:?}"
    );
    assert!(
        private.iter().any(|(n, m)| n == "can.log" && *m == 0o640),
        "{private:?}"
    );
    let open = common::out_dir("shared");
    let o = common::ddev_run(&["--duration", "0.2", "--umask", "022"], &open, &prefix)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", common::text(&o));
    let shared = modes(&open);
    assert!(
        shared.iter().any(|(n, m)| n == "run.toml" && *m == 0o644),
        "--umask 022 opens what the run makes: {shared:?}"
    );
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&open).ok();
}

/// A node stopped (SIGSTOP) across the end of the run: the supervisor continues it with its
/// SIGTERM, so it stops cleanly, and the run's report is printed whole.
#[test]
fn a_node_stopped_across_the_end_of_the_run_stops_cleanly_and_the_report_is_printed() {
    let (out, p) = (common::out_dir("stopend"), common::prefix("stopend"));
    let start = std::time::Instant::now();
    let o = common::ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--dyc",
            "--duration",
            "2",
            "--fault",
            "stop:dyc@1.8+5",
        ],
        &out,
        &p,
    )
    .output()
    .unwrap();
    let took = start.elapsed();
    let text = common::text(&o);
    eprintln!(
        "REPORT dyc stopped across the end: exit {:?} after {:.1} s; {}",
        o.status.code(),
        took.as_secs_f64(),
        text.lines()
            .find(|l| l.trim_start().starts_with("dyc ") && l.contains(" ticks "))
            .unwrap_or("(no dyc line)")
            .trim()
    );
    assert!(!text.contains("nodes failed"), "{text}");
    for node in ["plant", "ampc", "dyc", "allocator", "can-bridge"] {
        assert!(
            text.lines()
                .any(|l| l.trim_start().starts_with(node) && l.contains(" ticks ")),
            "{node}'s row: {text}"
        );
    }
    assert!(took < std::time::Duration::from_secs(10), "{took:?}");
    assert!(
        common::leftovers(&p).is_empty(),
        "{:?}",
        common::leftovers(&p)
    );
    std::fs::remove_dir_all(&out).ok();
}

/// A run whose supervisor is in a PID namespace of its own (`unshare -pf`, as a container that
/// shares /dev/shm): its PID there names another process here, yet `ddev clean` beside it
/// leaves its iceoryx2 folder alone (the supervisor holds the lock on the folder's owner
/// file), and the run ends well.
#[test]
fn ddev_clean_leaves_a_live_run_in_another_pid_namespace_alone() {
    let (out, p) = (common::out_dir("pidns"), common::prefix("pidns"));
    let child = Command::new("unshare")
        .args(["-pf", "--mount-proc"])
        .arg(env!("CARGO_BIN_EXE_ddev"))
        .args([
            "run",
            "configs/deploy/realtime.toml",
            "--duration",
            "3",
            "--out",
        ])
        .arg(&out)
        .args(["--prefix", &p])
        .current_dir(common::root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let Ok(child) = child else {
        eprintln!("skipped: no unshare(1)");
        return;
    };
    let start = Instant::now();
    let folder = loop {
        let found = ddev_runtime::ports::root::find_prefix(&p, &[]);
        if let Some(f) = found {
            break f;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the run never began"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(500));
    let clean = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .arg("clean")
        .output()
        .unwrap();
    let clean_text = common::text(&clean);
    let kept = folder.exists();
    let owner = std::fs::read_to_string(folder.join(".owner")).unwrap_or_default();
    let o = child.wait_with_output().unwrap();
    let text = common::text(&o);
    eprintln!(
        "REPORT a run in another PID namespace: ddev clean beside it: {}; its folder {} (owner file then: {:?}); run exit {:?}",
        clean_text.lines().last().unwrap_or("").trim(),
        if kept { "kept" } else { "REMOVED" },
        owner.trim(),
        o.status.code()
    );
    assert!(kept, "ddev clean removed a live run's folder: {clean_text}");
    assert!(o.status.success(), "{text}");
    std::fs::remove_dir_all(&out).ok();
}
