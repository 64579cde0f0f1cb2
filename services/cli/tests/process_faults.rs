//! Crashed and stalled processes in a realtime run (issue 8), each node in turn, injected
//! with `ddev run --fault`:
//! - **kill -9**: the bridge reaches zero torque within `stale_ticks` (or, when the bridge
//!   itself dies, the emulated inverters time out to zero torque); the supervisor restarts the
//!   node (a killed plant continues from its checkpoint); control resumes; the CSV shows the
//!   outage (blank cells, `bridge_safe_state`); no shared memory is left behind.
//! - **SIGSTOP … SIGCONT**: the deadline misses are counted by the node right after the
//!   stalled one and name the stalled node's topic; the safe state holds while it is stalled;
//!   the run recovers.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod common;

use common::{ddev_run, extra, leftovers, out_dir, prefix, text};
use ddev_can::{CommandKind, VehicleCodec, candump};
use ddev_types::ExitCounter;

const NODES: [&str; 5] = ["ampc", "dyc", "allocator", "can-bridge", "plant"];
const STALE_TICKS: usize = 3;

/// FL's torque command frames in the candump log: (time, torque, enable).
fn fl_frames(out: &std::path::Path) -> Vec<(f64, f64, bool)> {
    let codec = VehicleCodec::ddev().unwrap();
    let log = std::fs::read_to_string(out.join("can.log")).unwrap();
    log.lines()
        .enumerate()
        .filter_map(|(n, l)| {
            let (t, _, f) = candump::parse_line(l, n + 1).unwrap();
            match codec.decode_cmd(&f) {
                Some((CommandKind::Torque(0), v, en)) => Some((t, v, en)),
                _ => None,
            }
        })
        .collect()
}

/// The CSV rows (cells) of a run.
fn csv_rows(out: &std::path::Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(out.join("dlc_72kmh_ampc_dyc.csv")).unwrap();
    let mut lines = text.lines();
    let head = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (head, rows)
}

/// Control works at the end: the last second's rows are complete (but for a few a loaded
/// machine delays past the recorder's window) and the bridge is enabled. The fault is at 1 s
/// and the run lasts 4: a restart on a loaded machine (three realtime stacks on two cores)
/// has taken over a second.
fn assert_resumed(node: &str, out: &std::path::Path) {
    let (head, rows) = csv_rows(out);
    assert!(rows.len() > 200, "{node}: {} rows", rows.len());
    let last = &rows[rows.len() - 100..];
    // (the estimate's columns are empty on ground truth)
    let complete = last
        .iter()
        .filter(|r| {
            r.iter()
                .zip(&head)
                .all(|(c, h)| !c.is_empty() || h.starts_with("est_"))
        })
        .count();
    assert!(
        complete >= 90,
        "{node}: {complete} of the last 100 rows complete"
    );
    let frames = fl_frames(out);
    assert!(
        frames[frames.len() - 20..].iter().all(|f| f.2),
        "{node}: bridge not enabled at the end"
    );
}

/// After the fault at 1 s the bridge dropped to zero torque (enable off) having held the last
/// command for at most `stale_ticks` ticks.
fn assert_zero_torque_within_stale_ticks(node: &str, out: &std::path::Path) {
    let frames = fl_frames(out);
    let first_off = frames
        .iter()
        .position(|f| f.0 >= 1.0 && !f.2)
        .unwrap_or_else(|| panic!("{node}: the bridge never left the enabled state"));
    assert_eq!(
        frames[first_off].1, 0.0,
        "{node}: zero torque in the safe state"
    );
    let held = frames[..first_off]
        .iter()
        .rev()
        .take_while(|f| f.1 == frames[first_off - 1].1)
        .count();
    assert!(
        held <= STALE_TICKS + 1,
        "{node}: held {held} ticks before zero torque"
    );
}

/// A 4 s realtime `ddev run` with `fault`: its output folder, its prefix and what it printed.
fn run_with(tag: &str, fault: &str) -> (std::path::PathBuf, String, String) {
    let (out, p) = (out_dir(tag), prefix(tag));
    let o = ddev_run(
        &[
            "configs/deploy/realtime.toml",
            "--dyc",
            "--duration",
            "4",
            "--fault",
            fault,
        ],
        &out,
        &p,
    )
    .output()
    .unwrap();
    let report = text(&o);
    assert!(o.status.success(), "{fault}: {report}");
    (out, p, report)
}

#[test]
fn kill_9_of_each_node_in_turn_is_survived() {
    for node in NODES {
        let tag = format!("kill{}", node.len());
        let (out, p, report) = run_with(&tag, &format!("kill:{node}@1.0"));
        assert!(
            report.contains(&format!(
                "restarted {node} after it failed (signal: 9 (SIGKILL))"
            )),
            "{node}: {report}"
        );
        match node {
            // the bridge died: the vehicle side's own CAN timeout zeroed the torque
            "can-bridge" => assert!(
                extra(&report, "plant", ExitCounter::EcuTimeouts.name()) >= 1,
                "{report}"
            ),
            _ => {
                assert!(
                    extra(&report, "can-bridge", ExitCounter::SafeStateEntries.name()) >= 1,
                    "{node}: {report}"
                );
                assert_zero_torque_within_stale_ticks(node, &out);
            }
        }
        if ["ampc", "dyc", "allocator"].contains(&node) {
            // the outage is in the CSV: the killed stage's cells blank, the bridge's safe state
            let (head, rows) = csv_rows(&out);
            let safe = head.iter().position(|c| c == "bridge_safe_state").unwrap();
            let blank = |r: &Vec<String>| {
                r.iter()
                    .zip(&head)
                    .any(|(c, h)| c.is_empty() && !h.starts_with("est_"))
            };
            assert!(rows.iter().any(blank), "{node}: no blank cells");
            assert!(
                rows.iter().any(|r| r[safe] == "1"),
                "{node}: no safe-state rows"
            );
            // and the summary says when and how long
            assert!(
                report.contains("safe state  the bridge held zero torque"),
                "{node}: {report}"
            );
        }
        assert_resumed(node, &out);
        assert!(leftovers(&p).is_empty(), "{node}: {:?}", leftovers(&p));
        std::fs::remove_dir_all(&out).ok();
    }
}

#[test]
fn sigstop_then_sigcont_of_each_node_is_attributed_held_safe_and_recovered() {
    for (i, node) in NODES.iter().enumerate() {
        let tag = format!("stop{}", node.len());
        let (out, p, report) = run_with(&tag, &format!("stop:{node}@1.0+0.3"));
        assert!(
            !report.contains("restarted"),
            "{node}: a stall is not a crash: {report}"
        );
        // the next node of the loop counts the misses and names the stalled node's output
        let (next, what) = match *node {
            "plant" => ("ampc", "input ddev/plant/vehicle_state"),
            "ampc" => ("dyc", "input ddev/ampc/steering_cmd"),
            "dyc" => ("allocator", "input ddev/dyc/chassis_demand"),
            "allocator" => ("can-bridge", "input ddev/allocator/wheel_torque_cmd"),
            _ => ("plant", "CAN frames"),
        };
        let log = std::fs::read_to_string(out.join("deadline_misses.jsonl")).unwrap();
        let named = log
            .lines()
            .filter(|l| l.contains(&format!("\"node\":\"{next}\"")) && l.contains(what))
            .count();
        assert!(
            named >= 10,
            "{node} stalled 30 ticks: {named} misses of {next} name it\n{log}"
        );
        // the node before the stalled one is not blamed (the plant, the clock, is upstream
        // of everything and sees the missing frames of every stall)
        let before = NODES[(i + NODES.len() - 1) % NODES.len()];
        if before != "plant" && *node != "plant" {
            let blamed = log
                .lines()
                .filter(|l| l.contains(&format!("\"node\":\"{before}\"")) && l.contains("input"))
                .count();
            // (a few misses of its own are this shared VM's noise; the stall is 30 ticks)
            assert!(
                blamed <= 5,
                "{node} stalled, yet {before} reports {blamed} input misses"
            );
        }
        match *node {
            "can-bridge" => assert!(
                extra(&report, "plant", ExitCounter::EcuTimeouts.name()) >= 1,
                "{report}"
            ),
            _ => assert!(
                extra(&report, "can-bridge", ExitCounter::SafeStateEntries.name()) >= 1,
                "{node}: {report}"
            ),
        }
        assert_resumed(node, &out);
        assert!(leftovers(&p).is_empty(), "{node}: {:?}", leftovers(&p));
        std::fs::remove_dir_all(&out).ok();
    }
}

#[test]
fn garbage_from_the_ampc_is_rejected_counted_and_never_reaches_a_frame() {
    let (out, p, report) = run_with("garbage", "garbage:ampc@1.0..1.3");
    // 30 ticks of garbage (a few may be lost to lateness on a loaded machine, never counted
    // as accepted): the DYC rejects them, the bridge holds the safe state meanwhile
    let rejected = extra(&report, "dyc", "invalid inputs");
    assert!(
        (20..=30).contains(&rejected),
        "dyc rejected {rejected}\n{report}"
    );
    assert!(
        extra(&report, "can-bridge", ExitCounter::SafeStateEntries.name()) >= 1,
        "{report}"
    );
    let codec = VehicleCodec::ddev().unwrap();
    let max = ddev_vehicle::VehicleParams::paper()
        .unwrap()
        .steering
        .max_angle_rad;
    let log = std::fs::read_to_string(out.join("can.log")).unwrap();
    for (n, l) in log.lines().enumerate() {
        let (_, _, f) = candump::parse_line(l, n + 1).unwrap();
        if let Some((CommandKind::Steering, d, _)) = codec.decode_cmd(&f) {
            assert!(d.is_finite() && d.abs() <= max, "steering frame {d}");
        }
    }
    assert_resumed("ampc", &out);
    assert!(leftovers(&p).is_empty(), "{:?}", leftovers(&p));
    std::fs::remove_dir_all(&out).ok();
}
