//! When DYC acts: the rule of eq. 19 with hysteresis, a minimum on-time and a ramp.
//!
//! The vehicle is judged stable while |φ̇ − φ̇_d| ≤ e_on and |B₁β̇ + B₂β| ≤ 1 (eq. 19);
//! otherwise DYC engages. It releases only when both values are below `release_fraction` of
//! their thresholds and it has been on for `min_on_time_s`. The applied yaw moment is the LQR
//! moment times a factor that ramps between 0 and 1 over `ramp_time_s`, so M_z never steps.
//!
//! B₁ and B₂ depend on the road (the paper, after eq. 19): the region meets the β axis at the
//! rear tires' full-sliding angle β_lim = atan(3 μ F_z,r / C_r) (eq. 3). Given for the road of
//! `design_mu`, they follow the μ the DYC is told: both scale by β_lim(design_mu)/β_lim(μ)
//! (the region shrinks with the grip: the friction-aware DYC).

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate, check_positive, check_range};

/// `[intervention]` of `configs/controllers/dyc.toml`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, Deserialize)]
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
    /// The road μ B₁, B₂ are given for; on another road they follow its μ. Absent: fixed.
    #[serde(default)]
    pub design_mu: Option<f64>,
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
        check_range("ramp_time_s", self.ramp_time_s, 0.0, 10.0)?;
        if let Some(mu) = self.design_mu {
            check_range("design_mu", mu, 0.05, 1.5)?;
        }
        Ok(())
    }
}

/// The intervention state machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intervention {
    cfg: InterventionConfig,
    /// 3 F_z,r / C_r of the rear wheel (β_lim = atan of it times μ), when B₁, B₂ follow μ.
    rear_slide_per_mu: Option<f64>,
    /// The road of the last [`Intervention::set_road`] and B₁, B₂'s factor on it (kept: μ
    /// changes seldom, the two arc tangents are half the step's cost).
    road: (f64, f64),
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
            rear_slide_per_mu: None,
            road: (f64::NAN, 1.0),
            active: false,
            on_time_s: 0.0,
            factor: 0.0,
        }
    }

    /// B₁, B₂ following μ (with `design_mu` set): the rear wheel's static load and cornering
    /// stiffness, N and N/rad.
    pub fn following_mu(mut self, rear_load_n: f64, rear_cornering_n_per_rad: f64) -> Self {
        let k = 3.0 * rear_load_n / rear_cornering_n_per_rad.abs();
        self.rear_slide_per_mu =
            (self.cfg.design_mu.is_some() && k.is_finite() && k > 0.0).then_some(k);
        self
    }

    /// The factor B₁, B₂ take on a road of `mu`: β_lim(design_mu)/β_lim(μ) (1 when fixed).
    pub fn boundary_scale(&self, mu: f64) -> f64 {
        match (self.cfg.design_mu, self.rear_slide_per_mu) {
            (Some(design), Some(k)) if mu.is_finite() && mu > 0.0 => {
                (k * design).atan() / (k * mu).atan()
            }
            _ => 1.0,
        }
    }

    /// The road from now on: B₁, B₂ of [`Intervention::phase_plane`] at its μ.
    pub fn set_road(&mut self, mu: f64) {
        if mu.to_bits() != self.road.0.to_bits() {
            self.road = (mu, self.boundary_scale(mu));
        }
    }

    /// |B₁β̇ + B₂β| of eq. 19 on the road of the last [`Intervention::set_road`].
    pub fn phase_plane(&self, beta: f64, beta_rate: f64) -> f64 {
        self.road.1 * (self.cfg.b1_s * beta_rate + self.cfg.b2_per_rad * beta).abs()
    }

    /// Advance by `dt` with the current yaw-rate error and sideslip state on a road of `mu`.
    pub fn update(
        &mut self,
        yaw_rate_error: f64,
        (beta, beta_rate): (f64, f64),
        mu: f64,
        dt: f64,
    ) -> InterventionState {
        self.set_road(mu);
        let phase = self.phase_plane(beta, beta_rate);
        let c = &self.cfg;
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
        *self = Self {
            rear_slide_per_mu: self.rear_slide_per_mu,
            road: self.road,
            ..Self::new(self.cfg)
        };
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
            design_mu: None,
        }
    }
    const DT: f64 = 0.01;

    #[test]
    fn engages_just_above_the_yaw_rate_threshold_and_not_at_it() {
        let mut i = Intervention::new(cfg());
        assert!(
            !i.update(0.035, (0.0, 0.0), 0.6, DT).active,
            "|e| = threshold is stable (eq. 19: ≤)"
        );
        assert!(!i.update(-0.0349, (0.0, 0.0), 0.6, DT).active);
        assert!(i.update(-0.0351, (0.0, 0.0), 0.6, DT).active);
    }

    #[test]
    fn engages_outside_the_phase_plane_region() {
        let mut i = Intervention::new(cfg());
        // B1 β̇ + B2 β = 0.3 + 0.69 = 0.99 → inside
        assert!(!i.update(0.0, (0.069, 0.3), 0.6, DT).active);
        // 0.3 + 0.71 = 1.01 → outside
        let s = i.update(0.0, (0.071, 0.3), 0.6, DT);
        assert!(s.active && (s.phase_plane - 1.01).abs() < 1e-12);
    }

    #[test]
    fn hysteresis_and_minimum_on_time_hold_it_on() {
        let mut i = Intervention::new(cfg());
        assert!(i.update(0.05, (0.0, 0.0), 0.6, DT).active);
        // back below the threshold but above the release level: stays on however long
        for _ in 0..100 {
            assert!(i.update(0.030, (0.0, 0.0), 0.6, DT).active);
        }
        // calm, and on for > 0.3 s: releases
        assert!(!i.update(0.020, (0.0, 0.0), 0.6, DT).active);
        // a short spike: on for at least 0.3 s even when calm at once
        assert!(i.update(0.05, (0.0, 0.0), 0.6, DT).active);
        let mut ticks = 0;
        while i.update(0.0, (0.0, 0.0), 0.6, DT).active {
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
            let s = i.update(0.1, (0.0, 0.0), 0.6, DT);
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
        assert_eq!(i.update(0.0, (0.0, 0.0), 0.6, DT).factor, 0.0);
    }

    #[test]
    #[allow(clippy::unwrap_used)]
    fn the_boundary_follows_the_road_from_its_design_mu() {
        let p = ddev_vehicle::VehicleParams::paper().unwrap();
        let rear = ddev_vehicle::params::LoadTransfer::new(&p).static_loads_n()[2];
        let cr = p.tire.cornering_stiffness_rear_n_per_rad;
        let c = InterventionConfig {
            design_mu: Some(0.6),
            ..cfg()
        };
        let i = Intervention::new(c).following_mu(rear, cr);
        // configs/controllers/dyc.toml derives B2 = 8.95 1/rad from β_lim = 0.1117 rad at 0.6
        let k = 3.0 * rear / cr.abs();
        assert!(
            ((k * 0.6).atan() - 0.1117).abs() < 5e-4,
            "{}",
            (k * 0.6).atan()
        );
        assert_eq!(i.boundary_scale(0.6), 1.0);
        // a slipperier road: a smaller region (larger B), about in proportion to μ
        let s = i.boundary_scale(0.3);
        assert!(s > 1.9 && s < 2.0, "{s}");
        assert!(i.boundary_scale(0.9) < 0.7);
        // a β inside the region on 0.6 is outside on 0.3
        let beta = 0.7 / c.b2_per_rad;
        let mut i = i;
        i.set_road(0.6);
        let on_06 = i.phase_plane(beta, 0.0);
        i.set_road(0.3);
        assert!(on_06 < 1.0 && i.phase_plane(beta, 0.0) > 1.0);
        // fixed without design_mu, and for a μ that is not a number
        assert_eq!(
            Intervention::new(cfg())
                .following_mu(rear, cr)
                .boundary_scale(0.3),
            1.0
        );
        assert_eq!(i.boundary_scale(f64::NAN), 1.0);
    }
}
