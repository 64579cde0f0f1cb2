//! What `ddev bench latency` and `ddev bench hop` print and write: per hop and end to end
//! p50/p99 of each transport with its ratio to the baseline, the percentile table (CSV), the
//! full distributions (HdrHistogram .hgrm) and latency CDFs on the log 1/(1−p) axis.

use std::path::Path;

use hdrhistogram::Histogram;

use super::transport::HOPS;

/// The percentiles of the CSV and the figure.
const PERCENTILES: [f64; 12] = [
    0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.995, 0.999, 0.9999, 1.0,
];

/// The y axis of a latency CDF: log10(1/(1−p)), so the tail is spread out (1 = p90, 2 = p99,
/// 3 = p99.9), as HdrHistogram's plots draw it.
const CDF_AXIS: &str = "percentile: 1 = p90, 2 = p99, 3 = p99.9, 4 = p99.99";

/// (latency µs, log10(1/(1−p))) from p0 to p99.99 and the maximum (drawn at 1/n).
fn cdf_points(h: &Histogram<u64>) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = (0..=80)
        .map(|i| {
            let y = f64::from(i) * 0.05; // 0 ..= 4
            let p = 1.0 - 10f64.powf(-y);
            (q(h, p), y)
        })
        .collect();
    let n = h.len().max(2) as f64;
    pts.push((h.max() as f64 * 1e-3, n.log10().max(4.0)));
    pts
}

/// HdrHistogram's percentile distribution text (values in µs).
fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = format!(
        "{:>12} {:>14} {:>10} {:>14}\n\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    for v in h.iter_quantiles(1) {
        let p = v.quantile_iterated_to();
        let inv = if p < 1.0 {
            1.0 / (1.0 - p)
        } else {
            f64::INFINITY
        };
        s.push_str(&format!(
            "{:>12.3} {:>14.12} {:>10} {:>14.2}\n",
            v.value_iterated_to() as f64 * 1e-3,
            p,
            v.count_since_last_iteration(),
            inv
        ));
    }
    s.push_str(&format!(
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]\n#[Max     = {:>12.3}, Total count    = {:>12}]\n",
        h.mean() * 1e-3,
        h.stdev() * 1e-3,
        h.max() as f64 * 1e-3,
        h.len()
    ));
    s
}

fn q(h: &Histogram<u64>, p: f64) -> f64 {
    h.value_at_quantile(p) as f64 * 1e-3
}

/// One transport's histograms, a hop each ([`HOPS`]).
pub struct Measured {
    /// Short name (CSV, file names) and the figure's label.
    pub name: &'static str,
    pub label: &'static str,
    pub hops: Vec<Histogram<u64>>,
}

/// The table of every hop (p50 and p99 per transport); each transport's end-to-end p50
/// against UDS's (the baseline); iceoryx2 with semaphore events against the floor, hop by hop.
pub fn print_hops(runs: &[Measured]) {
    ddev_runtime::out!("  {:<18}", "hop (µs)");
    for r in runs {
        ddev_runtime::out!(" {:>20}", format!("{} p50 / p99", r.name));
    }
    let find = |name: &str| runs.iter().find(|r| r.name == name);
    let (sem, floor) = (find("iox2-sem"), find("futex"));
    let p50 = |r: &Measured, i: usize| q(&r.hops[i], 0.5);
    if sem.is_some() && floor.is_some() {
        ddev_runtime::out!(" {:>14}", "sem/futex p50");
    }
    ddev_runtime::outln!();
    for (i, hop) in HOPS.iter().enumerate() {
        ddev_runtime::out!("  {:<18}", hop);
        for r in runs {
            ddev_runtime::out!(
                " {:>20}",
                format!("{:.1} / {:.1}", p50(r, i), q(&r.hops[i], 0.99))
            );
        }
        if let (Some(s), Some(f)) = (sem, floor) {
            ddev_runtime::out!(" {:>14}", format!("{:.2}", p50(s, i) / p50(f, i).max(1e-9)));
        }
        ddev_runtime::outln!();
    }
    let e2e = HOPS.len() - 1;
    let Some(base) = find("uds") else { return };
    let b50 = p50(base, e2e);
    for r in runs.iter().filter(|r| r.name != base.name) {
        let a50 = p50(r, e2e);
        let what = match r.name {
            "futex" => "the floor: no transport beats it",
            _ => "target: ≤ 0.8",
        };
        ddev_runtime::outln!(
            "end to end p50: {} {a50:.1} µs, {} {b50:.1} µs: {}/{} = {:.2} ({what})",
            r.name,
            base.name,
            r.name,
            base.name,
            a50 / b50.max(1e-9)
        );
    }
}

/// The percentile CSV, one .hgrm per transport and hop, and the end-to-end figure.
pub fn write_outputs(runs: &[Measured], out: &Path) -> anyhow::Result<()> {
    let mut csv = String::from("transport,hop,percentile,latency_us\n");
    for (i, hop) in HOPS.iter().enumerate() {
        for r in runs {
            for p in PERCENTILES {
                csv.push_str(&format!("{},{hop},{p},{:.3}\n", r.name, q(&r.hops[i], p)));
            }
        }
    }
    // the full distributions in HdrHistogram's percentile format (.hgrm: what its plotter
    // reads), one file per transport and hop
    for r in runs {
        let name = r.name;
        for (i, h) in r.hops.iter().enumerate() {
            let slug = [
                "clock_ampc",
                "ampc_dyc",
                "dyc_allocator",
                "allocator_bridge",
                "bridge_clock",
                "end_to_end",
            ][i];
            std::fs::write(out.join(format!("{name}_{slug}.hgrm")), hgrm(h))?;
        }
    }
    let csv_path = out.join("latency_percentiles.csv");
    std::fs::write(&csv_path, csv)?;
    let png = out.join("latency_end_to_end.png");
    let e2e = HOPS.len() - 1;
    let s: Vec<_> = runs
        .iter()
        .map(|r| ddev_plot::Series {
            label: r.label,
            points: cdf_points(&r.hops[e2e]),
            reference: false,
        })
        .collect();
    ddev_plot::line_chart(
        &png,
        "end-to-end latency, 4 stages + the way back, 100 Hz",
        "latency (µs)",
        CDF_AXIS,
        &s,
    )?;
    ddev_runtime::outln!(
        "  percentiles {}\n  figure      {}",
        csv_path.display(),
        png.display()
    );
    Ok(())
}

/// The two latencies of a hop cell: from before the producer's write, from data ready.
const FROM: [&str; 2] = ["write", "ready"];

fn of<'a>(c: &'a super::hop::Cell, from: &str) -> &'a Histogram<u64> {
    match from {
        "write" => &c.hist,
        _ => &c.ready,
    }
}

/// `ddev bench hop`'s table: two rows per payload and fan-out (latency from before the
/// producer's write, and from data ready), p50 / p99 per transport, and iceoryx2 (semaphore
/// events) against UDS and against the futex floor at p50.
pub fn print_hop_table(cells: &[super::hop::Cell]) {
    use super::hop::TRANSPORTS;
    let shown: Vec<&str> = TRANSPORTS
        .into_iter()
        .filter(|t| cells.iter().any(|c| c.transport == *t))
        .collect();
    ddev_runtime::out!("  {:>9} {:>4} {:>5}", "payload", "subs", "from");
    for t in &shown {
        ddev_runtime::out!(" {:>18}", format!("{t} p50/p99"));
    }
    ddev_runtime::outln!("  {:>12} {:>14}", "sem/uds p50", "sem/futex p50");
    for row in cells.chunks(shown.len().max(1)) {
        for from in FROM {
            ddev_runtime::out!(
                "  {:>9} {:>4} {:>5}",
                row[0].payload,
                row[0].subscribers,
                from
            );
            for c in row {
                let h = of(c, from);
                ddev_runtime::out!(" {:>18}", format!("{:.1}/{:.1}", q(h, 0.5), q(h, 0.99)));
            }
            let p50 = |t: &str| {
                row.iter()
                    .find(|c| c.transport == t)
                    .map(|c| q(of(c, from), 0.5))
            };
            let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
                (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
                _ => "-".into(),
            };
            ddev_runtime::outln!(
                "  {:>12} {:>14}",
                ratio(p50("iox2-sem"), p50("uds")),
                ratio(p50("iox2-sem"), p50("futex"))
            );
        }
    }
    ddev_runtime::outln!(
        "  (µs; every subscriber's latencies pooled; write: from before the producer writes the \
         payload; ready: from when it has (iceoryx2's loan counted))"
    );
}

/// Every cell's percentiles: transport, payload, subscribers, from (write | ready),
/// percentile, µs.
pub fn write_hop_csv(cells: &[super::hop::Cell], path: &Path) -> anyhow::Result<()> {
    let mut csv = String::from("transport,payload_bytes,subscribers,from,percentile,latency_us\n");
    for c in cells {
        for from in FROM {
            for p in PERCENTILES {
                csv.push_str(&format!(
                    "{},{},{},{from},{p},{:.3}\n",
                    c.transport,
                    c.payload,
                    c.subscribers,
                    q(of(c, from), p)
                ));
            }
        }
    }
    std::fs::write(path, csv)?;
    ddev_runtime::outln!("  percentiles {}", path.display());
    Ok(())
}

/// One CDF figure per payload and fan-out, latency from data ready:
/// `hop_<payload>B_x<subscribers>.png`.
pub fn write_hop_figures(cells: &[super::hop::Cell], out: &Path) -> anyhow::Result<()> {
    let mut keys: Vec<(usize, usize)> = cells.iter().map(|c| (c.payload, c.subscribers)).collect();
    keys.dedup();
    for (payload, subs) in keys {
        let s: Vec<_> = cells
            .iter()
            .filter(|c| c.payload == payload && c.subscribers == subs)
            .map(|c| ddev_plot::Series {
                label: c.transport,
                points: cdf_points(&c.ready),
                reference: false,
            })
            .collect();
        let png = out.join(format!("hop_{payload}B_x{subs}.png"));
        ddev_plot::line_chart(
            &png,
            &format!("one hop, {payload} B to {subs} subscriber(s), 100 Hz, from data ready"),
            "latency (µs)",
            CDF_AXIS,
            &s,
        )?;
    }
    ddev_runtime::outln!(
        "  figures     {}",
        out.join("hop_<payload>B_x<n>.png").display()
    );
    Ok(())
}
