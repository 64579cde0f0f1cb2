//! The grid search of `ddev tune-ampc`: the grid within the paper's limits, its points run
//! in waves that stop a point once it cannot be chosen, and the choice at each speed.

use ddev_ampc::Schedule;
use ddev_sim::SimSetup;
use rayon::prelude::*;

use super::objective::{Family, Scored};
use super::{GridPoint, NEAR_BEST, Outcome, ROADS_MAX, Study, TuneOptions, total};

impl Study {
    /// Per grid point, its rank among the points of its road and speed by distance to the
    /// base table's point there (0: the nearest, a good point; ties in grid order).
    pub(super) fn ranks(&self) -> Vec<usize> {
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
    pub(super) fn base_point(&self, road: usize, kmh: f64) -> ddev_ampc::MpcParams {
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
    pub(super) fn point(&self, family: &Family, j: usize, limit: f64) -> Outcome {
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
pub(super) fn log_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x / y).ln().powi(2)).sum()
}

/// `base` with its MPC on `schedule`.
pub(super) fn with_schedule(base: &SimSetup, schedule: Schedule) -> SimSetup {
    let mut s = base.clone();
    s.mpc.schedule = schedule;
    s
}

/// The grid within the paper's limits.
pub(super) fn check_grid(args: &TuneOptions) -> anyhow::Result<()> {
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
pub(super) fn grid(args: &TuneOptions, roads: usize, nc: usize) -> Vec<GridPoint> {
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
pub(super) fn run_grid(study: &Study, mine: &[usize]) -> Vec<Outcome> {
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
pub(super) fn choose(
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
