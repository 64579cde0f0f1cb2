//! `ddev tune-ampc`: the paper's table-building procedure (section 4.2), automated, with an
//! objective that represents the use (issue 19, [`objective`]). For each speed, every
//! (N_p, Q_y, R_Δδ) of a grid runs as a fixed LTV MPC on the training manoeuvres at that speed;
//! the table keeps, per speed, the point of lowest summed score — among the points within
//! [`NEAR_BEST`] of it, the one nearest to the row below (a smooth schedule: the interpolated
//! table does not swing between unlike neighbours on rounding-level differences), then the
//! lowest lateral error ([`choose`]). The
//! report puts the paper's point at each speed (the base file's table) beside the choice, on
//! the training runs and on the held-out one. The paper's limits hold: N_p ≤ 75, Q_y ≥ 2, and
//! the table is held below its first speed (≥ 5 km/h). `--mu` builds one table per road μ
//! (the controllers told it), a schedule over speed and μ (issue 19's friction-aware AMPC).
//! `--shard I/N` runs part of the grid; `ddev merge` picks the best points of the N shards'
//! files.

mod objective;

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use ddev_ampc::Schedule;
use ddev_sim::SimSetup;
use objective::{Family, Manoeuvre, Scored};
use rayon::prelude::*;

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
    /// waves at its road and speed: never chosen ([`run_grid`]).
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
    let (mut args, outcomes): (TuneOptions, Vec<Outcome>) = shard::read_all(files, COMMAND)?;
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

impl Study {
    /// Per grid point, its rank among the points of its road and speed by distance to the
    /// base table's point there (0: the nearest, a good point; ties in grid order).
    fn ranks(&self) -> Vec<usize> {
        let d: Vec<f64> = (0..self.jobs.len())
            .map(|j| self.distance_to_base(j))
            .collect();
        (0..d.len())
            .map(|j| {
                (0..d.len())
                    .filter(|&k| self.table_of(k) == self.table_of(j))
                    .filter(|&k| d[k].total_cmp(&d[j]).then(k.cmp(&j)).is_lt())
                    .count()
            })
            .collect()
    }

    /// The road and speed (its bits) grid point `j` belongs to: one table row's points.
    fn table_of(&self, j: usize) -> Option<(usize, u64)> {
        self.jobs.get(j).map(|p| (p.0, p.1.to_bits()))
    }

    /// The base table's point (the paper's) on road `road` at `kmh`.
    fn base_point(&self, road: usize, kmh: f64) -> ddev_ampc::MpcParams {
        let mu = self.roads.get(road).and_then(|r| r.0).unwrap_or(0.6);
        self.base.mpc.schedule.params(kmh / 3.6, mu)
    }

    /// How far grid point `j` is from the base table's point at its road and speed.
    fn distance_to_base(&self, j: usize) -> f64 {
        let Some(&(road, kmh, np, q_y, r)) = self.jobs.get(j) else {
            return f64::INFINITY;
        };
        let p = self.base_point(road, kmh);
        log_distance([np as f64, q_y, r], [p.np as f64, p.q_y, p.r_delta])
    }

    /// Grid point `j`'s training runs, stopped once their summed score exceeds `limit`.
    fn point(&self, family: &Family, j: usize, limit: f64) -> Outcome {
        let Some(&(road, kmh, np, q_y, r_delta)) = self.jobs.get(j) else {
            return Outcome::Failed(format!("no grid point {j}"));
        };
        let Some((_, base)) = self.roads.get(road) else {
            return Outcome::Failed(format!("no road {road}"));
        };
        let s = with_schedule(base, Schedule::Fixed { np, q_y, r_delta });
        match family.train(&s, kmh, limit) {
            Ok(Some(runs)) => Outcome::Ran(runs),
            Ok(None) => Outcome::Stopped,
            Err(e) => Outcome::Failed(e),
        }
    }
}

/// The squared distance of two (N_p, Q_y, R_Δδ) points in log N_p, log Q_y, log R_Δδ.
fn log_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x / y).ln().powi(2)).sum()
}

/// `base` with its MPC on `schedule`.
fn with_schedule(base: &SimSetup, schedule: Schedule) -> SimSetup {
    let mut s = base.clone();
    s.mpc.schedule = schedule;
    s
}

/// The grid within the paper's limits.
fn check_grid(args: &TuneOptions) -> anyhow::Result<()> {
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
    anyhow::ensure!(
        args.mu.iter().all(|m| (0.05..=1.5).contains(m)) && args.mu.len() <= ROADS_MAX,
        "--mu: allowed at most {ROADS_MAX} values in 0.05..1.5"
    );
    let mut mus = args.mu.clone();
    mus.sort_by(f64::total_cmp);
    mus.dedup();
    anyhow::ensure!(mus.len() == args.mu.len(), "--mu: a value twice");
    Ok(())
}

/// Every grid point of every speed on each of `roads` roads, with N_p no shorter than the
/// control horizon `nc`.
fn grid(args: &TuneOptions, roads: usize, nc: usize) -> Vec<GridPoint> {
    let mut jobs = Vec::new();
    for road in 0..roads {
        for &kmh in &args.speeds {
            for &np in &args.np {
                for &q_y in &args.q_y {
                    for &r in &args.r_delta {
                        if np >= nc {
                            jobs.push((road, kmh, np, q_y, r));
                        }
                    }
                }
            }
        }
    }
    jobs
}

/// Jobs `mine` (indices of the study's grid) as fixed LTV MPCs on the training manoeuvres at
/// their speed, in parallel with a progress bar, in waves of growing size: at each road and
/// speed first the grid point nearest the base table's (the scout, which every shard runs),
/// then the next nearest, the next two, four, … ([`Study::ranks`]). A point stops as soon as
/// its summed score exceeds (1 + [`NEAR_BEST`]) × the best of the earlier waves at its road
/// and speed. Such a point cannot be chosen — [`choose`] keeps the points within
/// [`NEAR_BEST`] of the best, which is at most that — so the table is that of the grid run
/// whole. Deterministic: a limit comes from the earlier waves' results alone.
fn run_grid(study: &Study, mine: &[usize]) -> Vec<Outcome> {
    let ranks = study.ranks();
    // rank 0 → wave 0, 1 → 1, 2..3 → 2, 4..7 → 3, …
    let wave = |j: usize| {
        ranks
            .get(j)
            .map_or(0, |r| (usize::BITS - r.leading_zeros()) as usize)
    };
    let mut todo = mine.to_vec();
    todo.extend((0..ranks.len()).filter(|j| ranks[*j] == 0 && !mine.contains(j)));
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "  {bar:40} {pos}/{len} grid points  {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    // one set of paths for every run (only the road, the speed and the MPC change): built once
    let Some((_, first)) = study.roads.first() else {
        return Vec::new();
    };
    let family = Family::new(first);
    let at = |j: usize| study.table_of(j);
    let mut best: Vec<(Option<(usize, u64)>, f64)> = Vec::new();
    let mut done: Vec<Option<Outcome>> = vec![None; study.jobs.len()];
    let last = todo.iter().map(|&j| wave(j)).max().unwrap_or(0);
    for w in 0..=last {
        let this: Vec<usize> = todo.iter().copied().filter(|&j| wave(j) == w).collect();
        let outcomes: Vec<(usize, Outcome)> = this
            .par_iter()
            .map(|&j| {
                let limit = best
                    .iter()
                    .find(|b| b.0 == at(j))
                    .map_or(f64::INFINITY, |b| b.1 * (1.0 + NEAR_BEST));
                let out = study.point(&family, j, limit);
                bar.inc(1);
                (j, out)
            })
            .collect();
        for (j, out) in outcomes {
            if let Outcome::Ran(runs) = &out {
                let t = total(runs);
                match best.iter_mut().find(|b| b.0 == at(j)) {
                    Some(b) => b.1 = b.1.min(t),
                    None => best.push((at(j), t)),
                }
            }
            if let Some(slot) = done.get_mut(j) {
                *slot = Some(out);
            }
        }
    }
    bar.finish_and_clear();
    mine.iter()
        .map(|&j| {
            done.get_mut(j)
                .and_then(Option::take)
                .unwrap_or_else(|| Outcome::Failed(format!("grid point {j} did not run")))
        })
        .collect()
}

/// The point kept at speed `kmh` on road `road`: of the points within [`NEAR_BEST`] of the
/// lowest summed objective, the one nearest to the rows `near` (the row chosen at the next
/// lower speed, and on a second road the first road's row at this speed) in log N_p, log Q_y,
/// log R_Δδ; equally near (at the first row: all), the lowest summed lateral error —
/// at low speed J is flat (β there is the kinematic sideslip, the same for every point) and
/// the path is what the paper's table is for. Returns `[kmh, Np, Qy, R_delta]` and its runs.
fn choose(
    road: usize,
    kmh: f64,
    near: &[[f64; 4]],
    jobs: &[GridPoint],
    outcomes: &[Outcome],
) -> anyhow::Result<Option<([f64; 4], Vec<Scored>)>> {
    let mut at_speed = Vec::new();
    for ((on, v, np, q, r), res) in jobs.iter().zip(outcomes) {
        if *on == road && *v == kmh {
            match res {
                Outcome::Ran(runs) => at_speed.push(([kmh, *np as f64, *q, *r], total(runs), runs)),
                Outcome::Stopped => {}
                Outcome::Failed(e) => anyhow::bail!("{e}"),
            }
        }
    }
    let Some(best) = at_speed.iter().map(|c| c.1).min_by(f64::total_cmp) else {
        return Ok(None);
    };
    let lateral = |runs: &[Scored]| runs.iter().map(|s| s.rms_lateral_error_m).sum::<f64>();
    let distance = |p: &[f64; 4]| {
        near.iter()
            .map(|b| log_distance([p[1], p[2], p[3]], [b[1], b[2], b[3]]))
            .sum::<f64>()
    };
    let chosen = at_speed
        .iter()
        .filter(|c| c.1 <= best * (1.0 + NEAR_BEST))
        .min_by(|a, b| {
            distance(&a.0)
                .total_cmp(&distance(&b.0))
                .then(lateral(a.2).total_cmp(&lateral(b.2)))
        });
    Ok(chosen.map(|(p, _, runs)| (*p, runs.to_vec())))
}
/// The AMPC table config: the base file's common settings, then the schedule's points (the
/// first road's), then the other roads' tables.
fn table_text(
    args: &TuneOptions,
    base_text: &str,
    tables: &[(Option<f64>, Vec<[f64; 4]>)],
) -> String {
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
        "# AMPC table tuned on our plant by `ddev tune-ampc` (the paper's section 4.2 procedure,\n\
         # automated): at each speed every grid point as a fixed LTV MPC on\n\
         # {};\n\
         # best summed J = RMS(dY)/0.1 m + RMS(yaw-rate error)/2 deg/s + RMS(beta)/1 deg; of the\n\
         # points within {:.0} % of the best the nearest to the row below, then the lowest lateral\n\
         # error. Held out (reported, not chosen on): {}.",
        Manoeuvre::TRAINING.map(Manoeuvre::label).join(", "),
        NEAR_BEST * 100.0,
        Manoeuvre::HELD_OUT.label()
    );
    if tables.len() > 1 {
        let _ = writeln!(
            text,
            "# On the other roads also nearest to the first road's row at the same speed (smooth\n\
             # over mu)."
        );
    }
    let _ = writeln!(
        text,
        "# Grid: Np {:?}, Qy {:?}, R_delta {:?}.",
        args.np, args.q_y, args.r_delta
    );
    let _ = writeln!(text, "name = \"ampc\"");
    let _ = writeln!(text, "{}", common.trim_end());
    let rows = |text: &mut String, points: &[[f64; 4]]| {
        for p in points {
            let _ = writeln!(text, "  [{:.1}, {}, {:.1}, {:.1}],", p[0], p[1], p[2], p[3]);
        }
        let _ = writeln!(text, "]");
    };
    let _ = writeln!(
        text,
        "\n[schedule]\nkind = \"adaptive\"\n# [speed_kmh, Np, Qy, R_delta]; held outside the first and last rows."
    );
    let Some(((first_mu, first), others)) = tables.split_first() else {
        return text;
    };
    if let Some(mu) = first_mu {
        let _ = writeln!(
            text,
            "# One table per road mu (the controllers told it); between two, interpolated.\nmu = {mu}"
        );
    }
    let _ = writeln!(text, "points = [");
    rows(&mut text, first);
    for (mu, points) in others {
        let _ = writeln!(
            text,
            "\n[[schedule.roads]]\nmu = {}\npoints = [",
            mu.unwrap_or(0.6)
        );
        rows(&mut text, points);
    }
    text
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
