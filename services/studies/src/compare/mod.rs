//! `ddev compare`: several controller variants on one scenario; the paper's table format
//! beside the paper's own numbers, figures like the paper's, and a markdown report.

mod abscissa;
mod dyc_figures;
mod experiment;
mod figures;
mod report;

use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_sim::{SimRow, Summary};
use ddev_vehicle::config::parse_toml;
use serde::{Deserialize, Serialize};

use crate::shard::{self, Exact, Shard};
use crate::sim;
use experiment::{Experiment, Variant, setup_for};

/// The command's name in a shard file.
pub const COMMAND: &str = "compare";

#[derive(Clone, Serialize, Deserialize)]
pub struct CompareOptions {
    /// Experiment TOML (configs/experiments/*.toml).
    pub experiment: PathBuf,
    /// Output folder for CSVs, figures and report.md (default: out/<experiment>).
    pub out: Option<PathBuf>,
    /// Run the variants one after the other instead of in parallel (same results).
    #[serde(skip)]
    pub serial: bool,
    /// Run only part I (from 0) of N of the variants and write their runs to
    /// `<out>/compare.shard-I-of-N.json`; `ddev merge` writes the CSVs, figures and report.
    #[serde(skip)]
    pub shard: Option<Shard>,
}

/// What a shard file keeps of the study: the arguments as given, and the experiment's text
/// (the merge draws from it, and shards of differing experiment files do not merge).
#[derive(Serialize, Deserialize)]
struct Study {
    args: CompareOptions,
    experiment_toml: String,
}

impl shard::Arguments for Study {
    fn replace_out(&mut self, out: Option<PathBuf>) -> Option<PathBuf> {
        std::mem::replace(&mut self.args.out, out)
    }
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

/// An [`Outcome`] without its variant (the experiment names it): a shard file's result.
type Ran = (
    Summary,
    Vec<SimRow>,
    Option<ddev_vehicle::path::cones::ConeScore>,
    Option<ddev_dyc::InterventionConfig>,
);

pub fn run(args: &CompareOptions) -> anyhow::Result<()> {
    let text = ddev_vehicle::config::bounded::read_text(
        &args.experiment,
        ddev_vehicle::config::MAX_CONFIG_BYTES,
    )?;
    let exp: Experiment = parse_toml(&text, &args.experiment)?;
    let exp_dir = args.experiment.parent().unwrap_or(Path::new("."));
    let out = out_dir(args, &exp);
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    ddev_runtime::outln!("ddev compare: {} — {}", exp.name, exp.title);
    let mine = Shard::select(args.shard, exp.variant.len());
    // a shard's rows go to its file; the merge writes the CSVs
    let csv_dir = args.shard.is_none().then_some(out.as_path());
    let outcomes = run_variants(&exp, exp_dir, csv_dir, args.serial, &mine)?;
    match args.shard {
        Some(s) => {
            let study = Study {
                args: CompareOptions {
                    shard: None,
                    serial: false,
                    ..args.clone()
                },
                experiment_toml: text,
            };
            let results = mine
                .into_iter()
                .zip(outcomes)
                .map(|(j, o)| (j, Exact((o.summary, o.rows, o.cones, o.intervention))))
                .collect();
            shard::write(&out, COMMAND, s, exp.variant.len(), &study, results)?;
            Ok(())
        }
        None => report(args, &exp, &out, &outcomes),
    }
}

/// The CSVs, figures and report of an experiment run in shards, from their files.
pub fn merge(files: &[PathBuf], out: Option<PathBuf>) -> anyhow::Result<()> {
    let (study, ran): (Study, Vec<Exact<Ran>>) = shard::read_all(files, COMMAND, out)?;
    let exp: Experiment = parse_toml(&study.experiment_toml, &study.args.experiment)?;
    anyhow::ensure!(
        ran.len() == exp.variant.len(),
        "the shards hold {} runs, their experiment has {} variants",
        ran.len(),
        exp.variant.len()
    );
    let out = out_dir(&study.args, &exp);
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    ddev_runtime::outln!("ddev merge: {} — {}", exp.name, exp.title);
    let outcomes: Vec<Outcome> = exp
        .variant
        .iter()
        .zip(ran)
        .map(|(v, Exact((summary, rows, cones, intervention)))| Outcome {
            variant: v.clone(),
            summary,
            rows,
            cones,
            intervention,
        })
        .collect();
    for o in &outcomes {
        sim::write_csv(&out.join(format!("{}.csv", o.variant.label)), &o.rows)?;
    }
    report(&study.args, &exp, &out, &outcomes)
}

fn out_dir(args: &CompareOptions, exp: &Experiment) -> PathBuf {
    args.out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&exp.name))
}

/// The paper's table (printed), the figures and `report.md` of the outcomes.
fn report(
    args: &CompareOptions,
    exp: &Experiment,
    out: &Path,
    outcomes: &[Outcome],
) -> anyhow::Result<()> {
    let table = report::table_markdown(exp, outcomes);
    ddev_runtime::outln!("\n{table}");
    let figures = figures::draw(exp, outcomes, out)?;
    let report_path = out.join("report.md");
    let text = report::report_markdown(&args.experiment, exp, outcomes, &table, &figures);
    std::fs::write(&report_path, text)
        .with_context(|| format!("{}: cannot write", report_path.display()))?;
    ddev_runtime::outln!(
        "  report {} ({} figures, {} CSVs)",
        report_path.display(),
        figures.len(),
        outcomes.len()
    );
    Ok(())
}

/// The closed loops of the variants `mine` (in parallel unless `serial`: independent,
/// deterministic runs give the same results either way), each written as `<label>.csv` into
/// `csv_dir` when given, with a progress bar and a line per variant.
fn run_variants(
    exp: &Experiment,
    exp_dir: &Path,
    csv_dir: Option<&Path>,
    serial: bool,
    mine: &[usize],
) -> anyhow::Result<Vec<Outcome>> {
    let bar = indicatif::ProgressBar::new(mine.len() as u64);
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
        let csv = csv_dir.map(|d| d.join(format!("{}.csv", v.label)));
        let (summary, rows, wall) = sim::run_variant(setup, csv.as_deref())?;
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
    let variants: Vec<&Variant> = mine.iter().filter_map(|&j| exp.variant.get(j)).collect();
    let results: Vec<anyhow::Result<(Outcome, f64)>> = if serial {
        variants.into_iter().map(run_one).collect()
    } else {
        use rayon::prelude::*;
        variants.into_par_iter().map(run_one).collect()
    };
    bar.finish_and_clear();
    let mut outcomes = Vec::with_capacity(results.len());
    for (i, r) in results.into_iter().enumerate() {
        let (o, wall) = r?;
        ddev_runtime::outln!(
            "  [{}/{}] {:<14} {:.1} s simulated in {:.2} s ({:.0}x real time)",
            i + 1,
            mine.len(),
            o.variant.label,
            o.summary.duration_s,
            wall,
            o.summary.duration_s / wall.max(1e-9)
        );
        outcomes.push(o);
    }
    Ok(outcomes)
}
