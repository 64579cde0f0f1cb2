//! `ddev monitor`: a live view of a running stack — every node's Health (state, rate, last
//! tick, deadline misses, invalid inputs, seq gaps, fallbacks, last solver status) and the
//! per-hop latency of the last refresh interval (the bridge hop and state→CAN included), from
//! the trace the bridge's Health carries: every stamp of the tick's pipeline.
//! Attaches to a run by its prefix (`--prefix`, or the `run.toml` in `--out`).

use std::time::{Duration, Instant};

use ddev_runtime::Sub;
use ddev_stack::latency::{HopLatency, format_table};
use ddev_types::{HEALTH, Health, NodeState, SolverStatus};

#[derive(Clone, Debug)]
pub struct MonitorOptions {
    pub run: crate::attach::RunRef,
    /// Refresh interval, ms.
    pub interval_ms: u64,
    /// Stop after this many refreshes (default: until Ctrl-C).
    pub count: Option<u64>,
}

#[derive(Default, Clone, Copy)]
struct Seen {
    last: Option<Health>,
    /// alive counter at the previous refresh
    prev_alive: Option<u64>,
}

fn state_name(h: &Health) -> &'static str {
    match NodeState::from_u8(h.state) {
        Some(NodeState::Starting) => "starting",
        Some(NodeState::Running) => "running",
        Some(NodeState::SafeState) => "SAFE STATE",
        Some(NodeState::Stopping) => "stopping",
        None => "?",
    }
}

fn status_name(code: u8) -> String {
    SolverStatus::from_u8(code).map_or_else(|| "?".into(), |s| format!("{s:?}"))
}

pub fn run(args: &MonitorOptions) -> anyhow::Result<()> {
    let run = args.run.resolve()?;
    let prefix = run.prefix.clone();
    anyhow::ensure!(
        (50..=3_600_000).contains(&args.interval_ms),
        "--interval-ms {}: allowed 50..=3600000 (an hour)",
        args.interval_ms
    );
    let node = run.node("monitor")?;
    let health: Vec<Sub<Health>> = HEALTH
        .iter()
        .map(|t| Sub::open_buffered(&node, t, 16))
        .collect::<Result<_, _>>()?;
    let bridge = HEALTH
        .iter()
        .position(|t| t.producer == ddev_types::NodeId::CanBridge);
    let mut seen = [Seen::default(); HEALTH.len()];
    // budgets are not the monitor's to judge
    let budgets = ddev_stack::spec::Budgets {
        transport_us: f64::MAX,
        ampc_us: f64::MAX,
        dyc_us: f64::MAX,
        allocator_us: f64::MAX,
        bridge_us: f64::MAX,
        end_to_end_us: f64::MAX,
    };
    let tty = std::io::IsTerminal::is_terminal(&std::io::stdout());
    let interval = Duration::from_millis(args.interval_ms);
    let mut refreshes = 0;
    loop {
        let start = Instant::now();
        let mut lat = HopLatency::new(budgets)?;
        while start.elapsed() < interval {
            std::thread::sleep(Duration::from_millis(5));
            if ddev_runtime::signals::termination_requested() {
                return Ok(()); // Ctrl-C
            }
            for (i, (s, sub)) in seen.iter_mut().zip(&health).enumerate() {
                sub.drain(|h| {
                    s.last = Some(h);
                    // the bridge's Health carries the tick's whole trace
                    if Some(i) == bridge {
                        lat.record(&h.header.trace, |_| {});
                    }
                })?;
            }
        }
        let dt = start.elapsed().as_secs_f64();
        let mut table = health_table(&prefix, dt, &mut seen);
        table.push_str(&latency_table(&lat.report()));
        if tty {
            ddev_runtime::out!("\x1b[H\x1b[2J");
        }
        ddev_runtime::outln!("{table}");
        refreshes += 1;
        // one whole interval without a single Health: there is no run to look at (and the
        // files this monitor's own node made under the prefix go with it)
        if seen.iter().all(|s| s.last.is_none()) {
            drop((health, node));
            crate::cleanup::remove_if_unused(&run.root, &prefix);
            anyhow::bail!(
                "no node under prefix {prefix} published Health in {dt:.1} s: no run there? \
                 (`ddev run` prints its prefix; `--out DIR` reads it from DIR/run.toml)"
            );
        }
        if args.count.is_some_and(|c| refreshes >= c) {
            return Ok(());
        }
    }
}

/// One row per node from its latest Health; the rate from the alive counter's advance over
/// the interval `dt`.
fn health_table(prefix: &str, dt: f64, seen: &mut [Seen]) -> String {
    let mut table = format!(
        "ddev monitor — prefix {prefix}, every {:.1} s\n  {:<11} {:<10} {:>8} {:>9} {:>8} {:>8} {:>7} {:>9}  {}\n",
        dt,
        "node",
        "state",
        "rate Hz",
        "last tick",
        "misses",
        "invalid",
        "gaps",
        "fallbacks",
        "last status"
    );
    for (t, s) in HEALTH.iter().zip(seen.iter_mut()) {
        let Some(h) = s.last else {
            table.push_str(&format!("  {:<11} (no health yet)\n", t.producer));
            continue;
        };
        let rate = s.prev_alive.map_or("-".to_string(), |p| {
            format!("{:.1}", h.alive_counter.saturating_sub(p) as f64 / dt)
        });
        s.prev_alive = Some(h.alive_counter);
        table.push_str(&format!(
            "  {:<11} {:<10} {:>8} {:>9} {:>8} {:>8} {:>7} {:>9}  {}\n",
            t.producer,
            state_name(&h),
            rate,
            h.header.seq,
            h.deadline_misses,
            h.invalid_inputs,
            h.seq_gaps,
            h.fallbacks,
            status_name(h.last_status)
        ));
    }
    table
}

/// The per-hop latency of the interval, without the budget columns (not the monitor's to
/// judge) and without hops that saw nothing (the frames leave before the bridge stamps
/// "sent": its own hop shows in the run's latency.json, not here).
fn latency_table(stats: &[ddev_stack::latency::HopStats]) -> String {
    let mut table = String::new();
    if stats.first().is_none_or(|h| h.n == 0) {
        return table;
    }
    table.push_str("per-hop latency over the interval, µs:\n");
    for (i, line) in format_table(stats, true).lines().enumerate() {
        if i > 0 && stats.get(i - 1).is_some_and(|h| h.n == 0) {
            continue;
        }
        let keep: String = line.chars().take(70).collect();
        table.push_str(keep.trim_end());
        table.push('\n');
    }
    table
}
