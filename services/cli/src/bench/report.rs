//! What `ddev bench latency` prints and writes: per hop and end to end p50/p99/p99.9/max of
//! both transports with the UDS/iceoryx2 ratio, the percentile table (CSV), the full
//! distributions (HdrHistogram .hgrm) and a PNG of the end-to-end distributions.

use std::path::Path;

use hdrhistogram::Histogram;

use super::transport::HOPS;

/// The percentiles of the CSV and the figure.
const PERCENTILES: [f64; 12] = [
    0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 0.95, 0.99, 0.995, 0.999, 0.9999, 1.0,
];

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

/// The table of every hop, then the end-to-end ratio.
pub fn print_hops(iox: &[Histogram<u64>], uds: &[Histogram<u64>]) {
    println!(
        "  {:<18} {:>22} {:>22} {:>22} {:>22}  {:>9}",
        "hop (µs)",
        "p50 iox2 / uds",
        "p99 iox2 / uds",
        "p99.9 iox2 / uds",
        "max iox2 / uds",
        "uds/iox2"
    );
    for (i, hop) in HOPS.iter().enumerate() {
        let (a_, b) = (&iox[i], &uds[i]);
        println!(
            "  {:<18} {:>10.1} / {:<9.1} {:>10.1} / {:<9.1} {:>10.1} / {:<9.1} {:>10.1} / {:<9.1}  {:>8.2}x",
            hop,
            q(a_, 0.5),
            q(b, 0.5),
            q(a_, 0.99),
            q(b, 0.99),
            q(a_, 0.999),
            q(b, 0.999),
            a_.max() as f64 * 1e-3,
            b.max() as f64 * 1e-3,
            q(b, 0.5) / q(a_, 0.5).max(1e-9)
        );
    }
    let e2e = HOPS.len() - 1;
    let ratio = q(&uds[e2e], 0.5) / q(&iox[e2e], 0.5).max(1e-9);
    println!(
        "end to end p50: iceoryx2 {:.1} µs, UDS {:.1} µs: UDS/iceoryx2 = {ratio:.2} ({}; target: iceoryx2 ≥ 3x lower)",
        q(&iox[e2e], 0.5),
        q(&uds[e2e], 0.5),
        if ratio >= 1.0 {
            format!("iceoryx2 {ratio:.2}x lower")
        } else {
            format!("iceoryx2 {:.2}x higher", 1.0 / ratio)
        }
    );
}

/// The percentile CSV, one .hgrm per transport and hop, and the end-to-end figure.
pub fn write_outputs(
    iox: &[Histogram<u64>],
    uds: &[Histogram<u64>],
    out: &Path,
) -> anyhow::Result<()> {
    let mut csv = String::from("transport,hop,percentile,latency_us\n");
    for (i, hop) in HOPS.iter().enumerate() {
        for (name, h) in [("iox2", &iox[i]), ("uds", &uds[i])] {
            for p in PERCENTILES {
                csv.push_str(&format!("{name},{hop},{p},{:.3}\n", q(h, p)));
            }
        }
    }
    // the full distributions in HdrHistogram's percentile format (.hgrm: what its plotter
    // reads), one file per transport and hop
    for (name, hists) in [("iox2", iox), ("uds", uds)] {
        for (i, h) in hists.iter().enumerate() {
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
    let points = |h: &Histogram<u64>| PERCENTILES.iter().map(|p| (q(h, *p), p * 100.0)).collect();
    let s = [
        crate::plot::Series {
            label: "iceoryx2",
            points: points(&iox[e2e]),
            reference: false,
        },
        crate::plot::Series {
            label: "Unix domain sockets",
            points: points(&uds[e2e]),
            reference: false,
        },
    ];
    crate::plot::line_chart(
        &png,
        "end-to-end latency, 4 stages + the way back, 100 Hz",
        "latency (µs)",
        "percentile",
        &s,
    )?;
    println!(
        "  percentiles {}\n  figure      {}",
        csv_path.display(),
        png.display()
    );
    Ok(())
}
