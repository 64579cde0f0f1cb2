//! `ddev run --trace out.json`: a Chrome/Perfetto trace (the JSON trace-event format that
//! ui.perfetto.dev and chrome://tracing open) of a run — a track per process, a slice per
//! cycle of each stage's work (`tick k`), flow arrows along the pipeline from each stage's
//! slice to the next one's for the same tick, and an instant event per deadline miss naming
//! the late hop. Built after the run from what the nodes wrote: `cycles/<node>.csv` and the
//! deadline-miss log (CLOCK_MONOTONIC stamps throughout).

use std::collections::HashMap;
use std::path::Path;

use anyhow::Context;
use ddev_runtime::monitor::DeadlineMiss;
use serde_json::{Value, json};

/// Pipeline order: each stage's slice of tick k flows into the next one's.
const PIPELINE: [&str; 6] = [
    "plant",
    "estimator",
    "ampc",
    "dyc",
    "allocator",
    "can-bridge",
];

struct Slice {
    seq: u64,
    start_ns: u64,
    end_ns: u64,
}

/// The largest cycle trace read: a node keeps 65 536 cycles of about 40 bytes.
const MAX_CYCLES_BYTES: u64 = 16 << 20;

fn read_cycles(path: &Path) -> anyhow::Result<Vec<Slice>> {
    let text = ddev_vehicle::config::bounded::read_text(path, MAX_CYCLES_BYTES)?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let f: Vec<u64> = line
            .split(',')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .with_context(|| format!("{}:{}: not seq,start_ns,end_ns", path.display(), n + 1))?;
        if let [seq, start_ns, end_ns] = f[..] {
            out.push(Slice {
                seq,
                start_ns,
                end_ns,
            });
        }
    }
    Ok(out)
}

/// Write the trace of the run in `cycles_dir` + `deadline_log` to `out`; returns the number
/// of slices and of deadline-miss events.
pub fn write_chrome_trace(
    cycles_dir: &Path,
    deadline_log: &Path,
    out: &Path,
) -> anyhow::Result<(usize, usize)> {
    let mut events: Vec<Value> = Vec::new();
    let (slices, t0) = process_tracks(cycles_dir, &mut events)?;
    let us = |ns: u64| ns.saturating_sub(t0) as f64 * 1e-3;
    let mut n_slices = 0;
    // for the flows: where each stage's slice of tick k is
    let mut by_seq: Vec<HashMap<u64, (u64, u64)>> = vec![HashMap::new(); PIPELINE.len()];
    for (pid, s) in &slices {
        for c in s {
            events.push(
                json!({"ph": "X", "name": format!("tick {}", c.seq), "pid": pid,
                "tid": 0, "ts": us(c.start_ns), "dur": us(c.end_ns) - us(c.start_ns),
                "args": {"seq": c.seq}}),
            );
            by_seq[*pid].insert(c.seq, (c.start_ns, c.end_ns));
            n_slices += 1;
        }
    }
    let present: Vec<usize> = slices.iter().map(|(pid, _)| *pid).collect();
    flow_events(&present, &by_seq, &us, &mut events);
    let n_misses = miss_events(deadline_log, t0, &us, &mut events)?;
    let trace = json!({"traceEvents": events, "displayTimeUnit": "ms"});
    std::fs::write(out, serde_json::to_string(&trace)?)
        .with_context(|| format!("{}: cannot write", out.display()))?;
    Ok((n_slices, n_misses))
}

/// Each process track's index and its cycles.
type Tracks = Vec<(usize, Vec<Slice>)>;

/// A track per process that recorded cycles (name and sort order), its cycles, and the
/// earliest cycle start (the trace's zero).
fn process_tracks(cycles_dir: &Path, events: &mut Vec<Value>) -> anyhow::Result<(Tracks, u64)> {
    let mut t0 = u64::MAX;
    let mut slices = Vec::new();
    for (pid, name) in PIPELINE.iter().enumerate() {
        let path = cycles_dir.join(format!("{name}.csv"));
        if !path.exists() {
            continue;
        }
        let s = read_cycles(&path)?;
        t0 = t0.min(s.iter().map(|c| c.start_ns).min().unwrap_or(u64::MAX));
        events.push(
            json!({"ph": "M", "name": "process_name", "pid": pid, "tid": 0,
            "args": {"name": name}}),
        );
        events.push(
            json!({"ph": "M", "name": "process_sort_index", "pid": pid, "tid": 0,
            "args": {"sort_index": pid}}),
        );
        slices.push((pid, s));
    }
    anyhow::ensure!(
        t0 != u64::MAX,
        "{}: no cycles recorded",
        cycles_dir.display()
    );
    Ok((slices, t0))
}

/// Flows from each stage's slice of tick k to the next stage's (between the stages that ran:
/// no estimator on ground truth).
fn flow_events(
    present: &[usize],
    by_seq: &[HashMap<u64, (u64, u64)>],
    us: &dyn Fn(u64) -> f64,
    events: &mut Vec<Value>,
) {
    for pair in present.windows(2) {
        let (from, to) = (pair[0], pair[1]);
        for (seq, (up_start, up_end)) in &by_seq[from] {
            let Some((start, _)) = by_seq[to].get(seq) else {
                continue;
            };
            // the upstream publishes inside its slice (which ends after the publish) and the
            // downstream starts once it has the message: the arrow leaves the upstream slice
            // no later than the downstream began, so it never runs backwards
            let publish = up_end.saturating_sub(1).min(*start).max(*up_start);
            let id = seq * 8 + from as u64;
            let name = format!("{}→{}", PIPELINE[from], PIPELINE[to]);
            events.push(
                json!({"ph": "s", "name": name, "cat": "hop", "id": id, "pid": from,
                "tid": 0, "ts": us(publish)}),
            );
            events.push(
                json!({"ph": "f", "bp": "e", "name": name, "cat": "hop", "id": id,
                "pid": to, "tid": 0, "ts": us(*start)}),
            );
        }
    }
}

/// An instant event per line of the deadline-miss log, on its node's track.
fn miss_events(
    deadline_log: &Path,
    t0: u64,
    us: &dyn Fn(u64) -> f64,
    events: &mut Vec<Value>,
) -> anyhow::Result<usize> {
    if !deadline_log.exists() {
        return Ok(0);
    }
    let read = ddev_runtime::monitor::read_log(deadline_log, |m: DeadlineMiss| {
        let pid = PIPELINE.iter().position(|p| *p == m.node).unwrap_or(0);
        let t = if m.t_ns == 0 { t0 } else { m.t_ns };
        events.push(
            json!({"ph": "i", "s": "p", "name": format!("deadline miss: {}", m.what),
            "pid": pid, "tid": 0, "ts": us(t), "args": m}),
        );
    });
    match read {
        Ok(read) => {
            if let Some(skipped) = read.skipped() {
                ddev_runtime::errln!("ddev run --trace: {}: {skipped}", deadline_log.display());
            }
            Ok(read.misses as usize)
        }
        Err(e) => {
            ddev_runtime::errln!("ddev run --trace: {e} (the trace has no deadline misses)");
            Ok(0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn miss(what: &str, actual_us: Option<f64>) -> String {
        let m = DeadlineMiss {
            node: "plant".into(),
            tick: 7,
            what: what.into(),
            budget_us: 10_000.0,
            actual_us,
            cause: "test".into(),
            t_ns: 5,
        };
        serde_json::to_string(&m).unwrap_or_default()
    }

    /// A miss that never came (a tick's frames missing: no actual time, `null` in the log)
    /// is an event like any other, not an unreadable log.
    #[test]
    fn a_miss_without_an_actual_time_is_read_back() {
        let path = std::env::temp_dir().join(format!("ddev-trace-{}.jsonl", std::process::id()));
        let log = format!(
            "{}\n{}\n",
            miss("CAN frames", None),
            miss("hop plant", Some(12_000.0))
        );
        assert!(log.contains("\"actual_us\":null"), "{log}");
        std::fs::write(&path, log).unwrap_or_default();
        let mut events = Vec::new();
        let n = miss_events(&path, 0, &|t| t as f64, &mut events);
        let _ = std::fs::remove_file(&path);
        assert_eq!(n.ok(), Some(2));
        assert_eq!(events[0]["name"], "deadline miss: CAN frames");
        assert!(events[0]["args"]["actual_us"].is_null());
        assert_eq!(events[1]["args"]["actual_us"], 12_000.0);
    }
}
