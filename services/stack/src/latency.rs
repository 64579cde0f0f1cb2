//! Per-hop latency of every cycle from the `Trace` stamps (HDR histograms, ns), the budget
//! check that names the hop a late cycle spent its time in, and the report `ddev run` prints.

use ddev_types::{Stamp, Trace};
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::spec::Budgets;

/// The hops of one cycle: between two stamps, with the budget that applies.
#[derive(Debug, Clone, Copy)]
pub struct Hop {
    pub name: &'static str,
    pub from: Stamp,
    pub to: Stamp,
    /// A transport hop (between processes) rather than a stage's own work.
    pub transport: bool,
}

const fn hop(name: &'static str, from: Stamp, to: Stamp, transport: bool) -> Hop {
    Hop {
        name,
        from,
        to,
        transport,
    }
}

/// Pipeline order; the last entry is end to end.
pub const HOPS: [Hop; 9] = [
    hop(
        "plant→ampc",
        Stamp::StatePublished,
        Stamp::AmpcReceived,
        true,
    ),
    hop("ampc", Stamp::AmpcReceived, Stamp::AmpcPublished, false),
    hop("ampc→dyc", Stamp::AmpcPublished, Stamp::DycReceived, true),
    hop("dyc", Stamp::DycReceived, Stamp::DycPublished, false),
    hop(
        "dyc→allocator",
        Stamp::DycPublished,
        Stamp::AllocatorReceived,
        true,
    ),
    hop(
        "allocator",
        Stamp::AllocatorReceived,
        Stamp::AllocatorPublished,
        false,
    ),
    hop(
        "allocator→bridge",
        Stamp::AllocatorPublished,
        Stamp::BridgeReceived,
        true,
    ),
    hop("bridge", Stamp::BridgeReceived, Stamp::BridgeSent, false),
    hop("state→CAN", Stamp::StatePublished, Stamp::BridgeSent, false),
];

fn budget_us(b: &Budgets, i: usize) -> f64 {
    match HOPS[i].name {
        "ampc" => b.ampc_us,
        "dyc" => b.dyc_us,
        "allocator" => b.allocator_us,
        "bridge" => b.bridge_us,
        "state→CAN" => b.end_to_end_us,
        _ => b.transport_us,
    }
}

/// A hop over its budget in one cycle: the hop, its budget and what it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OverBudget {
    pub hop: &'static str,
    pub budget_us: f64,
    pub actual_us: f64,
}

/// Histograms of every hop, allocated once (recording does not allocate).
pub struct HopLatency {
    hist: Vec<Histogram<u64>>,
    over: [u64; HOPS.len()],
    budgets: Budgets,
}

/// Percentiles of one hop, µs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HopStats {
    pub hop: String,
    pub n: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub budget_us: f64,
    pub over_budget: u64,
}

impl HopLatency {
    pub fn new(budgets: Budgets) -> Result<Self, ddev_runtime::RuntimeError> {
        let hist = HOPS
            .iter()
            .map(|_| {
                // 1 ns … 60 s at 3 significant digits
                Histogram::new_with_bounds(1, 60_000_000_000, 3).map_err(|e| {
                    ddev_runtime::RuntimeError::Node {
                        name: "latency".into(),
                        reason: e.to_string(),
                    }
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            hist,
            over: [0; HOPS.len()],
            budgets,
        })
    }

    /// Record one cycle's trace and call `over` for every transport hop (and the end-to-end
    /// time) over its budget: those the bridge logs as deadline misses, and the ones counted
    /// as over budget here. A stage's own work is checked (and logged) by the stage itself,
    /// so its rows count nothing here (`ddev run`'s table takes them from the stages' log).
    pub fn record(&mut self, t: &Trace, mut over: impl FnMut(OverBudget)) {
        for (i, h) in HOPS.iter().enumerate() {
            let Some(ns) = t.span_ns(h.from, h.to) else {
                continue;
            };
            let _ = self.hist[i].record(ns.max(1));
            let budget = budget_us(&self.budgets, i);
            let actual = ns as f64 * 1e-3;
            if actual > budget && (h.transport || i == HOPS.len() - 1) {
                self.over[i] += 1;
                over(OverBudget {
                    hop: h.name,
                    budget_us: budget,
                    actual_us: actual,
                });
            }
        }
    }

    pub fn report(&self) -> Vec<HopStats> {
        HOPS.iter()
            .enumerate()
            .map(|(i, h)| {
                let q = |p: f64| self.hist[i].value_at_quantile(p) as f64 * 1e-3;
                HopStats {
                    hop: h.name.to_string(),
                    n: self.hist[i].len(),
                    p50_us: q(0.5),
                    p99_us: q(0.99),
                    p999_us: q(0.999),
                    max_us: self.hist[i].max() as f64 * 1e-3,
                    budget_us: budget_us(&self.budgets, i),
                    over_budget: self.over[i],
                }
            })
            .collect()
    }
}

/// The table `ddev run` prints. `counted`: whether the budgets were checked (realtime); in
/// lockstep every stage waits for the one before and no deadline applies, so the "over"
/// column says `-` rather than a 0 that would read as "within budget".
pub fn format_table(stats: &[HopStats], counted: bool) -> String {
    let mut s = format!(
        "  {:<18} {:>7} {:>9} {:>9} {:>9} {:>10} {:>9} {:>6}\n",
        "hop", "n", "p50 µs", "p99 µs", "p99.9 µs", "max µs", "budget", "over"
    );
    for h in stats {
        let over = match counted {
            true => h.over_budget.to_string(),
            false => "-".to_string(),
        };
        s.push_str(&format!(
            "  {:<18} {:>7} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>9.0} {:>6}\n",
            h.hop, h.n, h.p50_us, h.p99_us, h.p999_us, h.max_us, h.budget_us, over
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn budgets() -> Budgets {
        Budgets {
            transport_us: 100.0,
            ampc_us: 1000.0,
            dyc_us: 100.0,
            allocator_us: 100.0,
            bridge_us: 100.0,
            end_to_end_us: 5000.0,
        }
    }

    #[test]
    fn every_hop_is_measured_and_the_late_one_is_named() {
        let mut lat = HopLatency::new(budgets()).unwrap();
        // stamps 10 µs apart, except the AMPC, which takes 2 ms in the second cycle, and the
        // hop to the DYC, 500 µs in the third
        for (ampc_ns, hop_ns) in [
            (50_000u64, 10_000u64),
            (2_000_000, 10_000),
            (50_000, 500_000),
        ] {
            let mut t = Trace::default();
            let mut now = 1_000_000u64;
            for s in Stamp::ALL {
                now += match s {
                    Stamp::AmpcPublished => ampc_ns,
                    Stamp::DycReceived => hop_ns,
                    _ => 10_000,
                };
                t.stamp(s, now);
            }
            let mut over = Vec::new();
            lat.record(&t, |o| over.push(o));
            if hop_ns > 100_000 {
                assert_eq!(over.len(), 1, "{over:?}");
                assert_eq!(over[0].hop, "ampc→dyc");
                assert!((over[0].actual_us - 500.0).abs() < 1e-9);
            } else {
                // the AMPC's own 2 ms are its to report, not the bridge's
                assert!(over.is_empty(), "{over:?}");
            }
        }
        let r = lat.report();
        assert_eq!(r.len(), HOPS.len());
        assert!(r.iter().all(|h| h.n == 3));
        let ampc = &r[1];
        assert_eq!(ampc.over_budget, 0, "the stage's own to count");
        // HDR keeps 3 significant digits
        assert!((ampc.max_us - 2000.0).abs() < 2.0, "{}", ampc.max_us);
        assert_eq!(r[2].over_budget, 1, "ampc→dyc");
        assert!((r[0].p50_us - 10.0).abs() < 0.01, "{}", r[0].p50_us);
        assert!(format_table(&r, true).contains("allocator→bridge"));
        let last = |t: String| {
            t.lines()
                .nth(3)
                .unwrap()
                .split_whitespace()
                .last()
                .unwrap()
                .to_string()
        };
        assert_eq!(last(format_table(&r, true)), "1", "ampc→dyc counted");
        assert_eq!(
            last(format_table(&r, false)),
            "-",
            "not counted in lockstep"
        );
    }
}
