//! `ddev limits`: per controller and road friction, the highest entry speed at which the
//! vehicle passes an ISO 3888 lane change — no cone struck and no gate missed (the score of
//! `ddev_vehicle::path::cones`) — found by bisection to 1 km/h; runs in parallel over the
//! cores. The speed is held constant over the course (ISO 3888-1 drives it at constant
//! speed). One table (stdout and `limits.md`), `limits.csv`, and a figure (`limits.png`).
//! `--shard I/N` runs part of the (controller, μ) bisections; `ddev merge` writes the table.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use ddev_plant::Friction;
use ddev_sim::{SimSetup, Simulation};
use ddev_vehicle::config::embedded;
use ddev_vehicle::{Path, SpeedProfile};
use rayon::prelude::*;

use crate::shard::{self, Shard};
use ddev_plot::{Figure, Palette, Series, draw};
use ddev_variant::{Controller, Variant};

/// The command's name in a shard file.
pub const COMMAND: &str = "limits";

#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct LimitsOptions {
    /// ISO 3888 scenario whose course and vehicle width are driven (its speed and friction
    /// are replaced); default: the embedded ISO 3888-1 lane change.
    pub scenario: Option<PathBuf>,
    /// Road friction coefficients, one column each.
    pub mu: Vec<f64>,
    /// Lowest entry speed tried, km/h.
    pub min_kmh: u32,
    /// Highest entry speed tried, km/h.
    pub max_kmh: u32,
    /// Also drive every speed from the lowest to the limit found and list the ones that fail
    /// (bisection assumes that a pass lies below every fail; this shows where it does not).
    pub check_below: bool,
    /// Output folder (limits.md, limits.csv, limits.png).
    pub out: PathBuf,
    /// Run only part I (from 0) of N of the bisections and write their results to
    /// `<out>/limits.shard-I-of-N.json`; `ddev merge` turns the N files into the table.
    #[serde(skip)]
    pub shard: Option<Shard>,
}

/// The controllers compared, labelled: LTV MPC, AMPC and the friction-aware AMPC (its table
/// over speed and the road μ it is told), each without and with DYC, and the
/// steering-failure fallback (AMPC + DYC with the steering failed from the entry: the front
/// wheels castoring, or jammed straight ahead) — the fallback also slows the vehicle, so its
/// rows are entry speeds.
fn variants() -> Vec<(String, Variant)> {
    let v = |controller, dyc| Variant {
        controller,
        dyc,
        ..Default::default()
    };
    let failed = |how: &str| {
        let mut a = v(Controller::Ampc, true);
        if let Ok(f) = format!("steering:{how}@0").parse() {
            a.faults.push(f);
        }
        (format!("ampc_dyc_steering_{how}"), a)
    };
    let mut list: Vec<(String, Variant)> = [
        v(Controller::LtvMpc, false),
        v(Controller::LtvMpc, true),
        v(Controller::Ampc, false),
        v(Controller::Ampc, true),
        v(Controller::AmpcMu, false),
        v(Controller::AmpcMu, true),
    ]
    .into_iter()
    .map(|a| (a.label(), a))
    .collect();
    list.push(failed("free"));
    list.push(failed("stuck"));
    list
}

/// What bisection found for one controller on one road.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
enum Limit {
    /// Passes at this speed and fails 1 km/h above it.
    Passes(u32),
    /// Fails already at the lowest speed tried.
    Below(u32),
    /// Passes even at the highest speed tried.
    AtLeast(u32),
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Limit::Passes(v) => write!(f, "{v}"),
            Limit::Below(v) => write!(f, "< {v}"),
            Limit::AtLeast(v) => write!(f, ">= {v}"),
        }
    }
}

/// One bisection's result: the limit, and the speeds below it that fail (`--check-below`).
type Found = (Limit, Vec<u32>);

pub fn run(args: &LimitsOptions) -> anyhow::Result<()> {
    let study = Study::new(args)?;
    let mine = Shard::select(args.shard, study.jobs.len());
    let found = study.run(args, &mine)?;
    match args.shard {
        Some(s) => {
            let given = LimitsOptions {
                shard: None,
                ..args.clone()
            };
            let results = mine.into_iter().zip(found).collect();
            shard::write(&args.out, COMMAND, s, study.jobs.len(), &given, results)?;
            Ok(())
        }
        None => study.report(args, found),
    }
}

/// The table of a study run in shards, from their files.
pub fn merge(files: &[PathBuf], out: Option<PathBuf>) -> anyhow::Result<()> {
    let (args, found): (LimitsOptions, Vec<Found>) = shard::read_all(files, COMMAND, out)?;
    let study = Study::new(&args)?;
    anyhow::ensure!(
        found.len() == study.jobs.len(),
        "the shards hold {} bisections, the study of their arguments has {}",
        found.len(),
        study.jobs.len()
    );
    study.report(&args, found)
}

impl shard::Arguments for LimitsOptions {
    fn replace_out(&mut self, out: Option<PathBuf>) -> Option<PathBuf> {
        Some(std::mem::replace(&mut self.out, out.unwrap_or_default()))
    }
}

/// The course, the controllers and the (controller, μ) bisections of a run of `ddev limits`.
struct Study {
    scenario: ddev_plant::Scenario,
    path: Path,
    variants: Vec<(String, Variant)>,
    jobs: Vec<(usize, usize)>,
}

impl Study {
    fn new(args: &LimitsOptions) -> anyhow::Result<Self> {
        check(args)?;
        let scenario =
            ddev_variant::load_scenario(args.scenario.as_ref(), embedded::SCENARIO_ISO3888_1)?;
        if scenario.path.gates().is_none() {
            anyhow::bail!(
                "{}: not an ISO 3888 course (path kind iso3888_1 or iso3888_2)",
                scenario.name
            );
        }
        let path = scenario.build_path();
        let variants = variants();
        let jobs: Vec<(usize, usize)> = (0..variants.len())
            .flat_map(|v| (0..args.mu.len()).map(move |m| (v, m)))
            .collect();
        ddev_runtime::outln!(
            "ddev limits: {} on mu {:?}, {} controllers, entry speeds {}..{} km/h by bisection",
            scenario.name,
            args.mu,
            variants.len(),
            args.min_kmh,
            args.max_kmh
        );
        Ok(Self {
            scenario,
            path,
            variants,
            jobs,
        })
    }

    /// The bisections `which` (indices into `jobs`), in parallel with a progress bar.
    fn run(&self, args: &LimitsOptions, which: &[usize]) -> anyhow::Result<Vec<Found>> {
        let bar = indicatif::ProgressBar::new(which.len() as u64);
        let found: Vec<anyhow::Result<Found>> = which
            .par_iter()
            .map(|&j| {
                let (v, m) = self.jobs[j];
                let mut setup = self.variants[v].1.setup(None)?;
                let faults = std::mem::take(&mut setup.scenario.faults);
                setup.scenario = self.scenario.clone();
                setup.scenario.faults.extend(faults);
                setup.scenario.friction = Friction::Uniform { mu: args.mu[m] };
                let path = &self.path;
                let limit = bisect(args.min_kmh, args.max_kmh, |kmh| passes(&setup, path, kmh))?;
                let mut fails_below = Vec::new();
                if let (true, Limit::Passes(top) | Limit::AtLeast(top)) = (args.check_below, limit)
                {
                    for kmh in args.min_kmh..top {
                        if !passes(&setup, path, kmh)? {
                            fails_below.push(kmh);
                        }
                    }
                }
                bar.inc(1);
                Ok((limit, fails_below))
            })
            .collect();
        bar.finish_and_clear();
        found.into_iter().collect()
    }

    /// The table (stdout, limits.md), limits.csv and limits.png of every bisection's result.
    fn report(&self, args: &LimitsOptions, found: Vec<Found>) -> anyhow::Result<()> {
        let mut table = vec![vec![Limit::Below(0); args.mu.len()]; self.variants.len()];
        let labels: Vec<String> = self.variants.iter().map(|(l, _)| l.clone()).collect();
        let mut exceptions = String::new();
        for (&(v, m), (limit, fails_below)) in self.jobs.iter().zip(found) {
            table[v][m] = limit;
            if !fails_below.is_empty() {
                let _ = writeln!(
                    exceptions,
                    "- {} on mu = {}: fails below its limit at {fails_below:?} km/h",
                    labels[v], args.mu[m]
                );
            }
        }
        let mut md = markdown(&self.scenario.name, &args.mu, &labels, &table);
        if args.check_below {
            md += if exceptions.is_empty() {
                "
Every speed from the lowest tried to each limit passes.
"
            } else {
                "
Not monotone (a lower speed fails):
"
            };
            md += &exceptions;
        }
        ddev_runtime::out!("{md}");
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("{}: cannot create", args.out.display()))?;
        std::fs::write(args.out.join("limits.md"), &md)?;
        std::fs::write(args.out.join("limits.csv"), csv(&args.mu, &labels, &table))?;
        let mut fig = Figure::new(
            format!(
                "{}: highest entry speed with no cone struck",
                self.scenario.name
            ),
            "road friction mu",
            "entry speed (km/h)",
            Vec::new(),
        );
        // one style per controller from its place in the study's list, as in every study
        let palette = Palette::new(labels.iter().map(String::as_str));
        for (label, row) in labels.iter().zip(&table) {
            let points = args
                .mu
                .iter()
                .zip(row)
                .filter_map(|(mu, l)| match l {
                    Limit::Passes(v) | Limit::AtLeast(v) => Some((*mu, f64::from(*v))),
                    Limit::Below(_) => None,
                })
                .collect();
            let series = Series {
                label,
                points,
                reference: false,
            };
            fig.push_styled(series, palette.style(label));
        }
        draw(&args.out.join("limits.png"), &fig)?;
        ddev_runtime::outln!("  wrote {}/limits.{{md,csv,png,svg}}", args.out.display());
        Ok(())
    }
}

fn check(args: &LimitsOptions) -> anyhow::Result<()> {
    if args.mu.is_empty() || args.mu.iter().any(|m| !(0.05..=1.5).contains(m)) {
        anyhow::bail!("--mu {:?}: allowed values in [0.05, 1.5]", args.mu);
    }
    if args.min_kmh < 5 || args.max_kmh > 300 || args.min_kmh >= args.max_kmh {
        anyhow::bail!(
            "--min-kmh {} --max-kmh {}: allowed 5 <= min < max <= 300",
            args.min_kmh,
            args.max_kmh
        );
    }
    Ok(())
}

/// Whether the course is passed at entry speed `kmh`, held or — when the scenario coasts
/// (ISO 3888-2) — released where the scenario releases it (duration: the path at that speed).
fn passes(base: &SimSetup, path: &Path, kmh: u32) -> anyhow::Result<bool> {
    let mut s = base.clone();
    let v = f64::from(kmh) / 3.6;
    let speed_kmh = f64::from(kmh);
    s.scenario.speed = match base.scenario.speed {
        SpeedProfile::CoastFrom { from_m, .. } => SpeedProfile::CoastFrom { speed_kmh, from_m },
        _ => SpeedProfile::Constant { speed_kmh },
    };
    s.scenario.initial.vx_mps = None;
    // a run whose steering fails is slowed by the fallback, a coasting one by the road: give
    // it the time to the course's end
    let slowest = if !s.scenario.faults.is_empty() {
        v.min(s.dyc.fallback.safe_speed_mps)
    } else if matches!(s.scenario.speed, SpeedProfile::CoastFrom { .. }) {
        0.7 * v
    } else {
        v
    };
    s.scenario.duration_s = (path.length() / slowest).clamp(1.0, 120.0);
    let mut rows = Vec::new();
    Simulation::with_path(s, path.clone())?.run(|r| rows.push(*r));
    let score = ddev_sim::cone_score(&base.params, &base.scenario.path, &rows)
        .context("an ISO 3888 course has gates")?;
    Ok(score.passed())
}

/// The highest integer speed in [lo, hi] that passes, assuming a pass below every fail.
fn bisect(
    lo: u32,
    hi: u32,
    mut passes: impl FnMut(u32) -> anyhow::Result<bool>,
) -> anyhow::Result<Limit> {
    if !passes(lo)? {
        return Ok(Limit::Below(lo));
    }
    if passes(hi)? {
        return Ok(Limit::AtLeast(hi));
    }
    let (mut ok, mut bad) = (lo, hi);
    while bad - ok > 1 {
        let mid = ok + (bad - ok) / 2;
        if passes(mid)? {
            ok = mid;
        } else {
            bad = mid;
        }
    }
    Ok(Limit::Passes(ok))
}

fn markdown(name: &str, mu: &[f64], labels: &[String], table: &[Vec<Limit>]) -> String {
    let mut s = format!(
        "\n{name}: highest entry speed (km/h) that passes — no cone struck, no gate missed\n\n| controller |"
    );
    for m in mu {
        let _ = write!(s, " mu = {m} |");
    }
    s += "\n|---|";
    s += &"---|".repeat(mu.len());
    s += "\n";
    for (label, row) in labels.iter().zip(table) {
        let _ = write!(s, "| {label} |");
        for l in row {
            let _ = write!(s, " {l} |");
        }
        s += "\n";
    }
    s
}

fn csv(mu: &[f64], labels: &[String], table: &[Vec<Limit>]) -> String {
    let mut s = String::from("controller,mu,limit_kmh,bound\n");
    for (label, row) in labels.iter().zip(table) {
        for (m, l) in mu.iter().zip(row) {
            let (v, bound) = match l {
                Limit::Passes(v) => (v, "highest_pass"),
                Limit::Below(v) => (v, "fails_at_lowest"),
                Limit::AtLeast(v) => (v, "passes_at_highest"),
            };
            let _ = writeln!(s, "{label},{m},{v},{bound}");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bisection_finds_the_last_pass_below_the_first_fail() {
        for limit in [20, 21, 57, 158, 159] {
            let mut calls = 0;
            let got = bisect(20, 160, |v| {
                calls += 1;
                Ok(v <= limit)
            })
            .unwrap();
            assert_eq!(got, Limit::Passes(limit));
            assert!(calls <= 2 + 8, "{calls} runs");
        }
        assert_eq!(bisect(20, 160, |_| Ok(false)).unwrap(), Limit::Below(20));
        assert_eq!(bisect(20, 160, |_| Ok(true)).unwrap(), Limit::AtLeast(160));
    }
}
