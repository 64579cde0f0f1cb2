//! The files of a run against a disk or a user that works against them, end to end through
//! the binary:
//! - `--out` on a tiny tmpfs (64 KiB, 300 KiB): every write fails sooner or later, no node
//!   stops, every tick runs, each file is named once;
//! - each node with its stderr on `/dev/full`: its log lines are counted as lost, the node
//!   runs and stops cleanly;
//! - the deadline log replaced by a symlink to `/dev/full`, or fed a gigabyte of garbage
//!   lines during the run: the supervisor reads it within its bounds (peak RSS under
//!   100 MiB) and names the file.
//!
//! Tests run as root here; where a tmpfs cannot be mounted the test says so and skips.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A tmpfs of `size` mounted at a fresh folder, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(tag: &str, size: &str) -> Option<Self> {
        let dir = common::out_dir(&format!("tmpfs-{tag}"));
        std::fs::create_dir_all(&dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .stderr(Stdio::piped())
            .output()
            .is_ok_and(|o| o.status.success());
        if !ok {
            eprintln!(
                "skipped: cannot mount a tmpfs at {} (needs root)",
                dir.display()
            );
            std::fs::remove_dir(&dir).ok();
            return None;
        }
        Some(Self(dir))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

/// The counters line of `node` in a run's report: its ticks.
fn ticks_of(text: &str, node: &str) -> u64 {
    text.lines()
        .find(|l| l.trim_start().starts_with(node) && l.contains(" ticks "))
        .and_then(|l| l.split("ticks ").nth(1))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no ticks of {node} in\n{text}"))
}

/// `ddev run` (realtime, 3 s, info logging: every node writes to its log) with `--out` on a
/// tmpfs of `size`: no node fails, every node ran every tick, and the run ends saying what
/// was lost, naming each file.
fn run_on_a_tiny_disk(tag: &str, size: &str) {
    let Some(disk) = Tmpfs::mount(tag, size) else {
        return;
    };
    let out = disk.0.join("out");
    let prefix = common::prefix(tag);
    let o = common::ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "3"],
        &out,
        &prefix,
    )
    .env("DDEV_LOG", "info")
    .output()
    .unwrap();
    let text = common::text(&o);
    for l in text
        .lines()
        .filter(|l| l.contains("INCOMPLETE") || l.contains("not written") || l.starts_with("error"))
    {
        eprintln!("REPORT tiny disk {size}: {}", l.trim());
    }
    assert!(!text.contains(" failed ("), "no node failed: {text}");
    for node in ["plant", "ampc", "dyc", "allocator", "can-bridge"] {
        let ticks = ticks_of(&text, node);
        assert!(ticks >= 295, "{node} ran {ticks} of 300 ticks: {text}");
    }
    assert!(text.contains("control ran to the end"), "{text}");
    assert!(
        !o.status.success(),
        "a lost file is an error at the end: {text}"
    );
    assert!(
        common::leftovers(&prefix).is_empty(),
        "{:?}",
        common::leftovers(&prefix)
    );
}

#[test]
fn a_64_kib_disk_stops_no_control_node() {
    run_on_a_tiny_disk("tiny64", "64k");
}

#[test]
fn a_300_kib_disk_stops_no_control_node() {
    run_on_a_tiny_disk("tiny300", "300k");
}

/// Each node by itself, its stderr on `/dev/full` and info logging (its first line fails
/// at once): it comes up, runs until SIGTERM, exits 0 and reports the lost lines.
#[test]
fn a_node_whose_stderr_is_full_runs_and_stops_cleanly() {
    use std::io::BufRead;
    let out = common::out_dir("stderrfull");
    std::fs::create_dir_all(&out).unwrap();
    let spec = common::realtime_spec("stderrfull", &out, 100_000);
    let spec_path = common::write_spec(&spec, &out);
    for name in ["plant", "ampc", "dyc", "allocator", "can-bridge"] {
        let mut c = Command::new(env!("CARGO_BIN_EXE_ddev"))
            .args(["node", name, "--spec"])
            .arg(&spec_path)
            .env("DDEV_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(
                std::fs::File::options()
                    .write(true)
                    .open("/dev/full")
                    .unwrap(),
            )
            .spawn()
            .unwrap();
        let mut lines = std::io::BufReader::new(c.stdout.take().unwrap()).lines();
        let first = lines.next().and_then(Result::ok).unwrap_or_default();
        assert!(first.starts_with("READY"), "{name} came up: {first:?}");
        std::thread::sleep(Duration::from_millis(300));
        // SAFETY: kill(2) on the child we spawned.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        let done: Vec<String> = lines.map_while(Result::ok).collect();
        let status = c.wait().unwrap();
        let report = done.iter().find(|l| l.starts_with("DONE ")).cloned();
        eprintln!("REPORT stderr on /dev/full: {name} {status}; {report:?}");
        assert!(
            status.success(),
            "{name} stopped cleanly: {status}; {done:?}"
        );
        let report = report.unwrap_or_else(|| panic!("{name} reported: {done:?}"));
        assert!(
            report.contains("not written to stderr") && report.contains("No space left on device"),
            "{name} counted its lost log lines: {report}"
        );
    }
    common::sweep(&spec.prefix);
    std::fs::remove_dir_all(&out).ok();
}

/// The largest resident set `pid` has had (VmHWM), KiB.
fn peak_rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|n| n.parse().ok())
}

/// Run `ddev run` (realtime, 2 s, with `--trace`: the report, the trace and the recording all
/// read the deadline log), call `during` once the nodes are up, and return the output and the
/// supervisor's peak RSS.
fn run_watching_memory(
    tag: &str,
    before: impl FnOnce(&Path),
    during: impl FnOnce(&Path),
) -> (String, bool, u64) {
    let out = common::out_dir(tag);
    std::fs::create_dir_all(&out).unwrap();
    before(&out);
    let prefix = common::prefix(tag);
    let trace = out.join("trace.json");
    let run = common::ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--duration",
            "2",
            "--trace",
            trace.to_str().unwrap(),
        ],
        &out,
        &prefix,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let pid = run.id();
    let start = Instant::now();
    while !out.join("run.toml").exists() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the run never began"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(300));
    during(&out);
    let peak = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let watch = {
        let peak = peak.clone();
        std::thread::spawn(move || {
            while let Some(kib) = peak_rss_kib(pid) {
                peak.fetch_max(kib, std::sync::atomic::Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(20));
            }
        })
    };
    let o = run.wait_with_output().unwrap();
    watch.join().unwrap();
    let text = common::text(&o);
    std::fs::remove_dir_all(&out).ok();
    (
        text,
        o.status.success(),
        peak.load(std::sync::atomic::Ordering::Relaxed),
    )
}

/// The deadline log replaced during the run by a symlink to `/dev/full` (an endless stream
/// of zeros to a reader): the supervisor does not read it, says which file and why, and
/// stays small. (One there before the run is refused at the start: the run writes its
/// deadline log anew and writes only to a regular file.)
#[test]
fn a_deadline_log_that_never_ends_is_not_read() {
    let (text, _, peak_kib) = run_watching_memory(
        "dlfull",
        |_| {},
        |out| {
            let log = out.join("deadline_misses.jsonl");
            std::fs::remove_file(&log).unwrap();
            std::os::unix::fs::symlink("/dev/full", log).unwrap();
        },
    );
    eprintln!(
        "REPORT deadline log on /dev/full: supervisor peak RSS {} MiB; {}",
        peak_kib / 1024,
        text.lines()
            .filter(|l| l.contains("deadline_misses.jsonl"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    assert!(
        text.contains("deadline_misses.jsonl: not a regular file (a character device)"),
        "{text}"
    );
    assert!(peak_kib < 100 * 1024, "peak RSS {peak_kib} KiB");
}

/// A gigabyte of garbage lines appended to the deadline log while the run goes: read to its
/// bound, counted, named; the supervisor stays under 100 MiB.
#[test]
fn a_gigabyte_of_garbage_in_the_deadline_log_is_read_to_its_bound() {
    let (text, _, peak_kib) = run_watching_memory(
        "dlgarbage",
        |_| {},
        |out| {
            use std::io::Write;
            let mut f = std::fs::File::options()
                .append(true)
                .open(out.join("deadline_misses.jsonl"))
                .unwrap();
            let line = "{\"node\": garbage, not a deadline miss at all} 0123456789abcdef\n";
            let chunk = line.repeat((1 << 20) / line.len());
            let mut written = 0usize;
            while written < 1 << 30 {
                f.write_all(chunk.as_bytes()).unwrap();
                written += chunk.len();
            }
        },
    );
    let said: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("deadline_misses.jsonl:"))
        .collect();
    eprintln!(
        "REPORT 1 GiB of garbage in the deadline log: supervisor peak RSS {} MiB; {}",
        peak_kib / 1024,
        said.join(" | ")
    );
    assert!(
        said.iter()
            .any(|l| l.contains("not a deadline miss skipped") && l.contains("only its first")),
        "{text}"
    );
    assert!(peak_kib < 100 * 1024, "peak RSS {peak_kib} KiB");
}
