//! The numbers a controls engineer reads off a run: RMS and peaks of tracking and stability.

use ddev_ampc::Fallback;

use crate::SimRow;

/// Summary of one closed-loop run. Angles in degrees, rates in deg/s (as the paper's tables).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    pub duration_s: f64,
    pub rms_lateral_error_m: f64,
    pub max_abs_lateral_error_m: f64,
    pub rms_yaw_rate_degps: f64,
    pub rms_yaw_rate_error_degps: f64,
    pub rms_beta_deg: f64,
    pub max_abs_beta_deg: f64,
    pub time_dyc_active_s: f64,
    /// Ticks whose QP did not return a usable solution.
    pub solver_failures: u64,
    /// Ticks whose command was a fallback (previous plan or hold).
    pub fallbacks: u64,
    pub final_x_m: f64,
    pub final_speed_mps: f64,
    /// The steering-failure fallback: first tick engaged (s) and the time engaged (s).
    pub steering_fallback_from_s: Option<f64>,
    pub steering_fallback_s: f64,
    /// How far the estimate was from the truth (state source `estimator`).
    pub estimation: Option<EstimationErrors>,
    /// RMS of the μ the controllers used − the road's under the car (the mean of its
    /// wheels').
    pub rms_mu_error: f64,
    /// The friction filter over the run (mismatch `estimate_mu`).
    pub friction: Option<FrictionErrors>,
}

/// The friction filter over a run, against the road's μ under the car.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrictionErrors {
    /// RMS of the filter's estimate − the road's (used or not).
    pub rms_estimate_error: f64,
    /// The estimate − the road's at the end of the run.
    pub final_estimate_error: f64,
    /// When the estimate first became confident (used), s.
    pub confident_from_s: Option<f64>,
}

/// RMS of estimate − truth over a run, and how often part of the estimate was invalid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EstimationErrors {
    pub rms_beta_deg: f64,
    pub max_abs_beta_deg: f64,
    pub rms_beta_rate_degps: f64,
    pub rms_vx_mps: f64,
    pub rms_yaw_rate_degps: f64,
    pub rms_yaw_deg: f64,
    pub rms_position_m: f64,
    /// Ticks with a validity bit off.
    pub invalid_ticks: u64,
}

/// Accumulates a [`Summary`] row by row.
#[derive(Debug, Clone)]
pub struct SummaryBuilder {
    period: f64,
    n: u64,
    sum_e2: f64,
    max_e: f64,
    sum_r2: f64,
    sum_re2: f64,
    sum_b2: f64,
    max_b: f64,
    dyc_ticks: u64,
    failures: u64,
    fallbacks: u64,
    last_x: f64,
    last_v: f64,
    fallback_from: Option<f64>,
    fallback_ticks: u64,
    /// Σ e² of β, β̇, v_x, r, yaw, position; max |e_β|; estimated ticks; invalid ticks.
    est_sq: [f64; 6],
    est_max_beta: f64,
    est_n: u64,
    est_invalid: u64,
    /// Σ e² of μ used (every tick) and μ estimated; estimated ticks, the last estimate
    /// error, when first confident.
    mu_sq: [f64; 2],
    mu_n: u64,
    mu_last: f64,
    mu_confident_from: Option<f64>,
}

impl SummaryBuilder {
    pub fn new(period: f64) -> Self {
        Self {
            period,
            n: 0,
            sum_e2: 0.0,
            max_e: 0.0,
            sum_r2: 0.0,
            sum_re2: 0.0,
            sum_b2: 0.0,
            max_b: 0.0,
            dyc_ticks: 0,
            failures: 0,
            fallbacks: 0,
            last_x: 0.0,
            last_v: 0.0,
            fallback_from: None,
            fallback_ticks: 0,
            est_sq: [0.0; 6],
            est_max_beta: 0.0,
            est_n: 0,
            est_invalid: 0,
            mu_sq: [0.0; 2],
            mu_n: 0,
            mu_last: 0.0,
            mu_confident_from: None,
        }
    }

    pub fn add(&mut self, r: &SimRow) {
        let e = r.lateral_error_m;
        let b = r.plant.state.beta_rad.to_degrees();
        self.n += 1;
        self.sum_e2 += e * e;
        self.max_e = self.max_e.max(e.abs());
        self.sum_r2 += r.plant.state.yaw_rate_radps.to_degrees().powi(2);
        self.sum_re2 += r.yaw_rate_error_radps().to_degrees().powi(2);
        self.sum_b2 += b * b;
        self.max_b = self.max_b.max(b.abs());
        self.dyc_ticks += u64::from(r.dyc.active);
        self.failures += u64::from(!r.ampc.status.is_usable());
        self.fallbacks += u64::from(r.ampc.fallback != Fallback::None);
        self.last_x = r.plant.state.x_m;
        self.last_v = r.plant.state.vx_mps;
        if r.dyc.steering_fallback {
            self.fallback_ticks += 1;
            self.fallback_from.get_or_insert(r.plant.state.t_s);
        }
        if let Some(est) = &r.estimate {
            let p = &r.plant;
            let eb = (est.beta_rad - p.state.beta_rad).to_degrees();
            let errors = [
                eb,
                (est.beta_rate_radps - p.state.beta_rate_radps).to_degrees(),
                est.vx_mps - p.state.vx_mps,
                (est.yaw_rate_radps - p.state.yaw_rate_radps).to_degrees(),
                ddev_vehicle::path::wrap_angle(est.yaw_rad - p.state.yaw_rad).to_degrees(),
                (est.x_m - p.state.x_m).hypot(est.y_m - p.state.y_m),
            ];
            for (sq, e) in self.est_sq.iter_mut().zip(errors) {
                *sq += e * e;
            }
            self.est_max_beta = self.est_max_beta.max(eb.abs());
            self.est_n += 1;
            self.est_invalid += u64::from(est.validity != ddev_vehicle::Validity::ALL);
        }
        let road = r.plant.state.mu;
        self.mu_sq[0] += (r.mu_used - road).powi(2);
        if let Some(f) = &r.friction {
            self.mu_sq[1] += (f.mu - road).powi(2);
            self.mu_n += 1;
            self.mu_last = f.mu - road;
            if f.confident {
                self.mu_confident_from.get_or_insert(r.plant.state.t_s);
            }
        }
    }

    pub fn finish(&self) -> Summary {
        self.over(self.n)
    }

    /// The rows added so far.
    pub fn rows(&self) -> u64 {
        self.n
    }

    /// A lower bound of the summary of a run of `ticks` ticks in all, from the ticks added so
    /// far: the tracking RMS (lateral, yaw rate, its error, β; μ used) taken over the whole run
    /// as if the remaining ticks added nothing (their sums of squares can only grow), and the
    /// counts so far. The estimation and friction errors (over their own ticks) and the maxima
    /// are the run's so far, not bounds.
    pub fn lower_bound(&self, ticks: u64) -> Summary {
        self.over(ticks.max(self.n))
    }

    /// The summary with the tracking RMS taken over `ticks` ticks.
    fn over(&self, ticks: u64) -> Summary {
        let n = ticks.max(1) as f64;
        Summary {
            duration_s: self.n as f64 * self.period,
            rms_lateral_error_m: (self.sum_e2 / n).sqrt(),
            max_abs_lateral_error_m: self.max_e,
            rms_yaw_rate_degps: (self.sum_r2 / n).sqrt(),
            rms_yaw_rate_error_degps: (self.sum_re2 / n).sqrt(),
            rms_beta_deg: (self.sum_b2 / n).sqrt(),
            max_abs_beta_deg: self.max_b,
            time_dyc_active_s: self.dyc_ticks as f64 * self.period,
            solver_failures: self.failures,
            fallbacks: self.fallbacks,
            final_x_m: self.last_x,
            final_speed_mps: self.last_v,
            steering_fallback_from_s: self.fallback_from,
            steering_fallback_s: self.fallback_ticks as f64 * self.period,
            estimation: (self.est_n > 0).then(|| {
                let rms = |i: usize| (self.est_sq[i] / self.est_n as f64).sqrt();
                EstimationErrors {
                    rms_beta_deg: rms(0),
                    max_abs_beta_deg: self.est_max_beta,
                    rms_beta_rate_degps: rms(1),
                    rms_vx_mps: rms(2),
                    rms_yaw_rate_degps: rms(3),
                    rms_yaw_deg: rms(4),
                    rms_position_m: rms(5),
                    invalid_ticks: self.est_invalid,
                }
            }),
            rms_mu_error: (self.mu_sq[0] / n).sqrt(),
            friction: (self.mu_n > 0).then(|| FrictionErrors {
                rms_estimate_error: (self.mu_sq[1] / self.mu_n as f64).sqrt(),
                final_estimate_error: self.mu_last,
                confident_from_s: self.mu_confident_from,
            }),
        }
    }
}

/// The cone strikes of a run on an ISO 3888 course (`None` on the other paths): the body of
/// `params` at the plant's pose of every row.
pub fn cone_score(
    params: &ddev_vehicle::VehicleParams,
    path: &ddev_vehicle::PathSpec,
    rows: &[crate::SimRow],
) -> Option<ddev_vehicle::path::cones::ConeScore> {
    use ddev_vehicle::path::cones::{ConeScore, Footprint};
    let gates = path.gates()?;
    let mut score = ConeScore::new(Footprint::of(params), &gates);
    for r in rows {
        let s = &r.plant.state;
        score.observe(s.t_s, s.x_m, s.y_m, s.yaw_rad);
    }
    Some(score)
}
