//! The frame every comparison shares: implementations of one operation over a set of recorded
//! cases, checked against each other before criterion times them, and the table of medians
//! read back from criterion's estimates.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::SystemTime;

use criterion::{BenchmarkId, Criterion};

/// One part of the bench: builds its cases, checks and registers its comparisons.
pub type Step = fn(&mut Criterion, &mut Vec<Row>) -> Result<(), String>;

/// Relative tolerance of the equality check, of the reference's largest entry.
pub const TOLERANCE: f64 = 1e-10;

/// One implementation of an operation over cases `0..cases`, with its buffers preallocated.
pub trait Impl {
    /// Compute case `i` into the implementation's own buffers.
    fn run(&mut self, i: usize);
    /// The last result, flattened, for the equality check (may allocate).
    fn result(&self) -> Vec<f64>;
}

/// A compared operation, for the table.
pub struct Row {
    pub group: String,
    pub size: String,
    pub impls: Vec<&'static str>,
}

/// Whether `other` equals `reference` to [`TOLERANCE`] of the reference's largest entry;
/// the difference as that fraction if it does.
pub fn check(what: &str, reference: &[f64], other: &[f64]) -> Result<f64, String> {
    if reference.len() != other.len() {
        return Err(format!(
            "{what}: {} values against {}",
            other.len(),
            reference.len()
        ));
    }
    let scale = reference
        .iter()
        .fold(0.0_f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    let diff = reference
        .iter()
        .zip(other)
        .map(|(a, b)| (a - b).abs())
        .fold(
            0.0_f64,
            |m, v| if v.is_nan() { f64::INFINITY } else { m.max(v) },
        );
    if diff <= TOLERANCE * scale {
        Ok(diff / scale)
    } else {
        Err(format!(
            "{what}: differs by {:.3e} of its largest entry (allowed {TOLERANCE:e})",
            diff / scale
        ))
    }
}

/// Check every implementation against the first on every case, then time each with criterion
/// (cycling through the cases, one per iteration) as `group/<name>/<size>`.
pub fn compare(
    crit: &mut Criterion,
    rows: &mut Vec<Row>,
    group: &str,
    size: &str,
    cases: usize,
    impls: &mut [(&'static str, &mut dyn Impl)],
) -> Result<(), String> {
    if cases == 0 {
        return Err(format!("{group} {size}: no cases"));
    }
    let mut worst = 0.0_f64;
    for i in 0..cases {
        let Some(((_, first), rest)) = impls.split_first_mut() else {
            return Err(format!("{group} {size}: no implementations"));
        };
        first.run(i);
        let reference = first.result();
        for (name, imp) in rest.iter_mut() {
            imp.run(i);
            let diff = check(
                &format!("{group} {size} case {i}: {name}"),
                &reference,
                &imp.result(),
            )?;
            worst = worst.max(diff);
        }
    }
    println!(
        "{group} {size}: {} implementations agree on {cases} cases (largest difference {worst:.1e} of the largest entry)",
        impls.len()
    );
    let mut g = crit.benchmark_group(group);
    for (name, imp) in impls.iter_mut() {
        let mut k = 0usize;
        g.bench_function(BenchmarkId::new(*name, size), |b| {
            b.iter(|| {
                k = (k + 1) % cases;
                imp.run(black_box(k));
                black_box(&*imp);
            })
        });
    }
    g.finish();
    rows.push(Row {
        group: group.to_string(),
        size: size.to_string(),
        impls: impls.iter().map(|(n, _)| *n).collect(),
    });
    Ok(())
}

/// Where criterion writes its estimates (its own rule: `CRITERION_HOME`, else the target
/// directory's `criterion`).
pub fn criterion_dir() -> PathBuf {
    if let Some(home) = std::env::var_os("CRITERION_HOME") {
        return PathBuf::from(home);
    }
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target"));
    target.join("criterion")
}

/// The median criterion estimated for `group/name/size` in this run (written after
/// `started`), ns.
fn median_ns(group: &str, name: &str, size: &str, started: SystemTime) -> Option<f64> {
    let path = criterion_dir()
        .join(group)
        .join(name)
        .join(size)
        .join("new/estimates.json");
    let written = std::fs::metadata(&path).ok()?.modified().ok()?;
    if written < started {
        return None;
    }
    let text = std::fs::read_to_string(&path).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v["median"]["point_estimate"].as_f64()
}

/// The medians of this run and their ratios to faer's (above 1: faer is faster).
pub fn print_table(rows: &[Row], started: SystemTime) {
    println!();
    println!("== medians of this run (ns) and their ratio to faer's (> 1: faer is faster)");
    println!(
        "{:<28} {:<6} {:>12} {:>10} {:>10} {:>14} {:>10}",
        "operation", "size", "hand-written", "nalgebra", "faer", "nalgebra/faer", "hand/faer"
    );
    let fmt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.1}"));
    let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => format!("{:.2}", a / b),
        _ => "-".to_string(),
    };
    for r in rows {
        let get = |n: &str| {
            r.impls
                .contains(&n)
                .then(|| median_ns(&r.group, n, &r.size, started))
                .flatten()
        };
        let (cur, na, fa) = (get("handwritten"), get("nalgebra"), get("faer"));
        if cur.is_none() && na.is_none() && fa.is_none() {
            continue;
        }
        println!(
            "{:<28} {:<6} {:>12} {:>10} {:>10} {:>14} {:>10}",
            r.group,
            r.size,
            fmt(cur),
            fmt(na),
            fmt(fa),
            ratio(na, fa),
            ratio(cur, fa)
        );
    }
}
