//! `ddev run` in real time: per-hop latency and deadline misses reported, a crashed node
//! restarted by the supervisor with the bridge holding the safe state meanwhile, SIGTERM
//! stopping every node cleanly, and no iceoryx2 resources left behind — also after a run
//! whose processes were all SIGKILLed, once the next run with the same prefix has run.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;

use common::{ddev_run, extra, leftovers, out_dir, prefix, text};
use ddev_types::ExitCounter;

#[test]
fn a_crashed_node_is_restarted_and_the_bridge_holds_the_safe_state_meanwhile() {
    let (out, p) = (out_dir("crash"), prefix("crash"));
    let o = ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--dyc",
            "--duration",
            "3",
            "--inject-crash",
            "ampc@100",
        ],
        &out,
        &p,
    )
    .output()
    .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("in realtime") && t.contains("restarted ampc"),
        "{t}"
    );
    assert_eq!(extra(&t, "ampc", "restarts"), 1, "{t}");
    // while the AMPC was down, no commands: the bridge went to the safe state on its own
    // and left it once fresh commands came
    assert!(
        extra(&t, "can-bridge", ExitCounter::SafeStateEntries.name()) >= 1,
        "{t}"
    );
    assert!(
        extra(&t, "can-bridge", ExitCounter::Missing.name()) >= 4,
        "{t}"
    );
    let accepted = extra(&t, "can-bridge", ExitCounter::Accepted.name());
    assert!(accepted > 150 && accepted < 300, "{accepted}\n{t}");
    // every stage measured, per hop
    let lat: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    let hops = lat.as_array().unwrap();
    assert_eq!(hops.len(), 9);
    for h in hops {
        assert!(h["n"].as_u64().unwrap() == accepted, "{h}");
        assert!(h["p50_us"].as_f64().unwrap() > 0.0, "{h}");
    }
    // the missing inputs are in the run's deadline-miss log, attributed
    let log = std::fs::read_to_string(out.join("deadline_misses.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(
        lines
            .iter()
            .any(|l| l["node"] == "dyc" && l["what"] == "input ddev/ampc/steering_cmd"),
        "{log}"
    );
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn sigterm_stops_every_node_cleanly() {
    let (out, p) = (out_dir("term"), prefix("term"));
    let child = ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "20"],
        &out,
        &p,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    // SAFETY: a signal to the child we spawned
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let o = child.wait_with_output().unwrap();
    let t = text(&o);
    assert!(!o.status.success(), "an interrupted run is not a success");
    assert!(t.contains("interrupted by a signal"), "{t}");
    // every node printed its final report: none was killed
    for n in ["plant", "ampc", "dyc", "allocator", "can-bridge"] {
        assert!(
            extra(&t, n, "ticks") > 0 || t.contains(&format!("{n:<11} ticks")),
            "{t}"
        );
    }
    assert!(!t.contains("killed"), "{t}");
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
    std::fs::remove_dir_all(&out).ok();
}

/// `kill -9` of a whole run (supervisor and nodes: nothing can clean up) leaves its iceoryx2
/// folder; `ddev clean` and the start of any later run, under any prefix, remove it, and
/// never a live run's files: a run going on beside keeps its folder and ends well.
#[test]
fn a_killed_run_leaves_nothing_once_the_next_run_or_ddev_clean_has_run() {
    let killed = |tag: &str| {
        let (out, p) = (out_dir(tag), prefix(tag));
        let mut child = ddev_run(
            &["configs/deploy/realtime.toml", "--duration", "20"],
            &out,
            &p,
        )
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
        std::thread::sleep(Duration::from_millis(2500));
        let folder = ddev_runtime::ports::root::find_prefix(&p, &[]);
        let folder = folder.expect("the run's iceoryx2 folder, with its files, before the kill");
        assert!(ddev_runtime::ports::root::run_is_alive(&folder));
        // SIGKILL the whole run: supervisor and all five nodes, no chance to clean up
        unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
        child.wait().unwrap();
        // its files stay, its supervisor's lock is gone (another test's run starting now may
        // already have reclaimed the folder: any later run does)
        if folder.exists() {
            assert!(
                !ddev_runtime::ports::root::run_is_alive(&folder),
                "a SIGKILLed run's folder counts as dead"
            );
        } else {
            eprintln!("REPORT the killed run's folder was reclaimed by another run at once");
        }
        std::fs::remove_dir_all(&out).ok();
        p
    };
    // a live run beside, started first (a run's start reclaims dead runs' folders too)
    let (live_out, live) = (out_dir("killlive"), prefix("killlive"));
    let live_run = ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "6"],
        &live_out,
        &live,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let first = killed("kill");
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .arg("clean")
        .output()
        .unwrap();
    let said = text(&o);
    eprintln!("REPORT ddev clean: {said}");
    assert!(o.status.success(), "{said}");
    assert!(!said.contains("ddev clean: 0 run folder(s)"), "{said}");
    assert!(leftovers(&first).is_empty(), "{:?}", leftovers(&first));
    assert!(
        !leftovers(&live).is_empty(),
        "the live run's files stay: {said}"
    );
    let o = live_run.wait_with_output().unwrap();
    assert!(o.status.success(), "the live run went on: {}", text(&o));
    assert!(leftovers(&live).is_empty(), "{:?}", leftovers(&live));
    // the start of the next run, under another prefix, reclaims a killed run's folder
    let second = killed("kill2");
    let (out, p) = (out_dir("killnext"), prefix("killnext"));
    let o = ddev_run(&["--duration", "0.5"], &out, &p).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("removed the iceoryx2 folders of"),
        "{}",
        text(&o)
    );
    assert!(leftovers(&second).is_empty(), "{:?}", leftovers(&second));
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&live_out).ok();
}

/// iceoryx2's own CLI (`iox2`, crate iceoryx2-cli; `.ci/run` installs it) lists a running
/// run's topics and nodes from its output folder. Skipped, saying so, where it is not
/// installed (a fresh machine running only `cargo test --workspace`).
#[test]
fn iox2_lists_the_topics_and_nodes_of_a_running_run() {
    let iox2 = std::env::var_os("PATH")
        .into_iter()
        .flat_map(|p| std::env::split_paths(&p).collect::<Vec<_>>())
        .chain(std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo/bin")))
        .map(|d| d.join("iox2"))
        .find(|p| p.exists());
    let Some(iox2) = iox2 else {
        eprintln!("SKIPPED: iox2 not installed (cargo install iceoryx2-cli --version 0.10.0)");
        return;
    };
    let (out, p) = (out_dir("iox2"), prefix("iox2"));
    let child = ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "4"],
        &out,
        &p,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(2000));
    let list = |what: &str| {
        let o = Command::new(&iox2)
            .args([what, "list"])
            .current_dir(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let services = list("service");
    let nodes = list("node");
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    for topic in [
        "ddev/plant/vehicle_state",
        "ddev/ampc/steering_cmd",
        "ddev/dyc/chassis_demand",
        "ddev/allocator/wheel_torque_cmd",
        "ddev/can/vehicle",
        "ddev/health/can-bridge",
    ] {
        assert!(services.contains(topic), "{topic} not in\n{services}");
    }
    for node in [
        "plant",
        "ampc",
        "dyc",
        "allocator",
        "can-bridge",
        "recorder",
    ] {
        assert!(
            nodes.contains(&format!("name: Some(\"{node}\")")),
            "{node} not in\n{nodes}"
        );
    }
    std::fs::remove_dir_all(&out).ok();
}

/// `--inject-delay ampc=15@every 100`: the AMPC's work on ticks 100 and 200 takes 15 ms more
/// than its 5 ms budget; each is a deadline miss attributed to the AMPC's hop, in the log and
/// in the Chrome/Perfetto trace (parsed here), where the AMPC's slice of that tick is as long.
#[test]
fn an_injected_delay_is_a_deadline_miss_of_that_hop_in_the_log_and_the_trace() {
    let (out, p) = (out_dir("delay"), prefix("delay"));
    let trace_path = out.join("trace.json");
    let o = ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--dyc",
            "--duration",
            "2.5",
            "--inject-delay",
            "ampc=15@every 100",
            "--trace",
            trace_path.to_str().unwrap(),
        ],
        &out,
        &p,
    )
    .output()
    .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let log = std::fs::read_to_string(out.join("deadline_misses.jsonl")).unwrap();
    let misses: Vec<serde_json::Value> = log
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let trace: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&trace_path).unwrap()).unwrap();
    let events = trace["traceEvents"].as_array().unwrap();
    let ampc_pid = events
        .iter()
        .find(|e| e["ph"] == "M" && e["name"] == "process_name" && e["args"]["name"] == "ampc")
        .map(|e| e["pid"].clone())
        .expect("an ampc track");
    for tick in [100u64, 200] {
        let m = misses
            .iter()
            .find(|m| m["node"] == "ampc" && m["tick"] == tick)
            .unwrap_or_else(|| panic!("no ampc miss at tick {tick} in\n{log}"));
        assert_eq!(m["what"], "hop ampc");
        assert!(m["actual_us"].as_f64().unwrap() >= 15_000.0, "{m}");
        assert_eq!(m["budget_us"].as_f64().unwrap(), 5000.0);
        // the trace: an instant event on the AMPC's track naming its hop, at that tick
        assert!(
            events.iter().any(|e| e["ph"] == "i"
                && e["pid"] == ampc_pid
                && e["name"] == "deadline miss: hop ampc"
                && e["args"]["tick"] == tick),
            "no trace event for tick {tick}"
        );
        let slice = events
            .iter()
            .find(|e| e["ph"] == "X" && e["pid"] == ampc_pid && e["args"]["seq"] == tick)
            .unwrap();
        assert!(slice["dur"].as_f64().unwrap() >= 15_000.0, "{slice}");
    }
    // the table's "over" is the log's records of each hop
    let names = [
        "plant→ampc",
        "ampc",
        "ampc→dyc",
        "dyc",
        "dyc→allocator",
        "allocator",
        "allocator→bridge",
        "bridge",
        "state→CAN",
    ];
    for name in names {
        let row = t
            .lines()
            .find(|l| l.split_whitespace().next() == Some(name) && l.contains('.'))
            .unwrap_or_else(|| panic!("no row {name} in\n{t}"));
        let over: usize = row.split_whitespace().last().unwrap().parse().unwrap();
        let what = match name {
            "bridge" => "hop can-bridge".to_string(),
            n => format!("hop {n}"),
        };
        let logged = misses.iter().filter(|m| m["what"] == what.as_str()).count();
        assert_eq!(
            over, logged,
            "{name}: table {over}, log {logged}\n{t}\n{log}"
        );
        if name == "ampc" {
            assert!(over >= 2, "{t}");
        }
    }
    // a track per process, and flows along the pipeline
    let tracks = events
        .iter()
        .filter(|e| e["ph"] == "M" && e["name"] == "process_name")
        .count();
    assert_eq!(tracks, 5);
    assert!(events.iter().filter(|e| e["ph"] == "s").count() > 4 * 200);
    // every flow leaves its upstream slice no later than it arrives downstream
    let arrivals: std::collections::HashMap<u64, f64> = events
        .iter()
        .filter(|e| e["ph"] == "f")
        .map(|e| (e["id"].as_u64().unwrap(), e["ts"].as_f64().unwrap()))
        .collect();
    for e in events.iter().filter(|e| e["ph"] == "s") {
        let (id, ts) = (e["id"].as_u64().unwrap(), e["ts"].as_f64().unwrap());
        assert!(ts <= arrivals[&id], "flow {id} runs backwards: {e}");
    }
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
    std::fs::remove_dir_all(&out).ok();
}

/// `ddev monitor` attached to a running realtime run shows every node running at 100 Hz and
/// the per-hop latency of the interval.
#[test]
fn monitor_shows_a_running_stack() {
    let (out, p) = (out_dir("monitor"), prefix("monitor"));
    let child = ddev_run(
        &["configs/deploy/realtime.toml", "--duration", "4"],
        &out,
        &p,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let o = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["monitor", "--count", "2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let run = child.wait_with_output().unwrap();
    assert!(run.status.success(), "{}", text(&run));
    // the second refresh has rates: every node ticks at about 100 Hz
    let second = t.split("ddev monitor").nth(2).unwrap();
    for node in ["plant", "ampc", "dyc", "allocator", "can-bridge"] {
        let line = second
            .lines()
            .find(|l| l.trim_start().starts_with(node))
            .unwrap_or_else(|| panic!("{node} not in\n{t}"));
        let cols: Vec<&str> = line.split_whitespace().collect();
        assert!(cols[1] == "running" || cols[1] == "SAFE", "{line}");
        let rate: f64 = cols[2].parse().unwrap();
        assert!((50.0..=150.0).contains(&rate), "{line}");
    }
    assert!(second.contains("plant→ampc"), "{t}");
    // the bridge hop and the whole pipeline too, from the bridge's Health
    assert!(
        second.contains("  bridge ") && second.contains("state→CAN"),
        "{t}"
    );
    std::fs::remove_dir_all(&out).ok();
}

/// `ddev bench latency` runs the four transports (iceoryx2 with both event kinds, UDS, the futex
/// floor) through five processes and reports every hop, the end-to-end ratios, the percentile
/// CSV and the figure; nothing is left in /dev/shm.
#[test]
fn bench_latency_compares_both_iceoryx2_event_kinds_with_unix_domain_sockets() {
    let out = out_dir("bench");
    let child = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["bench", "latency", "--cycles", "150", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let o = child.wait_with_output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    for hop in [
        "clock→ampc",
        "allocator→bridge",
        "bridge→clock",
        "end to end",
    ] {
        assert!(t.contains(hop), "{hop} in\n{t}");
    }
    assert!(t.contains("iox2/uds = "), "{t}");
    assert!(t.contains("iox2-sem/uds = "), "{t}");
    // the floor through the same five processes, and semaphore events against it per hop
    assert!(
        t.contains("futex/uds = ") && t.contains("sem/futex p50"),
        "{t}"
    );
    let csv = std::fs::read_to_string(out.join("latency_percentiles.csv")).unwrap();
    // four transports, six hops, twelve percentiles each, all positive latencies
    assert_eq!(csv.lines().count(), 1 + 4 * 6 * 12);
    assert!(
        csv.lines()
            .skip(1)
            .all(|l| l.rsplit(',').next().unwrap().parse::<f64>().unwrap() > 0.0)
    );
    assert!(
        std::fs::metadata(out.join("latency_end_to_end.png"))
            .unwrap()
            .len()
            > 10_000
    );
    let left = shm_files_of("ddevbench_", pid);
    assert!(left.is_empty(), "{left:?}");
    std::fs::remove_dir_all(&out).ok();
}

/// The files in /dev/shm that a benchmark run (process `pid`) named `<start>…_<pid>_…`.
fn shm_files_of(start: &str, pid: u32) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with(start) && n.contains(&format!("_{pid}_")))
        .collect()
}

/// `ddev bench hop` measures every transport, payload and fan-out asked for and writes the
/// percentile CSV and one CDF figure per cell row.
#[test]
fn bench_hop_measures_every_transport_payload_and_fan_out() {
    let out = out_dir("hop");
    let child = Command::new(env!("CARGO_BIN_EXE_ddev"))
        .args(["bench", "hop", "--cycles", "20", "--payloads", "248,65536"])
        .args(["--subscribers", "1,3", "--idle-poll", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let o = child.wait_with_output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("sem/uds p50") && t.contains("sem/futex p50"),
        "{t}"
    );
    assert!(t.contains("idle poll: "), "{t}");
    let csv = std::fs::read_to_string(out.join("hop_percentiles.csv")).unwrap();
    // four transports, two payloads, two fan-outs, two latencies (from the write, from data
    // ready), twelve percentiles each
    assert_eq!(csv.lines().count(), 1 + 4 * 2 * 2 * 2 * 12);
    // per cell, the latency from data ready is at most the one from before the write
    let at = |l: &str| l.rsplit(',').next().unwrap().parse::<f64>().unwrap();
    let lines: Vec<&str> = csv.lines().skip(1).collect();
    for cell in lines.chunks(24) {
        let (write, ready) = cell.split_at(12);
        assert!(write[0].contains(",write,") && ready[0].contains(",ready,"));
        // message by message the time from data ready is part of the time from before the
        // write, so at every percentile
        for (w, r) in write.iter().zip(ready) {
            assert!(at(r) <= at(w), "{w} / {r}");
        }
    }
    for t in ["iox2,", "iox2-sem,", "uds,", "futex,"] {
        assert!(
            csv.lines()
                .any(|l| l.starts_with(t) && l.contains(",65536,3,"))
        );
    }
    assert!(
        csv.lines()
            .skip(1)
            .all(|l| l.rsplit(',').next().unwrap().parse::<f64>().unwrap() > 0.0)
    );
    for f in ["hop_248B_x1.png", "hop_65536B_x3.png"] {
        assert!(
            std::fs::metadata(out.join(f)).unwrap().len() > 10_000,
            "{f}"
        );
    }
    // nothing left in /dev/shm: the futex segments and iceoryx2's management segments
    let left = shm_files_of("ddevhop_", pid);
    assert!(left.is_empty(), "{left:?}");
    std::fs::remove_dir_all(&out).ok();
}

/// On estimated state in real time, the sensors over the bus (the default), the IMU falls
/// silent for 0.3 s (it sends no frame): the estimator counts it
/// (its trigger's deadline misses, the IMU lost), keeps publishing on the wheel speeds' tick,
/// so the controllers go on without a safe state, and every part of the estimate is valid
/// again at the end.
#[test]
fn a_silent_imu_in_real_time_degrades_the_estimate_not_the_control() {
    let (out, p) = (out_dir("imu"), prefix("imu"));
    let o = ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--dyc",
            "--state",
            "estimator",
            "--duration",
            "3",
            "--fault",
            "sensor:imu=stop@1.0..1.3",
        ],
        &out,
        &p,
    )
    .output()
    .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("7 processes"), "{t}");
    assert!(extra(&t, "estimator", "imu_lost_ticks") >= 10, "{t}");
    let log = std::fs::read_to_string(out.join("deadline_misses.jsonl")).unwrap();
    let missed = log
        .lines()
        .filter(|l| l.contains("\"node\":\"estimator\"") && l.contains("ddev/sensors/imu"))
        .count();
    assert!(missed >= 10, "{missed} misses of the IMU\n{log}");
    assert_eq!(
        extra(&t, "can-bridge", ExitCounter::SafeStateEntries.name()),
        0,
        "{t}"
    );
    let csv = std::fs::read_to_string(out.join("dlc_72kmh_ampc_dyc.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let valid = head.iter().position(|c| *c == "est_valid").unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    // the lateral bit was off while the IMU was away, and every bit is back at the end
    assert!(
        rows.iter().any(|r| r[valid] == "1011"),
        "no lateral outage flagged"
    );
    let last = &rows[rows.len() - 50..];
    assert!(
        last.iter().filter(|r| r[valid] == "1111").count() >= 45,
        "the estimate is not valid again at the end"
    );
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
    std::fs::remove_dir_all(&out).ok();
}

/// The HIL bench in real time (`configs/deploy/hil_realtime.toml`, as shipped): seven
/// processes, the sensors' frames through the bridge's gateway and the GNSS receiver's NMEA
/// through the gnss node on the plant's 10 ms timer;
/// the gateway took the frames of (nearly) every tick and refused none, the estimator ran on
/// them without losing its IMU, no safe state, and the log carries both directions.
#[test]
fn the_hil_bench_runs_in_real_time_through_the_bus() {
    let (out, p) = (out_dir("hil_rt"), prefix("hil_rt"));
    let args = [
        "configs/deploy/hil_realtime.toml",
        "--dyc",
        "--duration",
        "2",
    ];
    let o = ddev_run(&args, &out, &p).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("7 processes"), "{t}");
    // the 10 Hz fixes off the pseudo-terminal, taken by the estimator as they came (before
    // the first, 50 ms after the start, it has none: 5 or 6 ticks)
    assert!(extra(&t, "gnss", "gnss_fixes_accepted") >= 19, "{t}");
    assert!(extra(&t, "estimator", "gnss_lost_ticks") <= 8, "{t}");
    // the emulator sends real UTC (as a receiver does), some 3e7 s from the bench's stack
    // time: the ingest dates each fix by its age on the wall clock, on the IMU's time, and
    // the estimator finds the pose each fix describes (none refused, none gated)
    for counter in ["gnss_rejected", "gnss_gated"] {
        assert_eq!(extra(&t, "estimator", counter), 0, "{counter}: {t}");
    }
    for counter in ["gnss_stale", "gnss_ahead_of_clock", "gnss_before_imu"] {
        assert_eq!(extra(&t, "gnss", counter), 0, "{counter}: {t}");
    }
    // six frames a tick for 200 ticks; a tick's frames may still be in flight at the end
    let accepted = extra(&t, "can-bridge", "sensor_frames_accepted");
    assert!((6 * 190..=6 * 200).contains(&accepted), "{accepted}: {t}");
    for refused in [
        "imu_crc_errors",
        "imu_counter_errors",
        "imu_not_valid",
        "imu_late",
    ] {
        assert_eq!(extra(&t, "can-bridge", refused), 0, "{refused}: {t}");
    }
    assert!(extra(&t, "estimator", "imu_lost_ticks") < 5, "{t}");
    assert_eq!(
        extra(&t, "can-bridge", ExitCounter::SafeStateEntries.name()),
        0,
        "{t}"
    );
    let log = std::fs::read_to_string(out.join("can.log")).unwrap();
    let (sent, received) = (
        log.lines().filter(|l| l.ends_with(" T")).count(),
        log.lines().filter(|l| l.ends_with(" R")).count(),
    );
    assert!(
        sent >= 5 * 190 && received >= 7 * 190,
        "T {sent}, R {received}"
    );
    std::fs::remove_dir_all(&out).ok();
    assert!(leftovers(&p).is_empty());
}

/// The scheduling policy of process or thread `tid` (SCHED_OTHER 0, SCHED_FIFO 1, SCHED_IDLE 5).
fn policy(tid: i32) -> i32 {
    // SAFETY: sched_getscheduler(2) only reads; -1 for a task that is gone.
    unsafe { libc::sched_getscheduler(tid) }
}

/// The tasks of process `pid` whose name starts with `name`.
fn threads_named(pid: i32, name: &str) -> Vec<i32> {
    let Ok(r) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    r.flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<i32>().ok())
        .filter(|t| {
            std::fs::read_to_string(format!("/proc/{pid}/task/{t}/comm"))
                .is_ok_and(|c| c.starts_with(name))
        })
        .collect()
}

/// The child processes of `pid` that run `ddev node …`.
fn node_children(pid: i32) -> Vec<i32> {
    let Ok(r) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    r.flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<i32>().ok())
        .filter(|c| {
            let stat = std::fs::read_to_string(format!("/proc/{c}/stat")).unwrap_or_default();
            // the field after the parenthesised name: state, then the parent's pid
            let ppid = stat
                .rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse::<i32>().ok());
            let cmdline = std::fs::read(format!("/proc/{c}/cmdline")).unwrap_or_default();
            ppid == Some(pid) && cmdline.split(|b| *b == 0).any(|a| a == b"node")
        })
        .collect()
}

/// `configs/deploy/realtime_poll.toml` as it ships: while it runs, every node process is at
/// SCHED_FIFO and `ddev run` has one SCHED_IDLE spinner per CPU it may use; the run ends as
/// any other, nothing left. Where SCHED_FIFO is not permitted (not root, no CAP_SYS_NICE),
/// `ddev run` warns and starts no spinner.
#[test]
fn the_idle_poll_topology_runs_every_node_at_fifo_beside_an_idle_spinner_per_cpu() {
    let (out, p) = (out_dir("idlepoll"), prefix("idlepoll"));
    let child = ddev_run(
        &["configs/deploy/realtime_poll.toml", "--duration", "5"],
        &out,
        &p,
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let pid = child.id() as i32;
    let permitted = ddev_runtime::rt::fifo_permitted();
    let cpus = std::thread::available_parallelism().unwrap().get();
    // until the five nodes are up and have applied their settings (a node is a child
    // process a moment before it is SCHED_FIFO), or 3 s
    let start = std::time::Instant::now();
    let (mut node_policies, mut spinner_policies) = (Vec::new(), Vec::new());
    while start.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(100));
        node_policies = node_children(pid).into_iter().map(policy).collect();
        spinner_policies = threads_named(pid, "idle-poll-")
            .into_iter()
            .map(policy)
            .collect();
        let settled = node_policies.len() == 5
            && (!permitted
                || (node_policies.iter().all(|p| *p == libc::SCHED_FIFO)
                    && spinner_policies.len() == cpus));
        if settled {
            break;
        }
    }
    let o = child.wait_with_output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert_eq!(node_policies.len(), 5, "{t}");
    if permitted {
        assert!(
            t.contains(&format!(
                "idle poll: {cpus} CPU(s) kept out of their idle halt"
            )),
            "{t}"
        );
        assert_eq!(node_policies, [libc::SCHED_FIFO; 5]);
        assert_eq!(spinner_policies, vec![libc::SCHED_IDLE; cpus]);
    } else {
        assert!(t.contains("idle_poll not applied"), "{t}");
        assert!(spinner_policies.is_empty());
    }
    // the spinners end with the run
    assert!(threads_named(pid, "idle-poll-").is_empty());
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
    std::fs::remove_dir_all(&out).ok();
}
