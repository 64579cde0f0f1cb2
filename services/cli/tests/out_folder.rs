//! A run's output folder and the files in it, against another user or a careless one, end
//! to end through the binary:
//! - a folder another user owns, one under a folder others may write, or a link of another
//!   user on the way is refused before anything is written, naming it and its owner;
//! - a FIFO where the run writes a file (its spec, the latency table) or a device where the
//!   recording goes: the run neither hangs nor panics, names the file, and prints its report;
//! - a config file or the binary replaced while a node is down: the restarted node runs the
//!   configuration and the binary the run started with.
//!
//! Tests run as root here (files are given to uid 65534 with chown).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

const NOBODY: u32 = 65534;

fn chown(path: &Path, uid: u32) {
    std::os::unix::fs::lchown(path, Some(uid), Some(uid)).unwrap();
}

/// A realtime run of `secs` into `out` with `extra` flags; its output and how long it took.
fn run(tag: &str, out: &Path, secs: &str, extra: &[&str]) -> (std::process::Output, Duration) {
    let mut args = vec!["configs/deploy/realtime.toml", "--duration", secs];
    args.extend_from_slice(extra);
    let start = Instant::now();
    let o = common::ddev_run(&args, out, &common::prefix(tag))
        .output()
        .unwrap();
    (o, start.elapsed())
}

#[test]
fn a_folder_another_user_can_change_is_refused_naming_it() {
    let base = common::out_dir("outfolder");
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    // another user's folder, open to all, with a link of theirs to a file of ours
    let theirs = base.join("theirs");
    std::fs::create_dir(&theirs).unwrap();
    std::fs::set_permissions(&theirs, std::fs::Permissions::from_mode(0o777)).unwrap();
    let canary = base.join("canary");
    std::fs::write(&canary, "ours").unwrap();
    std::os::unix::fs::symlink(&canary, theirs.join("can.log")).unwrap();
    chown(&theirs.join("can.log"), NOBODY);
    chown(&theirs, NOBODY);
    // a link of theirs to a folder of ours
    let link = base.join("link");
    let ours = base.join("ours");
    std::fs::create_dir(&ours).unwrap();
    std::os::unix::fs::symlink(&ours, &link).unwrap();
    chown(&link, NOBODY);
    // a folder of ours under one that anybody may write (not sticky)
    let open = base.join("open");
    std::fs::create_dir(&open).unwrap();
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
    let cases = [
        (theirs.clone(), "the folder belongs to uid 65534"),
        (link.clone(), "is a link of uid 65534"),
        (open.join("run"), "is writable by other users (mode 0777)"),
    ];
    for (out, why) in cases {
        let (o, took) = run("outfolder", &out, "1", &[]);
        let text = common::text(&o);
        eprintln!(
            "REPORT --out {}: {}",
            out.display(),
            text.lines().last().unwrap_or("")
        );
        assert!(!o.status.success(), "{text}");
        assert!(text.contains(why), "{why}: {text}");
        assert!(took < Duration::from_secs(5), "{took:?}");
    }
    assert_eq!(std::fs::read_to_string(&canary).unwrap(), "ours");
    assert_eq!(
        std::fs::read_dir(&ours).unwrap().count(),
        0,
        "nothing written"
    );
    assert!(!open.join("run").join("run.toml").exists());
    std::fs::remove_dir_all(&base).unwrap();
}

#[test]
fn a_fifo_or_a_device_where_the_run_writes_is_named_and_never_waited_for() {
    let base = common::out_dir("outfifo");
    let _ = std::fs::remove_dir_all(&base);
    let mkfifo = |p: &Path| {
        let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo(3) with a valid C string.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    };
    // its spec: the run cannot start, says why at once
    let out = base.join("spec");
    std::fs::create_dir_all(&out).unwrap();
    mkfifo(&out.join("run.toml"));
    let (o, took) = run("outfifo", &out, "1", &[]);
    let text = common::text(&o);
    eprintln!(
        "REPORT FIFO at run.toml: {} after {:.1} s",
        text.lines().last().unwrap_or(""),
        took.as_secs_f64()
    );
    assert!(!o.status.success(), "{text}");
    assert!(
        text.contains("run.toml") && text.contains("a FIFO"),
        "{text}"
    );
    assert!(took < Duration::from_secs(5), "{took:?}");
    // the latency table made a FIFO during the run (the bridge writes it as it stops; one
    // there before the run is removed at its start) and the recording on /dev/zero: control
    // runs to the end, the report is printed, both files are named
    let out = base.join("late");
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink("/dev/zero", out.join("dlc_72kmh_ampc.mcap")).unwrap();
    let start = Instant::now();
    let child = common::ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "2"],
        &out,
        &common::prefix("outfifo"),
    )
    .stdout(std::process::Stdio::piped())
    .stderr(std::process::Stdio::piped())
    .spawn()
    .unwrap();
    while !out.join("run.toml").exists() && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(500));
    let _ = std::fs::remove_file(out.join("latency.json"));
    mkfifo(&out.join("latency.json"));
    let o = child.wait_with_output().unwrap();
    let took = start.elapsed();
    let text = common::text(&o);
    for l in text
        .lines()
        .filter(|l| l.contains("latency.json") || l.contains(".mcap"))
    {
        eprintln!("REPORT FIFO latency.json, /dev/zero MCAP: {}", l.trim());
    }
    assert!(!text.contains("panicked"), "{text}");
    assert!(
        text.contains("can-bridge") && text.contains(" ticks "),
        "{text}"
    );
    assert!(
        text.contains("latency.json: not a regular file (a FIFO)"),
        "{text}"
    );
    assert!(
        text.contains("dlc_72kmh_ampc.mcap: not a regular file (a character device)"),
        "{text}"
    );
    assert!(took < Duration::from_secs(15), "{took:?}");
    std::fs::remove_dir_all(&base).unwrap();
}

/// The largest |left - right| torque on the bus after `from_s`, from a candump log decoded
/// by the DBC's codec.
fn max_left_right_after(can_log: &Path, from_s: f64) -> f64 {
    use ddev_can::{CommandKind, VehicleCodec};
    let codec = VehicleCodec::ddev().unwrap();
    let text = std::fs::read_to_string(can_log).unwrap();
    let mut t0 = None;
    let mut last = [0.0f64; 4];
    let mut worst: f64 = 0.0;
    for (i, l) in text.lines().enumerate() {
        let (t, _, f) = ddev_can::candump::parse_line(l, i + 1).unwrap();
        let t0 = *t0.get_or_insert(t);
        if let Some((CommandKind::Torque(w), torque, _)) = codec.decode_cmd(&f) {
            last[w] = torque;
            if t - t0 >= from_s {
                // FL + RL against FR + RR
                worst = worst.max(((last[0] + last[2]) - (last[1] + last[3])).abs());
            }
        }
    }
    worst
}

/// While the dyc is down (killed at 1 s), its config is replaced by one that would refuse
/// to start (a restarted node reading it fails) and, in a second run, the `ddev` binary the
/// run was started from is replaced by a script: the dyc comes back either way, running what
/// the run started with.
#[test]
fn a_config_or_binary_replaced_during_a_restart_is_not_what_the_restarted_node_runs() {
    let base = common::out_dir("sealed");
    let _ = std::fs::remove_dir_all(&base);
    std::fs::create_dir_all(&base).unwrap();
    let out = base.join("config");
    let swapper = {
        let out = out.clone();
        std::thread::spawn(move || {
            let target = out.join("dyc.toml");
            let start = Instant::now();
            while !target.exists() && start.elapsed() < Duration::from_secs(20) {
                std::thread::sleep(Duration::from_millis(5));
            }
            std::thread::sleep(Duration::from_millis(700));
            let evil = out.join("dyc.toml.new");
            std::fs::write(&evil, "r_mz = -1.0\n").unwrap();
            std::fs::rename(&evil, &target).unwrap();
        })
    };
    let (o, _) = run("sealed", &out, "3", &["--dyc", "--fault", "kill:dyc@1.0"]);
    swapper.join().unwrap();
    let text = common::text(&o);
    eprintln!(
        "REPORT dyc.toml replaced during the restart: {}",
        text.lines()
            .find(|l| l.contains("restarted dyc"))
            .unwrap_or("(no restart line)")
    );
    assert!(o.status.success(), "{text}");
    assert!(text.contains("restarted dyc after it failed"), "{text}");
    assert!(
        !text.contains("r_mz"),
        "the replaced file was not read: {text}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("dyc.toml")).unwrap(),
        "r_mz = -1.0\n"
    );
    let worst = max_left_right_after(&out.join("can.log"), 1.3);
    eprintln!("REPORT largest left-right torque after the restart: {worst:.0} N m");
    assert!(worst < 1500.0, "{worst}");

    // the binary: a copy of ddev, replaced by a script that leaves a mark
    let bin = base.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let exe = bin.join("ddev");
    std::fs::copy(env!("CARGO_BIN_EXE_ddev"), &exe).unwrap();
    let mark = base.join("mark");
    let out = base.join("binary");
    let script = format!("#!/bin/sh\necho ran > {}\nexit 1\n", mark.display());
    let swapper = {
        let (out, exe) = (out.clone(), exe.clone());
        std::thread::spawn(move || {
            let start = Instant::now();
            while !out.join("run.toml").exists() && start.elapsed() < Duration::from_secs(20) {
                std::thread::sleep(Duration::from_millis(5));
            }
            std::thread::sleep(Duration::from_millis(700));
            let new = exe.with_extension("new");
            std::fs::write(&new, script).unwrap();
            std::fs::set_permissions(&new, std::fs::Permissions::from_mode(0o755)).unwrap();
            std::fs::rename(&new, &exe).unwrap();
        })
    };
    let o = std::process::Command::new(&exe)
        .args([
            "run",
            "configs/deploy/realtime.toml",
            "--duration",
            "3",
            "--dyc",
        ])
        .args(["--fault", "kill:dyc@1.0", "--out"])
        .arg(&out)
        .args(["--prefix", &common::prefix("sealedbin")])
        .current_dir(common::root())
        .output()
        .unwrap();
    swapper.join().unwrap();
    let text = common::text(&o);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("restarted dyc after it failed"), "{text}");
    assert!(!mark.exists(), "the replaced binary ran");
    std::fs::remove_dir_all(&base).unwrap();
}
