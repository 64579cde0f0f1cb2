//! When DYC acts: the rule of eq. 19 with hysteresis, a minimum on-time and a ramp.
//!
//! The vehicle is judged stable while |φ̇ − φ̇_d| ≤ e_on and |B₁β̇ + B₂β| ≤ 1 (eq. 19);
//! otherwise DYC engages. It releases only when both values are below `release_fraction` of
//! their thresholds and it has been on for `min_on_time_s`. The applied yaw moment is the LQR
//! moment times a factor that ramps between 0 and 1 over `ramp_time_s`, so M_z never steps.

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate, check_positive, check_range};

/// `[intervention]` of `configs/controllers/dyc.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InterventionConfig {
    /// e_on of eq. 19, rad/s (paper: 0.035).
    pub yaw_rate_error_threshold_radps: f64,
    /// B₁, s (weights β̇).
    pub b1_s: f64,
    /// B₂, 1/rad (weights β).
    pub b2_per_rad: f64,
    /// Release below this fraction of both thresholds (hysteresis), in (0, 1].
    pub release_fraction: f64,
    pub min_on_time_s: f64,
    pub ramp_time_s: f64,
}

impl Validate for InterventionConfig {
    fn validate(&self) -> Result<(), FieldError> {
        check_positive(
            "yaw_rate_error_threshold_radps",
            self.yaw_rate_error_threshold_radps,
            1.0,
        )?;
        check_range("b1_s", self.b1_s, 0.0, 100.0)?;
        check_range("b2_per_rad", self.b2_per_rad, 0.0, 1000.0)?;
        check_positive("release_fraction", self.release_fraction, 1.0)?;
        check_range("min_on_time_s", self.min_on_time_s, 0.0, 10.0)?;
        check_range("ramp_time_s", self.ramp_time_s, 0.0, 10.0)
    }
}

/// The intervention state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intervention {
    cfg: InterventionConfig,
    active: bool,
    on_time_s: f64,
    factor: f64,
}

/// What the rule decided this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InterventionState {
    pub active: bool,
    /// Ramp factor applied to the LQR moment, 0..=1.
    pub factor: f64,
    /// |B₁β̇ + B₂β|.
    pub phase_plane: f64,
    /// φ̇ − φ̇_d.
    pub yaw_rate_error_radps: f64,
}

impl Intervention {
    pub fn new(cfg: InterventionConfig) -> Self {
        Self {
            cfg,
            active: false,
            on_time_s: 0.0,
            factor: 0.0,
        }
    }

    /// |B₁β̇ + B₂β| of eq. 19.
    pub fn phase_plane(&self, beta: f64, beta_rate: f64) -> f64 {
        (self.cfg.b1_s * beta_rate + self.cfg.b2_per_rad * beta).abs()
    }

    /// Advance by `dt` with the current yaw-rate error and sideslip state.
    pub fn update(
        &mut self,
        yaw_rate_error: f64,
        beta: f64,
        beta_rate: f64,
        dt: f64,
    ) -> InterventionState {
        let c = &self.cfg;
        let phase = self.phase_plane(beta, beta_rate);
        let e = yaw_rate_error.abs();
        let unstable = e > c.yaw_rate_error_threshold_radps || phase > 1.0;
        let calm =
            e < c.release_fraction * c.yaw_rate_error_threshold_radps && phase < c.release_fraction;
        if self.active {
            self.on_time_s += dt;
            if calm && self.on_time_s >= c.min_on_time_s - 1e-9 {
                self.active = false;
            }
        } else if unstable {
            self.active = true;
            self.on_time_s = 0.0;
        }
        let target = if self.active { 1.0 } else { 0.0 };
        let step = if c.ramp_time_s > 0.0 {
            dt / c.ramp_time_s
        } else {
            1.0
        };
        self.factor += (target - self.factor).clamp(-step, step);
        if (target - self.factor).abs() < 1e-9 {
            self.factor = target; // no rounding residue from summing dt/ramp
        }
        InterventionState {
            active: self.active,
            factor: self.factor,
            phase_plane: phase,
            yaw_rate_error_radps: yaw_rate_error,
        }
    }

    /// Back to inactive with no moment (e.g. after invalid input).
    pub fn reset(&mut self) {
        *self = Self::new(self.cfg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> InterventionConfig {
        InterventionConfig {
            yaw_rate_error_threshold_radps: 0.035,
            b1_s: 1.0,
            b2_per_rad: 10.0,
            release_fraction: 0.8,
            min_on_time_s: 0.3,
            ramp_time_s: 0.1,
        }
    }
    const DT: f64 = 0.01;

    #[test]
    fn engages_just_above_the_yaw_rate_threshold_and_not_at_it() {
        let mut i = Intervention::new(cfg());
        assert!(
            !i.update(0.035, 0.0, 0.0, DT).active,
            "|e| = threshold is stable (eq. 19: ≤)"
        );
        assert!(!i.update(-0.0349, 0.0, 0.0, DT).active);
        assert!(i.update(-0.0351, 0.0, 0.0, DT).active);
    }

    #[test]
    fn engages_outside_the_phase_plane_region() {
        let mut i = Intervention::new(cfg());
        // B1 β̇ + B2 β = 0.3 + 0.69 = 0.99 → inside
        assert!(!i.update(0.0, 0.069, 0.3, DT).active);
        // 0.3 + 0.71 = 1.01 → outside
        let s = i.update(0.0, 0.071, 0.3, DT);
        assert!(s.active && (s.phase_plane - 1.01).abs() < 1e-12);
    }

    #[test]
    fn hysteresis_and_minimum_on_time_hold_it_on() {
        let mut i = Intervention::new(cfg());
        assert!(i.update(0.05, 0.0, 0.0, DT).active);
        // back below the threshold but above the release level: stays on however long
        for _ in 0..100 {
            assert!(i.update(0.030, 0.0, 0.0, DT).active);
        }
        // calm, and on for > 0.3 s: releases
        assert!(!i.update(0.020, 0.0, 0.0, DT).active);
        // a short spike: on for at least 0.3 s even when calm at once
        assert!(i.update(0.05, 0.0, 0.0, DT).active);
        let mut ticks = 0;
        while i.update(0.0, 0.0, 0.0, DT).active {
            ticks += 1;
        }
        assert_eq!(ticks, 29, "released on the tick the on-time reaches 0.3 s");
    }

    #[test]
    fn the_factor_ramps_instead_of_stepping() {
        let mut i = Intervention::new(cfg());
        let mut last = 0.0;
        let mut ticks_to_full = 0;
        for k in 0..50 {
            let s = i.update(0.1, 0.0, 0.0, DT);
            assert!(
                s.factor - last <= DT / 0.1 + 1e-12,
                "rises by at most dt/ramp per tick"
            );
            last = s.factor;
            if s.factor >= 1.0 && ticks_to_full == 0 {
                ticks_to_full = k + 1;
            }
        }
        assert_eq!(ticks_to_full, 10);
        i.reset();
        assert_eq!(i.update(0.0, 0.0, 0.0, DT).factor, 0.0);
    }
}
