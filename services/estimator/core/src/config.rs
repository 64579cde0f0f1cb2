//! `configs/controllers/estimator.toml`: the estimator's sensor noise, process noise, gates,
//! timeouts and validity limits.

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate, check_positive};

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorConfig {
    pub noise: Noise,
    pub process: Process,
    pub gate: Gate,
    pub timeout: Timeout,
    pub limits: Limits,
    /// The road friction filter ([`crate::friction`]); default when the file has none.
    #[serde(default)]
    pub friction: crate::friction::FrictionConfig,
}

/// 1σ of each measurement, as the filter models it.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Noise {
    pub accel_mps2: f64,
    pub gyro_radps: f64,
    pub wheel_speed_mps: f64,
    pub steering_rad: f64,
    pub gnss_position_m: f64,
    pub gnss_heading_rad: f64,
}

/// Process-noise densities (1σ per √s) and model uncertainties.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Process {
    pub vx_mps2: f64,
    pub vy_mps2: f64,
    pub yaw_accel_radps2: f64,
    pub ay_bias_mps2: f64,
    pub model_ay_mps2: f64,
    pub slip_fraction: f64,
    pub model_only_factor: f64,
    pub heading_radps: f64,
    pub position_mps: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gate {
    pub sigma: f64,
    pub wheel_reset_ticks: u32,
    /// A wheel whose drive force |T/r| exceeds this share of μ F_z is left out of v_x.
    pub wheel_force_utilisation: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timeout {
    pub imu_s: f64,
    pub wheel_speed_s: f64,
    pub steering_s: f64,
    pub gnss_s: f64,
}

/// Above these 1σ an estimate is flagged invalid.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    pub vx_std_mps: f64,
    pub beta_std_rad: f64,
    pub yaw_std_rad: f64,
    pub position_std_m: f64,
}

impl Validate for EstimatorConfig {
    fn validate(&self) -> Result<(), FieldError> {
        let n = &self.noise;
        for (f, v, max) in [
            ("noise.accel_mps2", n.accel_mps2, 10.0),
            ("noise.gyro_radps", n.gyro_radps, 1.0),
            ("noise.wheel_speed_mps", n.wheel_speed_mps, 10.0),
            ("noise.steering_rad", n.steering_rad, 0.1),
            ("noise.gnss_position_m", n.gnss_position_m, 100.0),
            ("noise.gnss_heading_rad", n.gnss_heading_rad, 1.0),
            ("process.vx_mps2", self.process.vx_mps2, 100.0),
            ("process.vy_mps2", self.process.vy_mps2, 100.0),
            (
                "process.yaw_accel_radps2",
                self.process.yaw_accel_radps2,
                100.0,
            ),
            ("process.ay_bias_mps2", self.process.ay_bias_mps2, 10.0),
            ("process.model_ay_mps2", self.process.model_ay_mps2, 100.0),
            ("process.slip_fraction", self.process.slip_fraction, 10.0),
            (
                "process.model_only_factor",
                self.process.model_only_factor,
                1e4,
            ),
            ("process.heading_radps", self.process.heading_radps, 1.0),
            ("process.position_mps", self.process.position_mps, 100.0),
            ("gate.sigma", self.gate.sigma, 100.0),
            (
                "gate.wheel_force_utilisation",
                self.gate.wheel_force_utilisation,
                10.0,
            ),
            ("timeout.imu_s", self.timeout.imu_s, 10.0),
            ("timeout.wheel_speed_s", self.timeout.wheel_speed_s, 10.0),
            ("timeout.steering_s", self.timeout.steering_s, 10.0),
            ("timeout.gnss_s", self.timeout.gnss_s, 100.0),
            ("limits.vx_std_mps", self.limits.vx_std_mps, 100.0),
            ("limits.beta_std_rad", self.limits.beta_std_rad, 1.0),
            ("limits.yaw_std_rad", self.limits.yaw_std_rad, 10.0),
            ("limits.position_std_m", self.limits.position_std_m, 1e4),
        ] {
            check_positive(f, v, max)?;
        }
        self.friction.validate().map_err(|e| e.within("friction"))?;
        if self.gate.wheel_reset_ticks == 0 {
            return Err(FieldError::new(
                "gate.wheel_reset_ticks",
                0,
                "allowed: at least 1",
            ));
        }
        Ok(())
    }
}
