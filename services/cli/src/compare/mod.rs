//! `ddev compare`: several controller variants on one scenario; the paper's table format
//! beside the paper's own numbers, figures like the paper's, and a markdown report.

mod dyc_figures;
mod experiment;
mod figures;
mod report;

use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_sim::{SimRow, Summary};
use ddev_vehicle::config::load_toml;

use crate::sim;
use experiment::{Experiment, Variant, setup_for};

#[derive(clap::Args)]
pub struct Args {
    /// Experiment TOML (configs/experiments/*.toml).
    pub experiment: PathBuf,
    /// Output folder for CSVs, figures and report.md (default: out/<experiment>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the variants one after the other instead of in parallel (same results).
    #[arg(long)]
    pub serial: bool,
}

/// One variant's run.
struct Outcome {
    variant: Variant,
    summary: Summary,
    rows: Vec<SimRow>,
    /// The cone strikes, on an ISO 3888 course.
    cones: Option<ddev_vehicle::path::cones::ConeScore>,
    /// The DYC's thresholds (eq. 19), when the variant has the DYC.
    intervention: Option<ddev_dyc::InterventionConfig>,
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    let exp: Experiment = load_toml(&args.experiment)?;
    let exp_dir = args.experiment.parent().unwrap_or(Path::new("."));
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&exp.name));
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    println!("ddev compare: {} — {}", exp.name, exp.title);
    let outcomes = run_variants(&exp, exp_dir, &out, args.serial)?;
    let table = report::table_markdown(&exp, &outcomes);
    println!("\n{table}");
    let figures = figures::draw(&exp, &outcomes, &out)?;
    let report_path = out.join("report.md");
    let text = report::report_markdown(&args.experiment, &exp, &outcomes, &table, &figures);
    std::fs::write(&report_path, text)
        .with_context(|| format!("{}: cannot write", report_path.display()))?;
    println!(
        "  report {} ({} figures, {} CSVs)",
        report_path.display(),
        figures.len(),
        outcomes.len()
    );
    Ok(())
}

/// Every variant's closed loop (in parallel unless `serial`: independent, deterministic runs
/// give the same results either way), each written as `<label>.csv`, with a progress bar and
/// a line per variant.
fn run_variants(
    exp: &Experiment,
    exp_dir: &Path,
    out: &Path,
    serial: bool,
) -> anyhow::Result<Vec<Outcome>> {
    let bar = indicatif::ProgressBar::new(exp.variant.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "  {bar:30} {pos}/{len} variants  {elapsed}  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let run_one = |v: &Variant| -> anyhow::Result<(Outcome, f64)> {
        let setup = setup_for(exp_dir, exp, v)?;
        let (params, course) = (setup.params.clone(), setup.scenario.path.clone());
        let intervention = setup.dyc_enabled.then_some(setup.dyc.intervention);
        let csv = out.join(format!("{}.csv", v.label));
        let (summary, rows, wall) = sim::run_variant(setup, Some(&csv))?;
        let cones = ddev_sim::cone_score(&params, &course, &rows);
        bar.inc(1);
        bar.set_message(v.label.clone());
        Ok((
            Outcome {
                variant: v.clone(),
                summary,
                rows,
                cones,
                intervention,
            },
            wall,
        ))
    };
    let results: Vec<anyhow::Result<(Outcome, f64)>> = if serial {
        exp.variant.iter().map(run_one).collect()
    } else {
        use rayon::prelude::*;
        exp.variant.par_iter().map(run_one).collect()
    };
    bar.finish_and_clear();
    let mut outcomes = Vec::with_capacity(results.len());
    for (i, r) in results.into_iter().enumerate() {
        let (o, wall) = r?;
        println!(
            "  [{}/{}] {:<14} {:.1} s simulated in {:.2} s ({:.0}x real time)",
            i + 1,
            exp.variant.len(),
            o.variant.label,
            o.summary.duration_s,
            wall,
            o.summary.duration_s / wall.max(1e-9)
        );
        outcomes.push(o);
    }
    Ok(outcomes)
}
