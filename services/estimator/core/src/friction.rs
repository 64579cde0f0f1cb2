//! Road friction from the tire forces the estimator already models: a scalar Kalman filter
//! on μ whose measurement is the lateral acceleration. The single-track model with the brush
//! tire (eq. 3, eq. 7; [`VehicleModel::forces`]) predicts a_y(μ) at the state; the measured
//! a_y corrects μ by the model's slope ∂a_y/∂μ.
//!
//! Below saturation the brush tire's force barely depends on μ (its slope is C_α): the slope
//! is then near zero, μ is not observable, and the filter does not update — it **holds** its
//! value (the assumed μ until the road has been felt) while its variance grows with the
//! random walk. The estimate is *confident* when its 1σ is below the configured limit; the
//! controllers use it only then, else the assumed μ.
//!
//! Pure and deterministic; no allocation.

use ddev_vehicle::{State, VehicleParams};
use serde::Deserialize;

use crate::model::{ModelInput, VehicleModel};
use ddev_vehicle::config::{FieldError, Validate, check_range};

/// `[friction]` of configs/controllers/estimator.toml.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionConfig {
    /// 1σ of μ before the road has been felt.
    pub initial_std: f64,
    /// Random walk of μ, 1σ per √s (how fast the road may change).
    pub walk_std_per_sqrt_s: f64,
    /// 1σ of the a_y measurement against the model, m/s² (sensor noise and model error).
    pub ay_std_mps2: f64,
    /// The least |∂a_y/∂μ| (m/s² per unit μ) that counts as excitation: below, no update.
    pub min_slope_mps2: f64,
    /// The estimate is used when its 1σ is below this.
    pub confident_std: f64,
    /// μ stays within these.
    pub mu_min: f64,
    pub mu_max: f64,
    /// Below this speed the slip angles mean little: no update, m/s.
    pub min_speed_mps: f64,
}

impl Default for FrictionConfig {
    fn default() -> Self {
        Self {
            initial_std: 0.3,
            walk_std_per_sqrt_s: 0.02,
            ay_std_mps2: 0.3,
            min_slope_mps2: 1.0,
            confident_std: 0.08,
            mu_min: 0.1,
            mu_max: 1.2,
            min_speed_mps: 3.0,
        }
    }
}

impl Validate for FrictionConfig {
    fn validate(&self) -> Result<(), FieldError> {
        check_range("initial_std", self.initial_std, 1e-3, 2.0)?;
        check_range("walk_std_per_sqrt_s", self.walk_std_per_sqrt_s, 0.0, 1.0)?;
        check_range("ay_std_mps2", self.ay_std_mps2, 1e-3, 10.0)?;
        check_range("min_slope_mps2", self.min_slope_mps2, 0.0, 100.0)?;
        check_range("confident_std", self.confident_std, 1e-3, 2.0)?;
        check_range("mu_min", self.mu_min, 0.05, 1.5)?;
        check_range("mu_max", self.mu_max, self.mu_min, 2.0)?;
        check_range("min_speed_mps", self.min_speed_mps, 0.0, 50.0)
    }
}

/// What the filter makes of the road at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct FrictionEstimate {
    /// The estimate and its 1σ.
    pub mu: f64,
    pub std: f64,
    /// The μ the controllers are given: the estimate when confident, else the assumed μ.
    pub mu_used: f64,
    pub confident: bool,
    /// Whether this tick's a_y updated the estimate (enough excitation).
    pub updated: bool,
}

/// The μ filter of one run: call [`FrictionEstimator::step`] once per control tick.
#[derive(Debug, Clone)]
pub struct FrictionEstimator {
    cfg: FrictionConfig,
    model: VehicleModel,
    mu: f64,
    var: f64,
}

/// Step of μ for the model's slope by central difference.
const SLOPE_STEP: f64 = 0.01;

impl FrictionEstimator {
    /// Starts at the assumed μ with `initial_std`.
    pub fn new(params: &VehicleParams, cfg: FrictionConfig, assumed_mu: f64) -> Self {
        Self {
            cfg,
            model: VehicleModel::new(params),
            mu: assumed_mu.clamp(cfg.mu_min, cfg.mu_max),
            var: cfg.initial_std * cfg.initial_std,
        }
    }

    /// The μ to use now: the estimate when confident, else `assumed_mu` (what the next
    /// [`FrictionEstimator::step`] starts from; the state estimator's model takes it).
    pub fn used(&self, assumed_mu: f64) -> f64 {
        if self.var.sqrt() < self.cfg.confident_std {
            self.mu
        } else {
            assumed_mu
        }
    }

    /// One tick `dt_s` long: the state (v_x, v_y, r, δ, loads and the measured a_y) and the
    /// drive torques; `assumed_mu` is what the controllers are given while not confident.
    pub fn step(
        &mut self,
        s: &State,
        torque_nm: [f64; 4],
        assumed_mu: f64,
        dt_s: f64,
    ) -> FrictionEstimate {
        let c = self.cfg;
        self.var = (self.var + c.walk_std_per_sqrt_s.powi(2) * dt_s.max(0.0))
            .min(c.initial_std * c.initial_std);
        let inputs = [s.vx_mps, s.vy_mps, s.yaw_rate_radps, s.delta_rad, s.ay_mps2];
        let finite = inputs.iter().chain(&s.wheel_load_n).chain(&torque_nm);
        let mut updated = false;
        if finite.clone().all(|v| v.is_finite()) && s.vx_mps >= c.min_speed_mps {
            let ay = |mu: f64| {
                let u = ModelInput {
                    delta_rad: s.delta_rad,
                    torque_nm,
                    wheel_load_n: s.wheel_load_n,
                    mu,
                };
                self.model
                    .forces(s.vx_mps, s.vy_mps, s.yaw_rate_radps, &u)
                    .ay_mps2
            };
            let h = (ay(self.mu + SLOPE_STEP) - ay(self.mu - SLOPE_STEP)) / (2.0 * SLOPE_STEP);
            if h.abs() >= c.min_slope_mps2 {
                let r = c.ay_std_mps2 * c.ay_std_mps2;
                let k = self.var * h / (h * h * self.var + r);
                let innovation = s.ay_mps2 - ay(self.mu);
                self.mu = (self.mu + k * innovation).clamp(c.mu_min, c.mu_max);
                self.var *= 1.0 - k * h;
                updated = true;
            }
        }
        let std = self.var.sqrt();
        FrictionEstimate {
            mu: self.mu,
            std,
            mu_used: self.used(assumed_mu),
            confident: std < c.confident_std,
            updated,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// A turn of the model itself on a road of `mu_road` at 16 m/s: the state whose measured
    /// a_y is the model's at `mu_road`, with lateral speed `vy`, yaw rate `r` and steering
    /// `delta`.
    fn turn(p: &VehicleParams, mu_road: f64, (vy, r, delta): (f64, f64, f64)) -> State {
        let m = VehicleModel::new(p);
        let loads = m.loads.loads_n(0.0, 0.0, 100.0);
        let vx = 16.0;
        let u = ModelInput {
            delta_rad: delta,
            torque_nm: [0.0; 4],
            wheel_load_n: loads,
            mu: mu_road,
        };
        let ay = m.forces(vx, vy, r, &u).ay_mps2;
        State {
            vx_mps: vx,
            vy_mps: vy,
            yaw_rate_radps: r,
            delta_rad: delta,
            ay_mps2: ay,
            wheel_load_n: loads,
            ..State::default()
        }
    }

    #[test]
    fn near_saturation_it_finds_the_road_and_becomes_confident() {
        let p = VehicleParams::paper().unwrap();
        for mu_road in [0.45, 0.8] {
            let mut f = FrictionEstimator::new(&p, FrictionConfig::default(), 0.6);
            let s = turn(&p, mu_road, (-1.2, 0.3, 0.08));
            let mut e = FrictionEstimate::default();
            for _ in 0..200 {
                e = f.step(&s, [0.0; 4], 0.6, 0.01);
            }
            assert!(e.updated && e.confident, "{mu_road}: {e:?}");
            assert!((e.mu - mu_road).abs() < 0.01, "{mu_road}: {e:?}");
            assert_eq!(e.mu_used, e.mu);
        }
    }

    #[test]
    fn without_excitation_it_holds_the_assumed_mu_and_is_not_confident() {
        let p = VehicleParams::paper().unwrap();
        let mut f = FrictionEstimator::new(&p, FrictionConfig::default(), 0.6);
        // a gentle turn (slip angles of 0.1-0.2°): far below saturation, a_y the same on any road
        let s = turn(&p, 0.45, (0.0, 0.05, 0.01));
        let mut e = FrictionEstimate::default();
        for _ in 0..500 {
            e = f.step(&s, [0.0; 4], 0.6, 0.01);
        }
        assert!(!e.updated && !e.confident, "{e:?}");
        assert_eq!((e.mu, e.mu_used), (0.6, 0.6));
    }

    #[test]
    fn a_non_finite_reading_changes_nothing() {
        let p = VehicleParams::paper().unwrap();
        let mut f = FrictionEstimator::new(&p, FrictionConfig::default(), 0.6);
        let mut s = turn(&p, 0.45, (-1.2, 0.3, 0.08));
        s.ay_mps2 = f64::NAN;
        let e = f.step(&s, [0.0; 4], 0.6, 0.01);
        assert!(!e.updated && e.mu == 0.6, "{e:?}");
    }
}
