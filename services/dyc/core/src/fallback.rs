//! Steering-failure fallback: when the steering ECU reports a fault or falls
//! silent, the path is tracked by yaw moment alone — the four wheels' torque difference
//! ("differential drive assisted steering") — and the vehicle is slowed to a safe speed.
//!
//! Design: a discrete LQR (why not an MPC over M_z: the fallback must work when everything
//! else is in doubt, so it is a fixed gain schedule solved at start-up, a few multiply-adds a
//! tick, no solver that can fail). Its model is the 2-DOF (β, φ̇) model of eq. 20-21 with
//! M_z as the input, extended by the path errors:
//!
//!   x = [e_y, e_ψ, β, φ̇],  ė_y = v_x (e_ψ + β),  ė_ψ = φ̇ (path curvature as a
//!   disturbance),  [β̇, φ̈] = A [β, φ̇] + B M_z (+ E δ_f, the held wheel's angle as a
//!   disturbance),
//!
//! with e_y the lateral offset (left of the path positive) and e_ψ = ψ − ψ_path. An
//! integrator on e_y was tried and left out: on the 62 and 72 km/h double lane changes every
//! weight on it raised the overshoot and the sideslip (the held wheel's offset is small next
//! to what the lane change asks). The front
//! axle's cornering stiffness in A is scaled by `design_front_stiffness_fraction` (1: the
//! wheels held, as a jammed or silent actuator holds them; 0: free-castoring wheels that make
//! no lateral force). The gains are solved on the v_x grid of `[lqr]` every
//! `schedule_step_mps` and interpolated, as the DYC's own.
//!
//! The switch: engaged on the tick the DYC first sees the failure (the bridge's status of
//! tick k − 1, as the allocator sees the wheels); released only after the steering has been
//! healthy for `release_s`. The hand-over ramps the applied moment between the DYC's and the
//! fallback's over `handover_s`, both ways. While engaged, the speed target ramps down at
//! `decel_mps2` to `safe_speed_mps` (never above the scenario's profile).

use nalgebra::{DMatrix, DVector};
use serde::Deserialize;

use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::{FieldError, Validate, check_positive, check_range};
use ddev_vehicle::two_dof::TwoDof;

use crate::dlqr::{dlqr, zero_order_hold};
use crate::{BuildError, LqrConfig};

/// Number of states of the fallback's design model.
pub const STATES: usize = 4;

/// `[fallback]` of `configs/controllers/dyc.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FallbackConfig {
    /// Whether the fallback may engage at all.
    pub enabled: bool,
    /// Q = diag(q_lateral, q_heading, q_beta, q_yaw_rate), R = r_mz.
    pub q_lateral: f64,
    pub q_heading: f64,
    pub q_beta: f64,
    pub q_yaw_rate: f64,
    pub r_mz: f64,
    /// Front cornering stiffness of the design model, as a fraction of the vehicle's.
    pub design_front_stiffness_fraction: f64,
    /// Cap on the fallback's moment, N m (the friction cap μ m g d/2 applies too).
    pub mz_max_nm: f64,
    /// Ramp between the DYC's moment and the fallback's, s.
    pub handover_s: f64,
    /// Healthy steering for this long before handing back, s.
    pub release_s: f64,
    /// The speed the vehicle is brought to, m/s, at this deceleration, m/s².
    pub safe_speed_mps: f64,
    pub decel_mps2: f64,
    /// Grid step of the gain schedule over v_x, m/s.
    pub schedule_step_mps: f64,
}

impl Validate for FallbackConfig {
    fn validate(&self) -> Result<(), FieldError> {
        check_range("q_lateral", self.q_lateral, 0.0, 1e12)?;
        check_range("q_heading", self.q_heading, 0.0, 1e12)?;
        check_range("q_beta", self.q_beta, 0.0, 1e12)?;
        check_range("q_yaw_rate", self.q_yaw_rate, 0.0, 1e12)?;
        check_positive("r_mz", self.r_mz, 1e6)?;
        check_range(
            "design_front_stiffness_fraction",
            self.design_front_stiffness_fraction,
            0.0,
            1.0,
        )?;
        check_positive("mz_max_nm", self.mz_max_nm, 1e5)?;
        check_range("handover_s", self.handover_s, 0.0, 10.0)?;
        check_range("release_s", self.release_s, 0.0, 60.0)?;
        check_range("safe_speed_mps", self.safe_speed_mps, 0.0, 50.0)?;
        check_positive("decel_mps2", self.decel_mps2, 10.0)?;
        check_range("schedule_step_mps", self.schedule_step_mps, 0.1, 10.0)
    }
}

/// What the fallback reads of one tick besides the DYC's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathErrors {
    /// The vehicle's offset from the path, m (left positive).
    pub lateral_error_m: f64,
    /// The course error ψ + β − ψ_path, rad (what the AMPC reports).
    pub course_error_rad: f64,
}

impl PathErrors {
    pub fn new(lateral_error_m: f64, course_error_rad: f64) -> Self {
        Self {
            lateral_error_m,
            course_error_rad,
        }
    }
}

/// The fallback: its gain schedule, switch, hand-over ramp and speed ramp.
#[derive(Debug, Clone)]
pub struct SteeringFallback {
    cfg: FallbackConfig,
    period_s: f64,
    schedule_min_mps: f64,
    /// K on the v_x grid.
    gains: Vec<[f64; STATES]>,
    engaged: bool,
    healthy_ticks: u32,
    release_ticks: u32,
    /// 0 = the DYC's moment, 1 = the fallback's.
    factor: f64,
    /// The ramped speed target while engaged, m/s.
    ramp_mps: Option<f64>,
}

impl SteeringFallback {
    /// Solve the gain schedule on the `[lqr]` grid's span.
    pub fn new(
        params: &VehicleParams,
        cfg: FallbackConfig,
        lqr: &LqrConfig,
        period_s: f64,
    ) -> Result<Self, BuildError> {
        let span = lqr.schedule_max_mps - lqr.schedule_min_mps;
        let n = (span / cfg.schedule_step_mps).ceil() as usize + 1;
        let q = DMatrix::from_diagonal(&DVector::from_column_slice(&[
            cfg.q_lateral,
            cfg.q_heading,
            cfg.q_beta,
            cfg.q_yaw_rate,
        ]));
        let mut gains = Vec::with_capacity(n);
        for i in 0..n {
            let vx =
                (lqr.schedule_min_mps + i as f64 * cfg.schedule_step_mps).min(lqr.schedule_max_mps);
            let (a, b) = design_model(params, &cfg, vx);
            let (phi, gamma) = zero_order_hold(&a, &b, period_s);
            let (_, k) = dlqr(&phi, &gamma, &q, cfg.r_mz)
                .map_err(|error| BuildError::Lqr { vx_mps: vx, error })?;
            let mut row = [0.0; STATES];
            row.copy_from_slice(k.as_slice());
            gains.push(row);
        }
        Ok(Self {
            cfg,
            period_s,
            schedule_min_mps: lqr.schedule_min_mps,
            gains,
            engaged: false,
            healthy_ticks: 0,
            release_ticks: (cfg.release_s / period_s).round() as u32,
            factor: 0.0,
            ramp_mps: None,
        })
    }

    /// K at `vx`, interpolated on the schedule (clamped at its ends).
    pub fn gains_at(&self, vx: f64) -> [f64; STATES] {
        let last = self.gains.len() - 1;
        let u = ((vx - self.schedule_min_mps) / self.cfg.schedule_step_mps).clamp(0.0, last as f64);
        let i = (u.floor() as usize).min(last.saturating_sub(1));
        let j = (i + 1).min(last);
        let w = u - i as f64;
        let (gi, gj) = (&self.gains[i], &self.gains[j]);
        std::array::from_fn(|s| gi[s] + (gj[s] - gi[s]) * w)
    }

    /// Whether the fallback is engaged (the steering failed and has not been healthy for
    /// `release_s` since).
    pub fn engaged(&self) -> bool {
        self.engaged
    }

    /// The hand-over factor: 0 = the DYC's moment, 1 = the fallback's.
    pub fn factor(&self) -> f64 {
        self.factor
    }

    /// This tick's switch: engage on a failed steering, release after `release_s` healthy;
    /// move the hand-over ramp. `vx` starts the speed ramp on engagement.
    pub fn switch(&mut self, steering_failed: bool, vx: f64) -> bool {
        if !self.cfg.enabled {
            return false;
        }
        if steering_failed {
            self.healthy_ticks = 0;
            if !self.engaged {
                self.engaged = true;
                self.ramp_mps = Some(vx.max(self.cfg.safe_speed_mps));
            }
        } else if self.engaged {
            self.healthy_ticks = self.healthy_ticks.saturating_add(1);
            if self.healthy_ticks >= self.release_ticks {
                self.engaged = false;
                self.ramp_mps = None;
            }
        }
        let step = if self.cfg.handover_s > 0.0 {
            self.period_s / self.cfg.handover_s
        } else {
            1.0
        };
        let goal = if self.engaged { 1.0 } else { 0.0 };
        self.factor = if self.factor < goal {
            (self.factor + step).min(goal)
        } else {
            (self.factor - step).max(goal)
        };
        self.engaged
    }

    /// The speed target while engaged: the ramp toward `safe_speed_mps`, never above the
    /// profile's; with its feed-forward acceleration. Unchanged when not engaged.
    pub fn speed_target(&mut self, target_mps: f64, accel_mps2: f64) -> (f64, f64) {
        let Some(ramp) = self.ramp_mps.as_mut() else {
            return (target_mps, accel_mps2);
        };
        let safe = self.cfg.safe_speed_mps;
        let slowing = *ramp > safe;
        *ramp = (*ramp - self.cfg.decel_mps2 * self.period_s).max(safe);
        if *ramp < target_mps {
            (*ramp, if slowing { -self.cfg.decel_mps2 } else { 0.0 })
        } else {
            (target_mps, accel_mps2)
        }
    }

    /// The fallback's moment this tick, −K x, within ±`cap_nm` and ±`mz_max_nm`.
    pub fn moment(&self, vx: f64, beta: f64, yaw_rate: f64, e: &PathErrors, cap_nm: f64) -> f64 {
        let k = self.gains_at(vx);
        let x = [e.lateral_error_m, e.course_error_rad - beta, beta, yaw_rate];
        let cap = cap_nm.min(self.cfg.mz_max_nm);
        (-(0..STATES).map(|i| k[i] * x[i]).sum::<f64>()).clamp(-cap, cap)
    }
}

/// The design model (A, B) at `vx`: x = [e_y, e_ψ, β, φ̇], u = M_z.
fn design_model(p: &VehicleParams, cfg: &FallbackConfig, vx: f64) -> (DMatrix<f64>, DVector<f64>) {
    let cf = p.tire.cornering_stiffness_front_n_per_rad * cfg.design_front_stiffness_fraction;
    let m = TwoDof::new(p, vx, cf, p.tire.cornering_stiffness_rear_n_per_rad);
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(STATES, STATES, &[
        0.0, vx,  vx,          0.0,
        0.0, 0.0, 0.0,         1.0,
        0.0, 0.0, m.a[(0, 0)], m.a[(0, 1)],
        0.0, 0.0, m.a[(1, 0)], m.a[(1, 1)],
    ]);
    let b = DVector::from_column_slice(&[0.0, 0.0, m.b[0], m.b[1]]);
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DycConfig;
    use ddev_vehicle::config::Load;

    fn cfg() -> DycConfig {
        DycConfig::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../configs/controllers/dyc.toml"
        )))
        .unwrap()
    }

    fn fallback(cfg: &DycConfig) -> SteeringFallback {
        SteeringFallback::new(
            &VehicleParams::paper().unwrap(),
            cfg.fallback,
            &cfg.lqr,
            0.01,
        )
        .unwrap()
    }

    /// Spectral radius of the sampled design model (front stiffness `fraction`) under −K.
    fn closed_loop_radius(f: &SteeringFallback, cfg: &DycConfig, vx: f64, fraction: f64) -> f64 {
        let p = VehicleParams::paper().unwrap();
        let plant = FallbackConfig {
            design_front_stiffness_fraction: fraction,
            ..cfg.fallback
        };
        let (a, b) = design_model(&p, &plant, vx);
        let (phi, gamma) = zero_order_hold(&a, &b, 0.01);
        let k = DVector::from_column_slice(&f.gains_at(vx));
        let closed = phi - gamma * k.transpose();
        closed
            .complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max)
    }

    /// The schedule stabilises its design model (wheels held) at every speed between its grid
    /// points too, and the free-castoring model (no front force) as well: one gain set
    /// for the failures the ECU cannot tell apart.
    #[test]
    fn the_gains_stabilise_held_and_free_front_wheels_at_every_speed() {
        let c = cfg();
        let f = fallback(&c);
        let mut vx = 3.0;
        while vx <= c.lqr.schedule_max_mps {
            for fraction in [1.0, 0.0] {
                let rho = closed_loop_radius(&f, &c, vx, fraction);
                assert!(
                    rho < 1.0,
                    "vx {vx} m/s, front fraction {fraction}: radius {rho}"
                );
            }
            vx += 0.37;
        }
    }

    #[test]
    fn the_switch_engages_at_once_ramps_and_releases_only_after_the_release_time() {
        let c = cfg();
        let mut f = fallback(&c);
        let handover_ticks = (c.fallback.handover_s / 0.01).round() as usize;
        let release_ticks = (c.fallback.release_s / 0.01).round() as usize;
        assert!(!f.switch(false, 17.0));
        assert_eq!(f.factor(), 0.0);
        assert!(f.switch(true, 17.0), "engaged on the first failed tick");
        for _ in 1..handover_ticks {
            f.switch(true, 17.0);
            assert!(f.factor() < 1.0);
        }
        f.switch(true, 17.0);
        assert!((f.factor() - 1.0).abs() < 1e-9, "{}", f.factor());
        // healthy for less than the release time, then a failure again: still engaged
        for _ in 0..release_ticks - 1 {
            assert!(f.switch(false, 17.0));
        }
        assert!(f.switch(true, 17.0));
        for _ in 0..release_ticks - 1 {
            assert!(f.switch(false, 17.0));
        }
        assert!(!f.switch(false, 17.0), "released after release_s healthy");
        assert!(f.factor() < 1.0 && f.factor() > 0.0, "ramps back out");
    }

    #[test]
    fn the_speed_target_ramps_down_to_the_safe_speed_and_never_above_the_profile() {
        let c = cfg();
        let mut f = fallback(&c);
        assert_eq!(f.speed_target(17.0, 0.3), (17.0, 0.3), "not engaged");
        f.switch(true, 17.0);
        let (t1, a1) = f.speed_target(17.0, 0.0);
        assert!((t1 - (17.0 - c.fallback.decel_mps2 * 0.01)).abs() < 1e-12);
        assert_eq!(a1, -c.fallback.decel_mps2);
        let mut t = t1;
        for _ in 0..1000 {
            t = f.speed_target(17.0, 0.0).0;
        }
        assert_eq!(t, c.fallback.safe_speed_mps);
        assert_eq!(
            f.speed_target(5.0, -1.0),
            (5.0, -1.0),
            "a slower profile wins"
        );
    }

    #[test]
    fn a_disabled_fallback_never_engages() {
        let mut c = cfg();
        c.fallback.enabled = false;
        let mut f = fallback(&c);
        for _ in 0..10 {
            assert!(!f.switch(true, 17.0));
        }
        assert_eq!(f.factor(), 0.0);
    }
}
