//! The numbers a controls engineer reads off a run: RMS and peaks of tracking and stability.

use ddev_ampc::Fallback;

use crate::SimRow;

/// Summary of one closed-loop run. Angles in degrees, rates in deg/s (as the paper's tables).
#[derive(Debug, Clone, Copy, PartialEq)]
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
        }
    }

    pub fn add(&mut self, r: &SimRow) {
        let e = r.ampc.lateral_error_m;
        let b = r.plant.beta_rad.to_degrees();
        self.n += 1;
        self.sum_e2 += e * e;
        self.max_e = self.max_e.max(e.abs());
        self.sum_r2 += r.plant.yaw_rate_radps.to_degrees().powi(2);
        self.sum_re2 += r.yaw_rate_error_radps().to_degrees().powi(2);
        self.sum_b2 += b * b;
        self.max_b = self.max_b.max(b.abs());
        self.dyc_ticks += u64::from(r.dyc.active);
        self.failures += u64::from(!r.ampc.status.is_usable());
        self.fallbacks += u64::from(r.ampc.fallback != Fallback::None);
        self.last_x = r.plant.x_m;
        self.last_v = r.plant.vx_mps;
    }

    pub fn finish(&self) -> Summary {
        let n = self.n.max(1) as f64;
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
        }
    }
}
