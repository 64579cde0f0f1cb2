//! What `ddev run` prints at the end: the run line and the summary (as `ddev sim`), the
//! bridge's safe-state episodes, the per-hop latency, the deadline misses and every node's
//! counters; then where each output went, and which observer lost records.

use std::path::Path;

use ddev_runtime::Clock;
use ddev_runtime::monitor::{DeadlineMiss, NodeReport};
use ddev_stack::RunSpec;
use ddev_stack::latency::{HopStats, format_table};
use ddev_types::{ExitCounter, NodeId};

use super::RunOptions;
use crate::supervisor::Supervisor;
use ddev_record::run_recorder::Recording;

pub fn print_run(
    spec: &RunSpec,
    setup: &ddev_sim::SimSetup,
    sup: &Supervisor,
    rec: &Recording,
    elapsed: f64,
    label: &str,
) -> anyhow::Result<()> {
    let ticks = rec.rows + rec.incomplete;
    let sim_s = ticks as f64 * setup.control_period_s;
    let clock = match spec.topology.clock {
        Clock::Lockstep => "lockstep",
        Clock::Realtime => "realtime",
    };
    ddev_runtime::outln!(
        "ddev run: {} ({label}), {} processes over iceoryx2 in {clock} (prefix {}): {} ticks, {:.1} s simulated in {:.2} s ({:.1}x real time)",
        setup.scenario.name,
        spec.topology.nodes.len(),
        spec.prefix,
        ticks,
        sim_s,
        elapsed,
        sim_s / elapsed.max(1e-9)
    );
    ddev_variant::print_summary(label, &rec.summary);
    ddev_runtime::outln!(
        "  recorded    {} ticks ({} incomplete: a message of the tick missing)",
        rec.rows,
        rec.incomplete
    );
    print_safe_state(&rec.safe_state, setup.control_period_s);
    if let Some(stats) = latency_stats(spec) {
        let realtime = spec.topology.clock == Clock::Realtime;
        let over = match realtime {
            true => "over: the hop's records in deadline_misses.jsonl",
            false => {
                "budgets apply in realtime only: in lockstep each stage waits for the one \
                      before and no deadline is checked"
            }
        };
        ddev_runtime::outln!(
            "per-hop latency, µs (CLOCK_MONOTONIC stamps in each message's header; {} cycles; \
             {over}):",
            stats.first().map_or(0, |h| h.n)
        );
        ddev_runtime::out!("{}", format_table(&stats, realtime));
    }
    print_node_counters(spec, sup);
    Ok(())
}

/// The bridge's per-hop statistics (None: it wrote none, or they cannot be read: said on
/// stderr, naming the file), each hop's "over" from the log.
pub fn latency_stats(spec: &RunSpec) -> Option<Vec<HopStats>> {
    let path = &spec.latency_json;
    if !path.exists() {
        return None;
    }
    let parsed = ddev_vehicle::config::bounded::read(path, 16 << 20)
        .map_err(anyhow::Error::from)
        .and_then(|b| Ok(serde_json::from_slice::<Vec<HopStats>>(&b)?));
    match parsed {
        Ok(mut stats) => {
            over_from_log(&mut stats, &spec.deadline_log);
            Some(stats)
        }
        Err(e) => {
            ddev_runtime::errln!(
                "ddev run: latency {}: {e:#} (no latency table)",
                path.display()
            );
            None
        }
    }
}

/// Each row's "over" is its records in the deadline log, so that the table and the log say
/// the same: `hop <row>` (a stage's own work as the stage timed it, logged by the stage; a
/// transport hop and state→CAN as the bridge timed them from the trace). The bridge's own
/// stage logs as its node, `hop can-bridge`. The log is read line by line within its bounds;
/// what it held besides misses is said on stderr.
fn over_from_log(stats: &mut [HopStats], log: &Path) {
    let whats: Vec<String> = stats
        .iter()
        .map(|h| match h.hop.as_str() {
            "bridge" => "hop can-bridge".to_string(),
            hop => format!("hop {hop}"),
        })
        .collect();
    let mut over = vec![0u64; stats.len()];
    let read = ddev_runtime::monitor::read_log(log, |m: DeadlineMiss| {
        if let Some(i) = whats.iter().position(|w| *w == m.what) {
            over[i] += 1;
        }
    });
    match read {
        Ok(r) => {
            if let Some(skipped) = r.skipped() {
                ddev_runtime::errln!("ddev run: {}: {skipped}", log.display());
            }
        }
        Err(e) => ddev_runtime::errln!("ddev run: {e}"),
    }
    for (h, n) in stats.iter_mut().zip(over) {
        h.over_budget = n;
    }
}

/// The bridge's zero-torque episodes after the first tick (it starts in its safe state until
/// the first valid command).
fn print_safe_state(episodes: &[(u64, u64)], period_s: f64) {
    let outages: Vec<_> = episodes.iter().filter(|(k, _)| *k > 0).collect();
    if outages.is_empty() {
        return;
    }
    let list: Vec<String> = outages
        .iter()
        .take(5)
        .map(|(k, n)| {
            format!(
                "t = {:.2} s for {:.0} ms",
                *k as f64 * period_s,
                *n as f64 * period_s * 1e3
            )
        })
        .collect();
    ddev_runtime::outln!(
        "  safe state  the bridge held zero torque {} time(s): {}{}",
        outages.len(),
        list.join(", "),
        if outages.len() > 5 { ", …" } else { "" }
    );
}

/// The deadline misses of every node, then each node's counters from its exit report.
fn print_node_counters(spec: &RunSpec, sup: &Supervisor) {
    let reports = sup.reports();
    let misses: Vec<String> = reports
        .iter()
        .map(|(n, r, _)| {
            let m = r
                .as_ref()
                .map_or("?".into(), |r| r.counters.deadline_misses.to_string());
            format!("{n} {m}")
        })
        .collect();
    let total: u64 = reports
        .iter()
        .filter_map(|(_, r, _)| r.as_ref())
        .map(|r| r.counters.deadline_misses)
        .sum();
    ddev_runtime::outln!(
        "deadline misses: {total} ({}); log {}",
        misses.join(", "),
        spec.deadline_log.display()
    );
    for (name, r, restarts) in &reports {
        let Some(r) = r else { continue };
        let c = &r.counters;
        let extra: Vec<String> = r
            .extra
            .iter()
            .filter(|(_, v)| *v > 0)
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        ddev_runtime::outln!(
            "  {name:<11} ticks {} · invalid inputs {} · seq gaps {} · fallbacks {} · restarts {restarts}{}{}",
            c.ticks,
            c.invalid_inputs,
            c.seq_gaps,
            c.fallbacks,
            if extra.is_empty() { "" } else { " · " },
            extra.join(" · ")
        );
    }
    for e in &sup.events {
        ddev_runtime::outln!("  supervisor: {e}");
    }
}

/// Where each output went: the CSV, the plant trace and the CAN log (or, for an observer
/// that lost records, how many and its first error), whatever else a node noted, the node
/// logs: the lines to print, and the errors of the outputs that are incomplete.
pub fn outputs(
    spec: &RunSpec,
    sup: &Supervisor,
    rec: &Recording,
    dir: &Path,
    csv_path: &Path,
) -> (Vec<String>, Vec<String>) {
    let (mut lines, mut lost) = recorder_lines(rec, csv_path);
    let reports = sup.reports();
    observer_lines(spec, &reports, dir, &mut lines, &mut lost);
    // whatever else a node had to say (e.g. latency.json not written)
    for (node, r, _) in &reports {
        for n in r
            .iter()
            .flat_map(|r| &r.notes)
            .filter(|n| !lost.contains(n))
        {
            lines.push(format!("  {node:<11} {n}"));
        }
    }
    lines.push(format!("  node logs   {}/<node>.log", dir.display()));
    (lines, lost)
}

/// The recorder's outputs: the CSV, the MCAP recording, the live view; and what of them was
/// lost.
fn recorder_lines(rec: &Recording, csv_path: &Path) -> (Vec<String>, Vec<String>) {
    let mut lines = Vec::new();
    match &rec.csv_error {
        None => lines.push(format!("  csv         {}", csv_path.display())),
        Some(e) => lines.push(format!(
            "  csv         INCOMPLETE: {} write(s) failed, the first: {e}",
            rec.csv_failed
        )),
    }
    let mut lost: Vec<String> = rec.csv_error.iter().cloned().collect();
    match rec
        .outputs
        .mcap
        .as_ref()
        .map(|m| m.describe("  mcap        "))
    {
        Some(Ok(line)) => lines.push(line),
        Some(Err(e)) => {
            lines.push(format!(
                "  mcap        INCOMPLETE: {} write(s) failed, the first: {e}",
                rec.outputs.mcap.as_ref().map_or(0, |m| m.errors.failed)
            ));
            lost.push(e);
        }
        None => {}
    }
    if let Some(l) = &rec.outputs.live {
        lines.push(format!("  live view   {l}"));
    }
    (lines, lost)
}

/// The nodes' own observers (the plant trace, the CAN log): where each went, or how many of
/// its records were not written and the node's word for the first.
fn observer_lines(
    spec: &RunSpec,
    reports: &[(NodeId, Option<NodeReport>, u32)],
    dir: &Path,
    lines: &mut Vec<String>,
    lost: &mut Vec<String>,
) {
    let report_of = |node: NodeId| {
        reports
            .iter()
            .filter(|(n, ..)| *n == node)
            .find_map(|(_, r, _)| r.clone())
    };
    let observers = [
        (
            "plant trace",
            NodeId::Plant,
            ExitCounter::PlantTraceWriteFailures.name(),
            &spec.plant_csv,
            "",
            true,
        ),
        (
            "CAN log    ",
            NodeId::CanBridge,
            ExitCounter::CanLogWriteFailures.name(),
            &spec.can_log,
            " (candump -L; replay with canplayer on a machine with vcan)",
            spec.topology.can.log,
        ),
    ];
    for (label, node, key, path, note, _) in observers.into_iter().filter(|o| o.5) {
        let r = report_of(node);
        let failed: u64 = r
            .iter()
            .flat_map(|r| &r.extra)
            .filter(|(k, _)| k == key)
            .map(|(_, v)| *v)
            .sum();
        if failed == 0 {
            lines.push(format!("  {label} {}{note}", path.display()));
            continue;
        }
        // the node's own word for it (path and error), from its exit report
        let head = format!("{}: ", path.display());
        let first = r
            .iter()
            .flat_map(|r| &r.notes)
            .find(|n| n.starts_with(&head))
            .cloned()
            .unwrap_or_else(|| format!("{}: see {}/{node}.log", path.display(), dir.display()));
        lines.push(format!(
            "  {label} INCOMPLETE: {failed} record(s) not written, the first: {first}"
        ));
        lost.push(first);
    }
}

/// What a run that ended leaves for its report.
pub(super) struct Ended<'a> {
    pub spec: &'a RunSpec,
    pub setup: &'a ddev_sim::SimSetup,
    pub label: &'a str,
    pub csv_path: &'a Path,
    pub sup: &'a Supervisor,
    pub recording: &'a Recording,
    pub elapsed: f64,
}

/// The report, as text or `--json`, with the outputs and the trace; returns what of the
/// recording was lost.
pub(super) fn print_report(
    args: &RunOptions,
    e: &Ended<'_>,
    dir: &Path,
) -> anyhow::Result<Vec<String>> {
    let (lines, lost) = outputs(e.spec, e.sup, e.recording, dir, e.csv_path);
    let trace = match &args.trace {
        Some(path) => Some((
            path,
            crate::trace::write_chrome_trace(&e.spec.cycles_dir, &e.spec.deadline_log, path)?,
        )),
        None => None,
    };
    let faults = &args.variant.faults;
    if args.json {
        let facts = super::report_json::RunFacts {
            spec: e.spec,
            setup: e.setup,
            sup: e.sup,
            rec: e.recording,
            elapsed_s: e.elapsed,
            label: e.label,
            csv: e.csv_path,
            trace: trace.as_ref().map(|(p, _)| p.as_path()),
            incomplete: &lost,
        };
        let mut j = super::report_json::run_json(&facts)?;
        j["faults"] = faults
            .iter()
            .map(|f| f.to_string())
            .collect::<Vec<_>>()
            .into();
        ddev_runtime::outln!("{j}");
        return Ok(lost);
    }
    print_run(e.spec, e.setup, e.sup, e.recording, e.elapsed, e.label)?;
    for f in faults {
        ddev_runtime::outln!("  fault       {f}");
    }
    for l in &lines {
        ddev_runtime::outln!("{l}");
    }
    if let Some((path, (slices, misses))) = &trace {
        ddev_runtime::outln!(
            "  trace       {} ({slices} cycle slices, {misses} deadline misses; open in ui.perfetto.dev)",
            path.display()
        );
    }
    Ok(lost)
}

/// The run's end: a lost part of the recording or a signal fails it (control ran to the end
/// in the first case; the results printed are partial in the second).
pub(super) fn verdict(
    lost: &[String],
    recording: &Recording,
    spec: &RunSpec,
) -> anyhow::Result<()> {
    if !lost.is_empty() {
        anyhow::bail!(
            "the recording is incomplete ({}); control ran to the end",
            lost.join("; ")
        );
    }
    anyhow::ensure!(
        !recording.interrupted && !ddev_runtime::signals::termination_requested(),
        "interrupted by a signal after {} of {} ticks (the results above are partial)",
        recording.rows + recording.incomplete,
        spec.tick_limit()
    );
    Ok(())
}
