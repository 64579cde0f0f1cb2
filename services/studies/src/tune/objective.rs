//! What `ddev tune-ampc` scores a table point on: not one lane change at one held
//! speed, but the use the point serves at its speed v —
//!
//! - the scenario's lane change (the paper's double lane change) at v held (section 4.2),
//! - the same while accelerating through v at about [`ACCEL_MPS2`] (v reached at the lane
//!   change's middle), and while braking through it at about [`BRAKE_MPS2`]: the AMPC meets
//!   each point in transients, where the preview must cover a speed that is changing,
//! - the ISO 3888-1 course at v: a second lane change of the family, another geometry;
//!
//! and, held out (never chosen on, reported beside the choice so that a point that only fits
//! the training paths shows): the ISO 3888-2 course at v. Each run is a fixed LTV MPC with the
//! point's (N_p, Q_y, R_Δδ), scored by [`score`]; a point's objective is the sum over the
//! training runs.

use std::cmp::Ordering;

use ddev_sim::{SimSetup, Simulation, Summary, SummaryBuilder};
use ddev_vehicle::SpeedProfile;
use ddev_vehicle::path::{Path, PathSpec};

/// Acceleration through the table speed, m/s² (below tab4's 2.3 m/s² peak, which is a test).
pub const ACCEL_MPS2: f64 = 1.5;
/// Deceleration through the table speed, m/s² (the hub motors brake at 3.7 m/s² at most).
pub const BRAKE_MPS2: f64 = 2.0;
/// Where a ramp passes the table speed, m: the middle of the double lane change (X ≈ 15..75 m).
const THROUGH_AT_M: f64 = 45.0;
/// How far a lane-change run drives, m: the double lane change and 35 m of settling.
const DLC_RUN_M: f64 = 110.0;
/// Driven beyond an ISO course's exit gate, m.
const ISO_AFTER_EXIT_M: f64 = 15.0;
/// A ramp stays above this fraction of the table speed (and above 5 km/h, below which the paper
/// holds its table): it passes through the point's speed range, not down to a crawl, where the
/// condensed QP is ill-conditioned (docs/paper-reproduction.md, tab4) whatever the point.
const RAMP_FLOOR: f64 = 0.5;

/// One manoeuvre of the objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Manoeuvre {
    Held,
    Accelerating,
    Braking,
    Iso3888_1,
    /// Held out: reported, never chosen on.
    Iso3888_2,
}

impl Manoeuvre {
    /// The runs a point's objective sums.
    pub const TRAINING: [Manoeuvre; 4] = [
        Manoeuvre::Held,
        Manoeuvre::Accelerating,
        Manoeuvre::Braking,
        Manoeuvre::Iso3888_1,
    ];
    pub const HELD_OUT: Manoeuvre = Manoeuvre::Iso3888_2;

    /// A column head.
    pub fn label(self) -> &'static str {
        match self {
            Manoeuvre::Held => "DLC held",
            Manoeuvre::Accelerating => "DLC accel.",
            Manoeuvre::Braking => "DLC braking",
            Manoeuvre::Iso3888_1 => "ISO 3888-1",
            Manoeuvre::Iso3888_2 => "ISO 3888-2",
        }
    }
}

/// The combined metric (lower is better), one term each for accuracy, yaw stability and
/// sideslip: J = RMS(ΔY)/0.1 m + RMS(φ̇ − φ̇_ref)/2 deg/s + RMS(β)/1 deg, plus 100 per tick
/// whose QP failed.
pub fn score(s: &Summary) -> f64 {
    s.rms_lateral_error_m / 0.1
        + s.rms_yaw_rate_error_degps / 2.0
        + s.rms_beta_deg / 1.0
        + 100.0 * s.solver_failures as f64
}

/// What the report needs of one run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Scored {
    pub j: f64,
    pub rms_lateral_error_m: f64,
    pub rms_yaw_rate_error_degps: f64,
    pub rms_beta_deg: f64,
}

/// The paths of the manoeuvres, built once for every run.
pub struct Family {
    lane_change: Path,
    iso_1: (PathSpec, Path),
    iso_2: (PathSpec, Path),
}

impl Family {
    /// The lane change of `base`'s scenario, and the ISO courses for its vehicle's body width.
    pub fn new(base: &SimSetup) -> Self {
        let w = base.params.chassis.body_width_m.clamp(1.0, 3.0);
        let iso = |spec: PathSpec| {
            let path = Path::from_spec(&spec);
            (spec, path)
        };
        Self {
            lane_change: base.scenario.build_path(),
            iso_1: iso(PathSpec::Iso3888_1 {
                vehicle_width_m: w,
                length_m: 160.0,
            }),
            iso_2: iso(PathSpec::Iso3888_2 {
                vehicle_width_m: w,
                length_m: 100.0,
            }),
        }
    }

    /// One run of manoeuvre `m` at table speed `kmh` with the MPC schedule `base.mpc` has.
    pub fn run(&self, base: &SimSetup, m: Manoeuvre, kmh: f64) -> Result<Scored, String> {
        Ok(scored(&self.start(base, m, kmh)?.run(|_| {})))
    }

    /// The training runs ([`Manoeuvre::TRAINING`]) at `kmh`, stepped side by side, each as
    /// [`run`](Self::run) runs it; stopped (`None`) as soon as the sum of their scores' lower
    /// bounds ([`SummaryBuilder::lower_bound`]: each RMS over its whole run as if the ticks to
    /// come added nothing) exceeds `limit`: the point's summed score would too. Side by side,
    /// every lane change of the four counts from the start, and a hopeless point is seen
    /// sooner than one run after another.
    pub fn train(
        &self,
        base: &SimSetup,
        kmh: f64,
        limit: f64,
    ) -> Result<Option<Vec<Scored>>, String> {
        let mut runs = Manoeuvre::TRAINING
            .iter()
            .map(|&m| self.start(base, m, kmh).map(Running::new))
            .collect::<Result<Vec<_>, _>>()?;
        loop {
            let mut stepped = false;
            for r in &mut runs {
                stepped |= r.step();
            }
            let bound: f64 = runs
                .iter()
                .map(|r| score(&r.summary.lower_bound(r.ticks)))
                .sum();
            // a NaN bound runs on (the point's J will be NaN, as without a limit)
            if bound.partial_cmp(&limit) == Some(Ordering::Greater) {
                return Ok(None);
            }
            if !stepped {
                return Ok(Some(
                    runs.iter().map(|r| scored(&r.summary.finish())).collect(),
                ));
            }
        }
    }

    /// The simulation of manoeuvre `m` at table speed `kmh`.
    fn start(&self, base: &SimSetup, m: Manoeuvre, kmh: f64) -> Result<Simulation, String> {
        let mut s = base.clone();
        s.scenario.initial.vx_mps = None;
        let held = |run_m: f64| (constant(kmh), run_m / (kmh / 3.6).max(0.1));
        let ramp = |a: f64| {
            let points = through(kmh, a);
            let t = ramp_time_s(&points, DLC_RUN_M);
            (SpeedProfile::PiecewiseDistance { points }, t)
        };
        let ((speed, duration_s), path) = match m {
            Manoeuvre::Held => (held(DLC_RUN_M), &self.lane_change),
            Manoeuvre::Accelerating => (ramp(ACCEL_MPS2), &self.lane_change),
            Manoeuvre::Braking => (ramp(-BRAKE_MPS2), &self.lane_change),
            Manoeuvre::Iso3888_1 | Manoeuvre::Iso3888_2 => {
                let (spec, path) = if m == Manoeuvre::Iso3888_1 {
                    &self.iso_1
                } else {
                    &self.iso_2
                };
                s.scenario.path = spec.clone();
                let exit = spec.gates().map_or(0.0, |g| g[2].x_end);
                (held(exit + ISO_AFTER_EXIT_M), path)
            }
        };
        s.scenario.duration_s = duration_s.clamp(3.0, 60.0);
        s.scenario.speed = speed;
        Simulation::with_path(s, path.clone()).map_err(|e| e.to_string())
    }
}

/// A training run under way: its simulation, its summary so far, its length in ticks.
struct Running {
    sim: Simulation,
    summary: SummaryBuilder,
    ticks: u64,
}

impl Running {
    fn new(sim: Simulation) -> Self {
        Self {
            summary: SummaryBuilder::new(sim.setup().control_period_s),
            ticks: sim.ticks(),
            sim,
        }
    }

    /// One tick as [`Simulation::run`] steps it (to the end, or an external plant's failure);
    /// false when the run was over.
    fn step(&mut self) -> bool {
        if self.summary.rows() >= self.ticks || self.sim.failure().is_some() {
            return false;
        }
        self.summary.add(&self.sim.step());
        true
    }
}

/// What the report needs of a run's summary.
fn scored(s: &Summary) -> Scored {
    Scored {
        j: score(s),
        rms_lateral_error_m: s.rms_lateral_error_m,
        rms_yaw_rate_error_degps: s.rms_yaw_rate_error_degps,
        rms_beta_deg: s.rms_beta_deg,
    }
}

fn constant(kmh: f64) -> SpeedProfile {
    SpeedProfile::Constant { speed_kmh: kmh }
}

/// The points ([distance m, speed km/h]) of a speed ramp through `kmh` at [`THROUGH_AT_M`],
/// with the speeds at 0 and twice that distance those of a constant acceleration `a` (m/s²,
/// negative: braking), held at [`RAMP_FLOOR`] of `kmh` (and 5 km/h) at least.
fn through(kmh: f64, a: f64) -> Vec<[f64; 2]> {
    let v = kmh / 3.6;
    let floor = (RAMP_FLOOR * kmh).max(5.0) / 3.6;
    let at = |ds: f64| (v * v + 2.0 * a * ds).max(floor * floor).sqrt() * 3.6;
    vec![
        [0.0, at(-THROUGH_AT_M)],
        [THROUGH_AT_M, kmh],
        [2.0 * THROUGH_AT_M, at(THROUGH_AT_M)],
    ]
}

/// Time to drive `distance_m` at the speeds of a ramp's `points` ([distance m, speed km/h],
/// speed linear in distance between them, held after the last: dt = ds / v integrates to a
/// logarithm).
fn ramp_time_s(points: &[[f64; 2]], distance_m: f64) -> f64 {
    let mps = |kmh: f64| (kmh / 3.6).max(0.1);
    let mut t = 0.0;
    let mut s = 0.0;
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = (b[0].min(distance_m) - a[0].max(s)).max(0.0);
        let (va, vb) = (mps(a[1]), mps(b[1]));
        t += if (vb - va).abs() < 1e-9 {
            d / va
        } else {
            // the whole segment's law, over the part of it driven
            let len = b[0] - a[0];
            let v_at = |x: f64| va + (vb - va) * (x - a[0]) / len;
            let (x0, x1) = (a[0].max(s), a[0].max(s) + d);
            len / (vb - va) * (v_at(x1) / v_at(x0)).ln()
        };
        s = b[0];
    }
    let last = points.last().map_or(1.0, |p| mps(p[1]));
    t + (distance_m - s).max(0.0) / last
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ramps pass the table speed at the lane change's middle, at the stated acceleration
    /// (v² = v₀² + 2 a s between the ends), floored at 5 km/h.
    #[test]
    fn a_ramp_passes_the_table_speed_at_the_middle_at_its_acceleration() {
        let points = through(62.0, 1.5);
        assert_eq!(points[1], [45.0, 62.0]);
        let (v0, v, v2) = (points[0][1] / 3.6, 62.0 / 3.6, points[2][1] / 3.6);
        assert!(((v * v - v0 * v0) / (2.0 * 45.0) - 1.5).abs() < 1e-9);
        assert!(((v2 * v2 - v * v) / (2.0 * 45.0) - 1.5).abs() < 1e-9);
        let points = through(18.0, -2.0);
        assert!(
            (points[2][1] - 9.0).abs() < 1e-12,
            "braking from 18 km/h at 2 m/s² over 45 m ends at the floor, half the speed"
        );
        assert!(points[0][1] > 18.0);
    }

    /// The travel time of a linear-in-distance ramp is d/(v_b − v_a) · ln(v_b/v_a), checked
    /// against a fine sum of ds/v.
    #[test]
    fn a_ramps_time_integrates_ds_over_v() {
        let points = through(40.0, 1.5);
        let p = SpeedProfile::PiecewiseDistance {
            points: points.clone(),
        };
        let mut t = 0.0;
        let n = 200_000;
        let ds = 110.0 / n as f64;
        for i in 0..n {
            let s = (i as f64 + 0.5) * ds;
            t += ds / p.target_mps(s, 0.0);
        }
        assert!((ramp_time_s(&points, 110.0) - t).abs() < 1e-6, "{t}");
    }
}
