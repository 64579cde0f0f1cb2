//! `ddev tune-ampc`: the paper's table-building procedure (section 4.2), automated, with an
//! objective that represents the use ([`objective`]). For each speed, every
//! (N_p, Q_y, R_Δδ) of a grid runs as a fixed LTV MPC on the training manoeuvres at that speed;
//! the table keeps, per speed, the point of lowest summed score — among the points within
//! [`NEAR_BEST`] of it, the one nearest to the row below (a smooth schedule: the interpolated
//! table does not swing between unlike neighbours on rounding-level differences), then the
//! lowest lateral error ([`choose`]). The
//! report puts the paper's point at each speed (the base file's table) beside the choice, on
//! the training runs and on the held-out one. The paper's limits hold: N_p ≤ 75, Q_y ≥ 2, and
//! the table is held below its first speed (≥ 5 km/h). `--mu` builds one table per road μ
//! (the controllers told it), a schedule over speed and μ (the friction-aware AMPC).
//! `--shard I/N` runs part of the grid; `ddev merge` picks the best points of the N shards'
//! files.

mod grid;
mod objective;
mod table;

use std::path::PathBuf;

use anyhow::Context;
use ddev_ampc::Schedule;
use ddev_sim::SimSetup;
use grid::{check_grid, choose, grid, run_grid, with_schedule};
use objective::{Family, Manoeuvre, Scored};
use table::table_text;

use crate::shard::{self, Shard};
use ddev_vehicle::config::embedded;

/// The command's name in a shard file.
pub const COMMAND: &str = "tune-ampc";

#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct TuneOptions {
    /// Speeds of the table, km/h.
    pub speeds: Vec<f64>,
    /// Prediction horizons N_p of the grid (each ≤ 75, the paper's limit).
    pub np: Vec<usize>,
    /// Lateral-error weights Q_y of the grid (each ≥ 2).
    pub q_y: Vec<f64>,
    /// Steering-rate weights R_Δδ of the grid.
    pub r_delta: Vec<f64>,
    /// Scenario whose path and friction are used (its speed is replaced); default: the
    /// embedded double lane change on mu = 0.6.
    pub scenario: Option<PathBuf>,
    /// Road friction coefficients, one table each, the controllers told the road's μ: the
    /// first is the file's own `points`, the others `[[schedule.roads]]` (default: the
    /// scenario's road alone).
    #[serde(default)]
    pub mu: Vec<f64>,
    /// MPC file whose common settings the table inherits (default: the embedded ampc_paper.toml).
    pub base: Option<PathBuf>,
    /// Where to write the table config.
    pub out: PathBuf,
    /// Run only part I (from 0) of N of the grid's runs and write their scores to
    /// `tune-ampc.shard-I-of-N.json` beside --out; `ddev merge` writes the table.
    #[serde(skip)]
    pub shard: Option<Shard>,
}

/// One grid point: the road (an index of [`Study::roads`]), speed (km/h), N_p, Q_y, R_Δδ.
type GridPoint = (usize, f64, usize, f64, f64);

/// At most this many roads (`--mu`), as a table file holds.
const ROADS_MAX: usize = ddev_ampc::config::ROADS_MAX + 1;

/// Points whose objective is within this fraction of the best at a speed count as equally
/// good; the one nearest to the row below is kept.
pub const NEAR_BEST: f64 = 0.02;

/// What became of a grid point's training runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
enum Outcome {
    /// Its runs' scores, in the order of [`Manoeuvre::TRAINING`].
    Ran(Vec<Scored>),
    /// Stopped once its summed score exceeded (1 + [`NEAR_BEST`]) × the best of the earlier
    /// waves at its road and speed: never chosen ([`run_grid`](grid::run_grid)).
    Stopped,
    /// Why a run did not run.
    Failed(String),
}

/// A point's objective: its runs' scores summed.
fn total(runs: &[Scored]) -> f64 {
    runs.iter().map(|s| s.j).sum()
}

pub fn run(args: &TuneOptions) -> anyhow::Result<()> {
    let study = Study::new(args)?;
    let mine = Shard::select(args.shard, study.jobs.len());
    let outcomes = run_grid(&study, &mine);
    let stopped = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Stopped))
        .count();
    ddev_runtime::outln!(
        "  {stopped} of {} grid points stopped early: J above the best so far at their speed by \
         more than {:.0} %, so never chosen",
        outcomes.len(),
        NEAR_BEST * 100.0
    );
    match args.shard {
        Some(s) => {
            let given = TuneOptions {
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
    let (args, outcomes): (TuneOptions, Vec<Outcome>) = shard::read_all(files, COMMAND, out)?;
    let study = Study::new(&args)?;
    anyhow::ensure!(
        outcomes.len() == study.jobs.len(),
        "the shards hold {} runs, the grid of their arguments has {}",
        outcomes.len(),
        study.jobs.len()
    );
    study.report(&args, &outcomes)
}

impl shard::Arguments for TuneOptions {
    fn replace_out(&mut self, out: Option<PathBuf>) -> Option<PathBuf> {
        Some(std::mem::replace(&mut self.out, out.unwrap_or_default()))
    }
}

/// The base set-up, its MPC file's text, the roads and the grid of a run of `ddev tune-ampc`.
struct Study {
    base: SimSetup,
    base_text: String,
    /// Per road: its μ (None: the scenario's own road) and the base set-up on it.
    roads: Vec<(Option<f64>, SimSetup)>,
    jobs: Vec<GridPoint>,
}

impl Study {
    fn new(args: &TuneOptions) -> anyhow::Result<Self> {
        check_grid(args)?;
        let variant = ddev_variant::Variant {
            mpc_config: args.base.clone(),
            ..Default::default()
        };
        let mut base = variant.setup(args.scenario.as_ref())?;
        if args.base.is_none() {
            base.mpc = embedded::load_or(None, embedded::AMPC_PAPER)?;
        }
        let base_text = match &args.base {
            Some(p) => {
                ddev_vehicle::config::bounded::read_text(p, ddev_vehicle::config::MAX_CONFIG_BYTES)?
            }
            None => embedded::AMPC_PAPER.1.to_string(),
        };
        let roads: Vec<(Option<f64>, SimSetup)> = if args.mu.is_empty() {
            vec![(None, base.clone())]
        } else {
            args.mu
                .iter()
                .map(|&mu| {
                    let mut s = base.clone();
                    s.scenario.friction = ddev_plant::Friction::Uniform { mu };
                    (Some(mu), s)
                })
                .collect()
        };
        let jobs = grid(args, roads.len(), base.mpc.nc);
        let per_table = jobs.len() / (args.speeds.len() * roads.len()).max(1);
        ddev_runtime::outln!(
            "ddev tune-ampc: {} speeds x {} parameter sets{} = {} closed-loop runs",
            args.speeds.len(),
            per_table,
            if args.mu.is_empty() {
                String::new()
            } else {
                format!(" x {} roads (mu {:?})", roads.len(), args.mu)
            },
            jobs.len()
        );
        Ok(Self {
            base,
            base_text,
            roads,
            jobs,
        })
    }

    /// The chosen point per speed, beside the paper's, printed as a table, and the table config
    /// at `args.out`.
    fn report(&self, args: &TuneOptions, outcomes: &[Outcome]) -> anyhow::Result<()> {
        let family = Family::new(&self.base);
        ddev_runtime::outln!(
            "objective J = RMS(ΔY)/0.1 m + RMS(yaw-rate error)/2 deg/s + RMS(β)/1 deg per run, summed over: {}; held out: {}",
            Manoeuvre::TRAINING.map(Manoeuvre::label).join(", "),
            Manoeuvre::HELD_OUT.label()
        );
        let mut tables: Vec<(Option<f64>, Vec<[f64; 4]>)> = Vec::new();
        for (road, (mu, base)) in self.roads.iter().enumerate() {
            if let Some(mu) = mu {
                ddev_runtime::outln!("\nroad mu = {mu} (the controllers told it):");
            }
            let first = tables.first().map(|t| t.1.as_slice());
            let rows = self.table(&args.speeds, (road, base), first, &family, outcomes)?;
            tables.push((*mu, rows));
        }
        let text = table_text(args, &self.base_text, &tables);
        // the written file must load as a controller config
        let _: ddev_ampc::MpcConfig = ddev_vehicle::config::parse_toml(&text, &args.out)
            .context("the tuned table does not validate")?;
        if let Some(dir) = args.out.parent() {
            std::fs::create_dir_all(dir).ok();
        }
        std::fs::write(&args.out, text)
            .with_context(|| format!("{}: cannot write", args.out.display()))?;
        ddev_runtime::outln!("  table {}", args.out.display());
        Ok(())
    }

    /// The chosen rows of road `road` (its base set-up `base`), printed beside the
    /// paper's; `first`: the first road's rows, which the others keep near (smooth over μ).
    fn table(
        &self,
        speeds: &[f64],
        (road, base): (usize, &SimSetup),
        first: Option<&[[f64; 4]]>,
        family: &Family,
        outcomes: &[Outcome],
    ) -> anyhow::Result<Vec<[f64; 4]>> {
        let head = format!(
            "| speed (km/h) | Np | Qy | R_delta | {} | J | paper's point | its J | held out: J | paper's |",
            Manoeuvre::TRAINING
                .map(|m| format!("J {}", m.label()))
                .join(" | ")
        );
        let columns = head.matches('|').count() - 1;
        ddev_runtime::outln!("{head}\n|{}", "---|".repeat(columns));
        let mut points: Vec<[f64; 4]> = Vec::new();
        for &kmh in speeds {
            let beside = first.and_then(|rows| rows.iter().find(|r| r[0] == kmh));
            let near: Vec<[f64; 4]> = points.last().into_iter().chain(beside).copied().collect();
            let Some((p, runs)) = choose(road, kmh, &near, &self.jobs, outcomes)? else {
                continue;
            };
            let paper = self.base_point(road, kmh);
            let paper_runs = with_schedule(
                base,
                Schedule::Fixed {
                    np: paper.np,
                    q_y: paper.q_y,
                    r_delta: paper.r_delta,
                },
            );
            let mine_runs = with_schedule(
                base,
                Schedule::Fixed {
                    np: p[1] as usize,
                    q_y: p[2],
                    r_delta: p[3],
                },
            );
            let paper_train = Manoeuvre::TRAINING
                .iter()
                .map(|m| family.run(&paper_runs, *m, kmh))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let held_out = |s: &SimSetup| {
                family
                    .run(s, Manoeuvre::HELD_OUT, kmh)
                    .map_err(|e| anyhow::anyhow!("{e}"))
            };
            ddev_runtime::outln!(
                "| {kmh} | {} | {} | {} | {} | {:.3} | ({}, {}, {}) | {:.3} | {:.3} | {:.3} |",
                p[1],
                p[2],
                p[3],
                runs.iter()
                    .map(|s| format!("{:.3}", s.j))
                    .collect::<Vec<_>>()
                    .join(" | "),
                total(&runs),
                paper.np,
                paper.q_y,
                paper.r_delta,
                total(&paper_train),
                held_out(&mine_runs)?.j,
                held_out(&paper_runs)?.j,
            );
            points.push(p);
        }
        // hold below the first speed down to 5 km/h (the paper's low-speed rule)
        if let Some(first) = points.first().copied()
            && first[0] > 5.0
        {
            points.insert(0, [5.0, first[1], first[2], first[3]]);
        }
        Ok(points)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// Stopping the points that cannot come near the best changes no choice: a small grid
    /// with hopeless corners (N_p = 12 at 72 km/h, Q_y = 2 at 18 km/h) run in waves with
    /// limits and run whole choose the same rows; every point that ran has the whole run's
    /// scores bit for bit, and every stopped point's whole J is more than NEAR_BEST above the
    /// best at its speed.
    #[test]
    fn stopping_hopeless_points_changes_no_choice() {
        let args = TuneOptions {
            speeds: vec![18.0, 72.0],
            np: vec![12, 30, 63],
            q_y: vec![2.0, 100.0, 2400.0],
            r_delta: vec![1500.0],
            scenario: None,
            mu: Vec::new(),
            base: None,
            out: PathBuf::from("unused.toml"),
            shard: None,
        };
        let study = Study::new(&args).unwrap();
        let all: Vec<usize> = (0..study.jobs.len()).collect();
        let stopping = run_grid(&study, &all);
        let family = Family::new(&study.roads[0].1);
        let whole: Vec<Outcome> = all
            .iter()
            .map(|&j| study.point(&family, j, f64::INFINITY))
            .collect();
        let j_of = |o: &Outcome| match o {
            Outcome::Ran(runs) => total(runs),
            other => panic!("{other:?}"),
        };
        let mut stopped = 0;
        for (j, (s, w)) in stopping.iter().zip(&whole).enumerate() {
            match s {
                Outcome::Ran(runs) => assert_eq!(Outcome::Ran(runs.clone()), *w),
                Outcome::Stopped => {
                    stopped += 1;
                    let kmh = study.jobs[j].1;
                    let best = (0..whole.len())
                        .filter(|&k| study.jobs[k].1 == kmh)
                        .map(|k| j_of(&whole[k]))
                        .fold(f64::INFINITY, f64::min);
                    assert!(j_of(w) > best * (1.0 + NEAR_BEST), "point {j}");
                }
                Outcome::Failed(e) => panic!("{e}"),
            }
        }
        assert!(stopped > 0, "the grid's hopeless corners were not stopped");
        for kmh in [18.0, 72.0] {
            let a = choose(0, kmh, &[], &study.jobs, &stopping)
                .unwrap()
                .unwrap();
            let b = choose(0, kmh, &[], &study.jobs, &whole).unwrap().unwrap();
            assert_eq!(a, b, "{kmh} km/h");
        }
    }
}
