//! `ddev record` (the systemd recorder) on its own: its limits are checked before it
//! subscribes to anything, and short of disk space it writes nothing and counts what it did
//! not record. (Its unit, rotation and deletion within the total run in systemd_deploy.rs.)

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use ddev_runtime::Pub;
use ddev_stack::spec::Recording;
use ddev_types::{Header, VEHICLE_STATE, VehicleState};

fn spec_with(tag: &str, recording: Option<Recording>) -> (PathBuf, PathBuf) {
    let out = common::out_dir(tag);
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let spec = ddev_stack::RunSpec {
        recording,
        ..common::realtime_spec(tag, &out, 100)
    };
    (common::write_spec(&spec, &out), out)
}

fn limits(dir: &Path, min_free_mib: f64) -> Recording {
    Recording {
        dir: dir.to_path_buf(),
        max_file_mib: 1.0,
        max_total_mib: 4.0,
        min_free_mib,
        foxglove: None,
    }
}

fn record(spec: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["record", "--spec"])
        .arg(spec)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_missing_table_or_a_bad_limit_is_refused_before_anything_starts() {
    let (spec, out) = spec_with("recnone", None);
    let o = record(&spec, &[]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no [recording] table"), "{err}");

    let (spec, _) = spec_with("recbad", Some(limits(&out.join("r"), 1.0)));
    for (flags, field) in [
        (["--max-file-mib", "1e300"], "recording.max_file_mib"),
        (["--max-total-mib", "1.5"], "recording.max_total_mib"),
        (["--foxglove", "localhost"], "recording.foxglove"),
    ] {
        let o = record(&spec, &flags);
        assert_eq!(o.status.code(), Some(1), "{flags:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(field), "{flags:?}: {err}");
        assert!(err.contains("allowed:"), "{err}");
    }
    // the live view's port in use: refused before the folder is made or a topic subscribed
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let o = record(&spec, &["--foxglove", &addr]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("--foxglove {addr}: cannot listen")),
        "{err}"
    );
    assert!(
        !out.join("r").exists(),
        "nothing made before the limits were checked"
    );
}

/// A deadline-miss log line of tick `tick`, as a node appends it.
fn miss_line(tick: u64) -> String {
    format!(
        "{{\"node\":\"dyc\",\"tick\":{tick},\"what\":\"state\",\"budget_us\":12000.0,\
         \"actual_us\":15000.0,\"cause\":\"late input\",\"t_ns\":1}}\n"
    )
}

/// 100 states at 100 Hz into a recorder (and two deadline misses logged at the 50th), then
/// SIGTERM: its last stderr lines.
fn record_states(spec: &Path, prefix: &str, log: &Path) -> String {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["record", "--spec"])
        .arg(spec)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(c.stderr.take().unwrap());
    let mut first = String::new();
    err.read_line(&mut first).unwrap();
    assert!(first.contains("topics of"), "{first}");
    let node = common::node("tester", prefix);
    let states = Pub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
    for k in 0..100u64 {
        let s = VehicleState {
            header: Header::new(k, k * 10_000_000),
            ..Default::default()
        };
        states.send(s).unwrap();
        if k == 50 {
            use std::io::Write;
            let mut f = std::fs::OpenOptions::new()
                .append(true)
                .create(true)
                .open(log)
                .unwrap();
            f.write_all(format!("{}{}", miss_line(49), miss_line(50)).as_bytes())
                .unwrap();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: kill(2) on our child.
    unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
    let status = c.wait().unwrap();
    let mut rest = String::new();
    err.read_to_string(&mut rest).unwrap();
    assert!(status.success(), "{status}: {rest}");
    rest
}

#[test]
fn short_of_space_it_writes_nothing_and_counts_what_it_did_not_record() {
    let out = common::out_dir("recfree");
    // more free space asked for than any disk here has
    let (spec, _) = spec_with("recfree", Some(limits(&out.join("rec"), 16_777_216.0)));
    let prefix = common::prefix("recfree");
    let summary = record_states(&spec, &prefix, &out.join("deadline_misses.jsonl"));
    assert!(summary.contains(" 0 file(s) in "), "{summary}");
    let unrecorded: u64 = summary
        .split(" not recorded")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{summary}"));
    assert!(unrecorded >= 100, "{summary}");
    let files = std::fs::read_dir(out.join("rec")).unwrap().count();
    assert_eq!(files, 0, "nothing written");

    // the same with space: one file with every state, in order
    let out = common::out_dir("recspace");
    let (spec, _) = spec_with("recspace", Some(limits(&out.join("rec"), 1.0)));
    // a miss logged before the recorder started is not this recording's
    let log = out.join("deadline_misses.jsonl");
    std::fs::write(&log, miss_line(7)).unwrap();
    let summary = record_states(&spec, &common::prefix("recspace"), &log);
    assert!(summary.contains(" 1 file(s) in "), "{summary}");
    assert!(
        summary.contains("(2 deadline misses, 0 unparsed"),
        "{summary}"
    );
    let file = std::fs::read_dir(out.join("rec"))
        .unwrap()
        .flatten()
        .next()
        .unwrap()
        .path();
    let bytes = std::fs::read(&file).unwrap();
    let seqs: Vec<u64> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == VEHICLE_STATE.name)
        .map(|m| {
            let j: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            j["header"]["seq"].as_u64().unwrap()
        })
        .collect();
    assert_eq!(seqs, (0..100).collect::<Vec<u64>>());
    let misses: Vec<(u64, u64)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "ddev/deadline_misses")
        .map(|m| {
            let j: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            (j["tick"].as_u64().unwrap(), m.log_time)
        })
        .collect();
    assert_eq!(
        misses,
        [(49, 490_000_000), (50, 500_000_000)],
        "at their ticks' time"
    );
    let _ = std::fs::remove_dir_all(&out);
}
