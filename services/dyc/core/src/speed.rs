//! Longitudinal speed control: the total drive force F_x that tracks the scenario's speed
//! profile (CarSim's driver model in the paper). PI on the speed error plus a feed-forward of
//! the driving resistance and of the profile's acceleration, with conditional integration as
//! anti-windup.

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate, check_positive, check_range};

/// `[speed]` of `configs/controllers/dyc.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedConfig {
    /// Proportional gain as an acceleration per speed error, 1/s.
    pub kp_per_s: f64,
    /// Integral gain, 1/s².
    pub ki_per_s2: f64,
}

impl Validate for SpeedConfig {
    fn validate(&self) -> Result<(), FieldError> {
        check_positive("kp_per_s", self.kp_per_s, 100.0)?;
        check_range("ki_per_s2", self.ki_per_s2, 0.0, 100.0)
    }
}

/// PI speed controller with anti-windup.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedController {
    cfg: SpeedConfig,
    mass_kg: f64,
    /// Integral of the speed error, m.
    integral: f64,
}

impl SpeedController {
    pub fn new(cfg: SpeedConfig, mass_kg: f64) -> Self {
        Self {
            cfg,
            mass_kg,
            integral: 0.0,
        }
    }

    /// F_x for target `v_ref`, speed `vx`, feed-forward force `resistance_n`, limited to
    /// ±`fx_max`; integrates only while unsaturated or when the error unwinds it.
    pub fn update(&mut self, v_ref: f64, vx: f64, resistance_n: f64, fx_max: f64, dt: f64) -> f64 {
        let e = v_ref - vx;
        let c = &self.cfg;
        let raw = |i: f64| self.mass_kg * (c.kp_per_s * e + c.ki_per_s2 * i) + resistance_n;
        let candidate = self.integral + e * dt;
        let unsat = raw(candidate);
        if unsat.abs() <= fx_max || unsat.signum() != e.signum() {
            self.integral = candidate;
        }
        raw(self.integral).clamp(-fx_max, fx_max)
    }

    pub fn reset(&mut self) {
        self.integral = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_a_step_without_steady_error_and_does_not_wind_up() {
        let mut c = SpeedController::new(
            SpeedConfig {
                kp_per_s: 1.0,
                ki_per_s2: 0.3,
            },
            1000.0,
        );
        // first-order plant: m v̇ = F − 300
        let (mut v, dt) = (10.0, 0.01);
        for _ in 0..3000 {
            let f = c.update(15.0, v, 300.0, 2000.0, dt);
            v += (f - 300.0) / 1000.0 * dt;
        }
        assert!((v - 15.0).abs() < 1e-3, "{v}");
        // a long saturation does not leave a wound-up integral: small overshoot afterwards
        let mut c = SpeedController::new(
            SpeedConfig {
                kp_per_s: 1.0,
                ki_per_s2: 0.3,
            },
            1000.0,
        );
        let mut v = 0.0;
        let mut peak: f64 = 0.0;
        for _ in 0..6000 {
            let f = c.update(20.0, v, 0.0, 1000.0, dt);
            v += f / 1000.0 * dt;
            peak = peak.max(v);
        }
        assert!(peak < 20.0 * 1.1, "overshoot bounded: {peak}");
    }
}
