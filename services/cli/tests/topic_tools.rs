//! `ddev echo` and `ddev hz` against a running realtime stack: decoded samples of
//! consecutive ticks (whole, or the fields asked for), the rate of a 100 Hz topic; clear
//! errors for an unknown topic or field and when no run is there, and nothing left behind.

#![allow(clippy::unwrap_used)]

mod common;

use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;

fn ddev(args: &[&str], out: &std::path::Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn echo_and_hz_read_a_running_realtime_stack() {
    let (out, p) = (out_dir("echo"), prefix("echo"));
    let child = ddev_run(
        &["configs/deploy/realtime.toml", "--dyc", "--duration", "5"],
        &out,
        &p,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // whole samples: the state's JSON, ticks consecutive
    let o = ddev(&["echo", "plant/vehicle_state", "--count", "20"], &out);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let lines: Vec<serde_json::Value> = String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 20, "{t}");
    let seqs: Vec<u64> = lines
        .iter()
        .map(|j| j["header"]["seq"].as_u64().unwrap())
        .collect();
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
    let vx = lines[0]["state"]["vx_mps"].as_f64().unwrap();
    assert!((15.0..25.0).contains(&vx), "the 72 km/h run: {vx}");
    // the fields asked for, keyed by their paths, nothing else
    let o = ddev(
        &[
            "echo",
            "ddev/allocator/wheel_torque_cmd",
            "--count",
            "3",
            "--fields",
            "header.seq,torque_nm",
        ],
        &out,
    );
    assert!(o.status.success(), "{}", text(&o));
    let first: serde_json::Value =
        serde_json::from_str(String::from_utf8(o.stdout).unwrap().lines().next().unwrap()).unwrap();
    let keys: Vec<&String> = first.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["header.seq", "torque_nm"], "{first}");
    assert_eq!(first["torque_nm"].as_array().unwrap().len(), 4);
    // a field that is not there: the error lists the fields
    let o = ddev(&["echo", "ampc/steering_cmd", "--fields", "nope"], &out);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("--fields nope: not in") && text(&o).contains("delta_rad"));
    // the rate of the AMPC's command: two windows of about 100 Hz, no seq gaps
    let o = ddev(&["hz", "ampc/steering_cmd", "--count", "2"], &out);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let rows: Vec<&str> = t.lines().filter(|l| l.contains(" Hz ")).collect();
    assert_eq!(rows.len(), 2, "{t}");
    for row in rows {
        let hz: f64 = row.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert!((70.0..=130.0).contains(&hz), "{row}");
        assert!(row.contains("period ms: mean"), "{row}");
    }
    let run = child.wait_with_output().unwrap();
    assert!(run.status.success(), "{}", text(&run));
    // after the run: the tools say there is no run and leave nothing of the prefix
    let o = ddev(&["echo", "ampc/steering_cmd"], &out);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("its run has ended"), "{}", text(&o));
    let o = ddev(&["hz", "nonsense"], &out);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("no such topic; the topics: ddev/sensors/imu"));
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
    std::fs::remove_dir_all(&out).ok();
}

/// Observers past the topic's subscriber slots: the one that finds them all taken says so,
/// with how many the topic has and how many are for observers, not "no run there".
#[test]
fn an_observer_past_the_topics_slots_is_told_why() {
    let (out, p) = (out_dir("slots"), prefix("slots"));
    let child = ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "8"],
        &out,
        &p,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let mut echoes = Vec::new();
    let mut refused = None;
    for _ in 0..10 {
        let mut c = Command::new(env!("CARGO_BIN_EXE_ddev"))
            .args(["echo", "ddev/ampc/steering_cmd", "--timeout", "20", "--out"])
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(300));
        if let Some(status) = c.try_wait().unwrap() {
            let mut err = String::new();
            use std::io::Read;
            c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
            refused = Some((status, err, echoes.len()));
            break;
        }
        echoes.push(c);
    }
    for mut c in echoes {
        c.kill().ok();
        c.wait().ok();
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let (status, err, running) = refused.expect("an observer was refused");
    eprintln!("REPORT observer {} refused: {}", running + 1, err.trim());
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("subscriber slots of the topic are taken"),
        "{err}"
    );
    assert!(
        err.contains("for observers (ddev echo, hz, monitor)"),
        "{err}"
    );
    assert!(!err.contains("no run under this prefix"), "{err}");
    assert!(running >= 1, "some observers were let in: {err}");
    std::fs::remove_dir_all(&out).ok();
}
