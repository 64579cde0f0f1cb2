//! `ddev tune-ampc`: the paper's table-building procedure (section 4.2), automated. For each
//! speed, run the double lane change with every (N_p, Q_y, R_Δδ) of a grid as a fixed LTV MPC,
//! score each run with one combined metric, keep the best, and write an AMPC table config.
//!
//! Metric (lower is better), one term each for accuracy, yaw stability and sideslip:
//!   J = RMS(ΔY)/0.1 m + RMS(φ̇ − φ̇_ref)/2 deg/s + RMS(β)/1 deg,
//! plus 100 per tick whose QP failed. The paper's limits hold: N_p ≤ 75, Q_y ≥ 2, and the
//! table is held below its first speed (≥ 5 km/h). `--shard I/N` runs part of the grid;
//! `ddev merge` picks the best points of the N shards' files.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use ddev_ampc::Schedule;
use ddev_sim::{SimSetup, Simulation, Summary};
use ddev_vehicle::SpeedProfile;
use rayon::prelude::*;

use crate::shard::{self, Shard};
use crate::{embedded, sim};

/// The command's name in a shard file.
pub const COMMAND: &str = "tune-ampc";

#[derive(clap::Args, Clone, serde::Serialize, serde::Deserialize)]
pub struct Args {
    /// Speeds of the table, km/h.
    #[arg(long, value_delimiter = ',', default_value = "18,35,40,60,62,72")]
    pub speeds: Vec<f64>,
    /// Prediction horizons N_p of the grid (each ≤ 75, the paper's limit).
    #[arg(long, value_delimiter = ',', default_value = "12,16,21,30,45,63,75")]
    pub np: Vec<usize>,
    /// Lateral-error weights Q_y of the grid (each ≥ 2).
    #[arg(long, value_delimiter = ',', default_value = "2,4,20,100,600,2400")]
    pub q_y: Vec<f64>,
    /// Steering-rate weights R_Δδ of the grid.
    #[arg(long, value_delimiter = ',', default_value = "500,1500,2500,3700")]
    pub r_delta: Vec<f64>,
    /// Scenario whose path and friction are used (its speed is replaced); default: the
    /// embedded double lane change on mu = 0.6.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// MPC file whose common settings the table inherits (default: the embedded ampc_paper.toml).
    #[arg(long)]
    pub base: Option<PathBuf>,
    /// Where to write the table config.
    #[arg(long, default_value = "out/ampc_tuned.toml")]
    pub out: PathBuf,
    /// Run only part I (from 0) of N of the grid's runs and write their scores to
    /// `tune-ampc.shard-I-of-N.json` beside --out; `ddev merge` writes the table.
    #[arg(long)]
    #[serde(skip)]
    pub shard: Option<Shard>,
}

/// One grid point: speed (km/h), N_p, Q_y, R_Δδ.
type GridPoint = (f64, usize, f64, f64);

/// The combined metric of the module doc.
pub fn score(s: &Summary) -> f64 {
    s.rms_lateral_error_m / 0.1
        + s.rms_yaw_rate_error_degps / 2.0
        + s.rms_beta_deg / 1.0
        + 100.0 * s.solver_failures as f64
}

/// What the table needs of one grid point's run (an error: why it did not run).
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
struct Scored {
    j: f64,
    rms_lateral_error_m: f64,
    rms_yaw_rate_error_degps: f64,
    rms_beta_deg: f64,
}

type Outcome = Result<Scored, String>;

pub fn run(args: &Args) -> anyhow::Result<()> {
    let study = Study::new(args)?;
    let mine = Shard::select(args.shard, study.jobs.len());
    let which: Vec<GridPoint> = mine.iter().map(|j| study.jobs[*j]).collect();
    let outcomes = run_grid(&study.base, &which);
    match args.shard {
        Some(s) => {
            let given = Args {
                shard: None,
                ..args.clone()
            };
            let dir = args.out.parent().unwrap_or(std::path::Path::new("."));
            let results = mine.into_iter().zip(outcomes).collect();
            shard::write(dir, COMMAND, s, study.jobs.len(), &given, results)?;
            Ok(())
        }
        None => study.report(args, &outcomes),
    }
}

/// The table of a grid run in shards, from their files.
pub fn merge(files: &[PathBuf], out: Option<PathBuf>) -> anyhow::Result<()> {
    let (mut args, outcomes): (Args, Vec<Outcome>) = shard::read_all(files, COMMAND)?;
    if let Some(out) = out {
        args.out = out;
    }
    let study = Study::new(&args)?;
    anyhow::ensure!(
        outcomes.len() == study.jobs.len(),
        "the shards hold {} runs, the grid of their arguments has {}",
        outcomes.len(),
        study.jobs.len()
    );
    study.report(&args, &outcomes)
}

/// The base set-up, its MPC file's text and the grid of a run of `ddev tune-ampc`.
struct Study {
    base: SimSetup,
    base_text: String,
    jobs: Vec<GridPoint>,
}

impl Study {
    fn new(args: &Args) -> anyhow::Result<Self> {
        check_grid(args)?;
        let variant = sim::VariantArgs {
            mpc_config: args.base.clone(),
            ..Default::default()
        };
        let mut base = variant.setup(args.scenario.as_ref())?;
        if args.base.is_none() {
            base.mpc = embedded::load_or(None, embedded::AMPC_PAPER)?;
        }
        let base_text = match &args.base {
            Some(p) => std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))?,
            None => embedded::AMPC_PAPER.1.to_string(),
        };
        let jobs = grid(args, base.mpc.nc);
        println!(
            "ddev tune-ampc: {} speeds x {} parameter sets = {} closed-loop runs",
            args.speeds.len(),
            jobs.len() / args.speeds.len().max(1),
            jobs.len()
        );
        Ok(Self {
            base,
            base_text,
            jobs,
        })
    }

    /// The best point per speed (printed as a table) and the table config at `args.out`.
    fn report(&self, args: &Args, outcomes: &[Outcome]) -> anyhow::Result<()> {
        println!(
            "| speed (km/h) | Np | Qy | R_delta | score | RMS ΔY (m) | RMS yaw-rate err (deg/s) | RMS β (deg) |\n|---|---|---|---|---|---|---|---|"
        );
        let mut points = Vec::new();
        for &kmh in &args.speeds {
            if let Some(p) = best_at(kmh, &self.jobs, outcomes)? {
                points.push(p);
            }
        }
        // hold below the first speed down to 5 km/h (the paper's low-speed rule)
        if let Some(first) = points.first().copied()
            && first[0] > 5.0
        {
            points.insert(0, [5.0, first[1], first[2], first[3]]);
        }
        let text = table_text(args, &self.base_text, &points);
        // the written file must load as a controller config
        let _: ddev_ampc::MpcConfig = ddev_vehicle::config::parse_toml(&text, &args.out)
            .context("the tuned table does not validate")?;
        if let Some(dir) = args.out.parent() {
            std::fs::create_dir_all(dir).ok();
        }
        std::fs::write(&args.out, text)
            .with_context(|| format!("{}: cannot write", args.out.display()))?;
        println!("  table {}", args.out.display());
        Ok(())
    }
}

/// The grid within the paper's limits.
fn check_grid(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.speeds.iter().all(|v| (5.0..=150.0).contains(v)),
        "--speeds: allowed 5..150 km/h"
    );
    anyhow::ensure!(
        args.np.iter().all(|n| (1..=75).contains(n)),
        "--np: allowed 1..75 (paper: Np <= 75)"
    );
    anyhow::ensure!(
        args.q_y.iter().all(|q| *q >= 2.0),
        "--q-y: allowed >= 2 (paper: Qy >= 2)"
    );
    anyhow::ensure!(
        args.r_delta.iter().all(|r| *r > 0.0),
        "--r-delta: allowed > 0"
    );
    Ok(())
}

/// Every grid point of every speed, with N_p no shorter than the control horizon `nc`.
fn grid(args: &Args, nc: usize) -> Vec<GridPoint> {
    let mut jobs = Vec::new();
    for &kmh in &args.speeds {
        for &np in &args.np {
            for &q_y in &args.q_y {
                for &r in &args.r_delta {
                    if np >= nc {
                        jobs.push((kmh, np, q_y, r));
                    }
                }
            }
        }
    }
    jobs
}

/// Each grid point as a fixed LTV MPC at its constant speed, over 60 % of the path (5..60 s),
/// in parallel with a progress bar.
fn run_grid(base: &SimSetup, jobs: &[GridPoint]) -> Vec<Outcome> {
    let bar = indicatif::ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "  {bar:40} {pos}/{len} runs  {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    // one road for every run (only the speed and the MPC change): built once
    let path = base.scenario.build_path();
    let results = jobs
        .par_iter()
        .map(|&(kmh, np, q_y, r)| {
            let mut s: SimSetup = base.clone();
            s.scenario.speed = SpeedProfile::Constant { speed_kmh: kmh };
            s.scenario.initial.vx_mps = None;
            s.scenario.duration_s = ((path.length() * 0.6) / (kmh / 3.6)).clamp(5.0, 60.0);
            s.mpc.schedule = Schedule::Fixed {
                np,
                q_y,
                r_delta: r,
            };
            let out = Simulation::with_path(s, path.clone())
                .map(|mut sim| sim.run(|_| {}))
                .map(|s| Scored {
                    j: score(&s),
                    rms_lateral_error_m: s.rms_lateral_error_m,
                    rms_yaw_rate_error_degps: s.rms_yaw_rate_error_degps,
                    rms_beta_deg: s.rms_beta_deg,
                })
                .map_err(|e| e.to_string());
            bar.inc(1);
            out
        })
        .collect();
    bar.finish_and_clear();
    results
}

/// The best grid point at speed `kmh` (lowest [`score`]), printed as a table row:
/// `[kmh, Np, Qy, R_delta]`.
fn best_at(kmh: f64, jobs: &[GridPoint], outcomes: &[Outcome]) -> anyhow::Result<Option<[f64; 4]>> {
    let mut best: Option<((usize, f64, f64), Scored)> = None;
    for ((v, np, q, r), res) in jobs.iter().zip(outcomes) {
        if *v != kmh {
            continue;
        }
        let s = *res.as_ref().map_err(|e| anyhow::anyhow!("{e}"))?;
        if best.as_ref().is_none_or(|(_, b)| s.j < b.j) {
            best = Some(((*np, *q, *r), s));
        }
    }
    let Some(((np, q, r), s)) = best else {
        return Ok(None);
    };
    println!(
        "| {kmh} | {np} | {q} | {r} | {:.3} | {:.4} | {:.3} | {:.3} |",
        s.j, s.rms_lateral_error_m, s.rms_yaw_rate_error_degps, s.rms_beta_deg
    );
    Ok(Some([kmh, np as f64, q, r]))
}

/// The AMPC table config: the base file's common settings, then the schedule's points.
fn table_text(args: &Args, base_text: &str, points: &[[f64; 4]]) -> String {
    let common = base_text
        .split("\n[schedule]")
        .next()
        .unwrap_or("")
        .lines()
        .filter(|l| !l.starts_with("name =") && !l.starts_with("# AMPC"))
        .collect::<Vec<_>>()
        .join("\n");
    let mut text = String::new();
    let _ = writeln!(
        text,
        "# AMPC table tuned on our plant by `ddev tune-ampc` (the paper's section 4.2 procedure,"
    );
    let _ = writeln!(
        text,
        "# automated): for each speed the double lane change on the scenario's road, every grid point"
    );
    let _ = writeln!(
        text,
        "# as a fixed LTV MPC, best J = RMS(dY)/0.1 m + RMS(yaw-rate error)/2 deg/s + RMS(beta)/1 deg."
    );
    let _ = writeln!(
        text,
        "# Grid: Np {:?}, Qy {:?}, R_delta {:?}.",
        args.np, args.q_y, args.r_delta
    );
    let _ = writeln!(text, "name = \"ampc\"");
    let _ = writeln!(text, "{}", common.trim_end());
    let _ = writeln!(
        text,
        "\n[schedule]\nkind = \"adaptive\"\n# [speed_kmh, Np, Qy, R_delta]; held outside the first and last rows.\npoints = ["
    );
    for p in points {
        let _ = writeln!(text, "  [{:.1}, {}, {:.1}, {:.1}],", p[0], p[1], p[2], p[3]);
    }
    let _ = writeln!(text, "]");
    text
}
