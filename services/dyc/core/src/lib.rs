//! Lower layer: LQR direct yaw moment control (eq. 19-29) and the longitudinal speed
//! controller. Output: [F_x, M_z] for the allocator.
//!
//! - [`lqr`]: the Riccati solver and the tracking law of eq. 26-28;
//! - yaw-rate reference φ̇_d of the 2-DOF model with M_z = 0 (steady state of eq. 20),
//!   limited to φ̇_max = 0.85 μ g / v_x (eq. 23-24); β_ref = 0. When the limit binds, the
//!   steering fed to the law is scaled to δ φ̇_ref/φ̇_d, the angle that would give φ̇_ref
//!   (eq. 25-27 with a consistent W), so the feed-forward never opposes the driver's turn;
//! - [`intervention`]: eq. 19 with hysteresis, minimum on-time and ramp;
//! - [`speed`]: PI speed control with anti-windup;
//! - [`fallback`]: path tracking by yaw moment alone when the steering fails, designed by
//!   [`dlqr`].
//!
//! Gain scheduling: the LQR gains are solved at start-up on a grid of v_x (every
//! `schedule_step_mps`) and interpolated linearly; a step then costs a table lookup instead
//! of a Riccati solve, is deterministic and allocates nothing. The test
//! `interpolated_gains_are_close_to_exact` bounds the interpolation error.

pub mod dlqr;
pub mod fallback;
pub mod intervention;
pub mod lqr;
pub mod speed;

use nalgebra::Matrix2;
use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate, check_positive, check_range};
use ddev_vehicle::params::LoadTransfer;
use ddev_vehicle::two_dof::TwoDof;
use ddev_vehicle::{GRAVITY_MPS2, SpeedProfile, State, VehicleParams};

pub use fallback::{FallbackConfig, PathErrors, SteeringFallback};
pub use intervention::{Intervention, InterventionConfig, InterventionState};
pub use lqr::{CareError, LqrGains};
pub use speed::{SpeedConfig, SpeedController};

/// `[lqr]`: weights of eq. 22 and the v_x grid of the schedule.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrConfig {
    /// Q = diag(q_beta, q_yaw_rate) of eq. 22.
    pub q_beta: f64,
    pub q_yaw_rate: f64,
    /// R of eq. 22 (M_z in N m).
    pub r_mz: f64,
    pub schedule_min_mps: f64,
    pub schedule_max_mps: f64,
    pub schedule_step_mps: f64,
}

/// `configs/controllers/dyc.toml`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DycConfig {
    /// Factor of φ̇_max = k μ g / v_x (eq. 23; paper 0.85).
    pub yaw_rate_limit_factor: f64,
    /// Below this speed the yaw-moment part is off (the 2-DOF model divides by v_x).
    pub min_speed_mps: f64,
    pub lqr: LqrConfig,
    pub intervention: InterventionConfig,
    pub speed: SpeedConfig,
    pub fallback: FallbackConfig,
}

impl Validate for DycConfig {
    fn validate(&self) -> Result<(), FieldError> {
        check_positive("yaw_rate_limit_factor", self.yaw_rate_limit_factor, 1.0)?;
        check_range("min_speed_mps", self.min_speed_mps, 0.5, 10.0)?;
        let l = &self.lqr;
        (|| {
            check_range("q_beta", l.q_beta, 0.0, 1e12)?;
            check_range("q_yaw_rate", l.q_yaw_rate, 0.0, 1e12)?;
            check_positive("r_mz", l.r_mz, 1e6)?;
            check_range("schedule_min_mps", l.schedule_min_mps, 0.5, 100.0)?;
            check_range(
                "schedule_max_mps",
                l.schedule_max_mps,
                l.schedule_min_mps + 0.1,
                100.0,
            )?;
            check_range("schedule_step_mps", l.schedule_step_mps, 0.01, 10.0)
        })()
        .map_err(|e| e.within("lqr"))?;
        self.intervention
            .validate()
            .map_err(|e| e.within("intervention"))?;
        self.speed.validate().map_err(|e| e.within("speed"))?;
        self.fallback.validate().map_err(|e| e.within("fallback"))
    }
}

/// Why a configuration cannot be built into a controller.
#[derive(Debug, Clone, thiserror::Error)]
pub enum BuildError {
    #[error("LQR design at vx = {vx_mps} m/s: {error}")]
    Lqr { vx_mps: f64, error: CareError },
}

/// Inputs of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DycInput {
    pub vx_mps: f64,
    pub yaw_rate_radps: f64,
    pub beta_rad: f64,
    pub beta_rate_radps: f64,
    /// Front road-wheel angle δ_f, rad.
    pub delta_rad: f64,
    /// Road friction coefficient known to the controller.
    pub mu: f64,
    /// Target speed from the scenario's profile, m/s.
    pub target_speed_mps: f64,
    /// Its rate of change (feed-forward), m/s².
    pub target_accel_mps2: f64,
    /// The accelerator is released (ISO 3888-2's coasting): no drive force unless the
    /// steering fallback slows the vehicle.
    pub coasting: bool,
    /// Whether the yaw-moment part may act (the `--dyc` switch; off: F_x only).
    pub yaw_control_enabled: bool,
    /// The state's lateral part (β, φ̇) is valid (the fallback needs it, `--dyc` or not).
    pub lateral_state_ok: bool,
    /// The steering ECU reported a fault or fell silent (the bridge's status).
    pub steering_failed: bool,
    /// The vehicle's errors from the path (the AMPC's projection of this tick).
    pub path: PathErrors,
}

impl DycInput {
    /// What the DYC reads of state `s` at tick period `period_s` (the one assembly `ddev sim`
    /// and the DYC node share): the speed target and its feed-forward from the scenario's
    /// profile; the yaw moment acts only when enabled (`--dyc`) and the state's lateral part
    /// is valid ([`ddev_vehicle::Validity::yaw_control_ok`]).
    pub fn from_state(s: &State, speed: &SpeedProfile, period_s: f64, dyc_enabled: bool) -> Self {
        let (target, accel) = speed.target_and_accel(s.distance_m, s.t_s, s.vx_mps, period_s);
        Self {
            vx_mps: s.vx_mps,
            yaw_rate_radps: s.yaw_rate_radps,
            beta_rad: s.beta_rad,
            beta_rate_radps: s.beta_rate_radps,
            delta_rad: s.delta_rad,
            mu: s.mu,
            target_speed_mps: target,
            target_accel_mps2: accel,
            coasting: speed.coasting(s.distance_m),
            yaw_control_enabled: dyc_enabled && s.validity.yaw_control_ok(),
            lateral_state_ok: s.validity.yaw_control_ok(),
            steering_failed: false,
            path: PathErrors::new(0.0, 0.0),
        }
    }

    /// With the steering's health and the path errors the fallback tracks.
    pub fn with_steering(mut self, steering_failed: bool, path: PathErrors) -> Self {
        self.steering_failed = steering_failed;
        self.path = path;
        self
    }
}

/// Outcome of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum DycStatus {
    Ok,
    /// v_x below `min_speed_mps`: M_z = 0, speed control still acts.
    LowSpeed,
    /// NaN/Inf or μ ≤ 0 in the input: F_x = M_z = 0, state reset.
    InvalidInput,
}

/// Output of one tick.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DycOutput {
    pub fx_n: f64,
    /// Applied yaw moment (LQR × ramp factor, limited), N m.
    pub mz_nm: f64,
    /// The LQR moment before the ramp, N m.
    pub mz_lqr_nm: f64,
    pub active: bool,
    pub ramp: f64,
    /// φ̇_ref of eq. 24, φ̇_d and φ̇_max of eq. 23, rad/s.
    pub yaw_rate_ref_radps: f64,
    pub yaw_rate_d_radps: f64,
    pub yaw_rate_max_radps: f64,
    pub yaw_rate_error_radps: f64,
    pub phase_plane: f64,
    /// The gains used at this v_x, and K_FF of eq. 28.
    pub gains: LqrGains,
    pub k_ff: f64,
    pub status: DycStatus,
    /// The steering-failure fallback is engaged ([`fallback`]).
    pub steering_fallback: bool,
}

impl DycOutput {
    /// No force, no moment, status Ok, with the gains of the current speed.
    fn idle(gains: LqrGains) -> Self {
        Self {
            fx_n: 0.0,
            mz_nm: 0.0,
            mz_lqr_nm: 0.0,
            active: false,
            ramp: 0.0,
            yaw_rate_ref_radps: 0.0,
            yaw_rate_d_radps: 0.0,
            yaw_rate_max_radps: 0.0,
            yaw_rate_error_radps: 0.0,
            phase_plane: 0.0,
            gains,
            k_ff: 0.0,
            status: DycStatus::Ok,
            steering_fallback: false,
        }
    }
}

/// The lower-layer controller.
#[derive(Debug, Clone)]
pub struct Dyc {
    cfg: DycConfig,
    params: VehicleParams,
    period_s: f64,
    /// Gains on the v_x grid.
    schedule: Vec<LqrGains>,
    intervention: Intervention,
    speed: SpeedController,
    fallback: SteeringFallback,
}

impl Dyc {
    /// Solve the gain schedule and build the controller for a control period `period_s`.
    pub fn new(params: &VehicleParams, cfg: DycConfig, period_s: f64) -> Result<Self, BuildError> {
        let l = &cfg.lqr;
        let q = Matrix2::new(l.q_beta, 0.0, 0.0, l.q_yaw_rate);
        let n =
            ((l.schedule_max_mps - l.schedule_min_mps) / l.schedule_step_mps).ceil() as usize + 1;
        let mut schedule = Vec::with_capacity(n);
        for i in 0..n {
            let vx = (l.schedule_min_mps + i as f64 * l.schedule_step_mps).min(l.schedule_max_mps);
            let m = TwoDof::linear(params, vx);
            let (g, _) = LqrGains::design(&m.a, &m.b, &m.e, &q, l.r_mz)
                .map_err(|error| BuildError::Lqr { vx_mps: vx, error })?;
            schedule.push(g);
        }
        Ok(Self {
            cfg,
            params: params.clone(),
            period_s,
            schedule,
            intervention: Intervention::new(cfg.intervention).following_mu(
                LoadTransfer::new(params).static_loads_n()[2],
                params.tire.cornering_stiffness_rear_n_per_rad,
            ),
            speed: SpeedController::new(cfg.speed, params.chassis.mass_kg),
            fallback: SteeringFallback::new(params, cfg.fallback, &cfg.lqr, period_s)?,
        })
    }

    /// Gains at `vx`, interpolated on the schedule (clamped at its ends).
    pub fn gains_at(&self, vx: f64) -> LqrGains {
        let l = &self.cfg.lqr;
        let u = ((vx - l.schedule_min_mps) / l.schedule_step_mps)
            .clamp(0.0, (self.schedule.len() - 1) as f64);
        let i = (u.floor() as usize).min(self.schedule.len().saturating_sub(2));
        let j = (i + 1).min(self.schedule.len() - 1);
        self.schedule[i].lerp(&self.schedule[j], u - i as f64)
    }

    /// φ̇_d/δ_f: steady-state yaw-rate gain of the 2-DOF model with M_z = 0.
    pub fn yaw_rate_gain(&self, vx: f64) -> f64 {
        let k = self.params.stability_factor();
        vx / (self.params.wheelbase_m() * (1.0 + k * vx * vx))
    }

    /// Driving resistance at v_x (drag + rolling), N: the speed controller's feed-forward.
    fn resistance_n(&self, vx: f64) -> f64 {
        let r = &self.params.resistance;
        0.5 * r.air_density_kg_m3 * r.drag_area_m2 * vx * vx.abs()
            + r.rolling_resistance_coeff * self.params.chassis.mass_kg * GRAVITY_MPS2 * vx.signum()
    }

    /// One control tick.
    pub fn step(&mut self, inp: &DycInput) -> DycOutput {
        self.step_on(inp, true)
    }

    /// One tick on a state estimate: without a valid v_x (`speed_ok` false) the input is
    /// treated as invalid (F_x = M_z = 0, state reset); the yaw moment additionally needs
    /// the lateral state, which the caller folds into `yaw_control_enabled`.
    pub fn step_on(&mut self, inp: &DycInput, speed_ok: bool) -> DycOutput {
        let engaged = self.fallback.switch(inp.steering_failed, inp.vx_mps);
        let (target, accel) = self
            .fallback
            .speed_target(inp.target_speed_mps, inp.target_accel_mps2);
        let inp = &DycInput {
            target_speed_mps: target,
            target_accel_mps2: accel,
            ..*inp
        };
        let mut out = self.normal_step(inp, speed_ok);
        out.steering_fallback = engaged;
        let factor = self.fallback.factor();
        if factor > 0.0 && out.status == DycStatus::Ok && inp.lateral_state_ok {
            let f = inp.path;
            if f.lateral_error_m.is_finite() && f.course_error_rad.is_finite() {
                // what the motors can still give beside the braking: the vehicle must slow
                let cap = self
                    .moment_cap_nm(inp.mu)
                    .min(self.moment_beside_nm(out.fx_n));
                let mz =
                    self.fallback
                        .moment(inp.vx_mps, inp.beta_rad, inp.yaw_rate_radps, &f, cap);
                out.mz_nm += factor * (mz - out.mz_nm);
            }
        }
        out
    }

    /// The friction's cap on a yaw moment from the wheels' force difference, μ m g d/2.
    fn moment_cap_nm(&self, mu: f64) -> f64 {
        let c = &self.params.chassis;
        mu * c.mass_kg * GRAVITY_MPS2 * c.track_width_m / 2.0
    }

    /// The four motors' largest longitudinal force, 4 T_max/r_w, N.
    fn motor_force_max_n(&self) -> f64 {
        let p = &self.params;
        4.0 * p.motor.peak_torque_nm / p.tire.wheel_radius_m
    }

    /// The largest yaw moment the four motors give beside a longitudinal force `fx_n`: each
    /// wheel's force is within ±T_max/r_w, so (d/2)(4 T_max/r_w − |F_x|).
    fn moment_beside_nm(&self, fx_n: f64) -> f64 {
        self.params.chassis.track_width_m / 2.0 * (self.motor_force_max_n() - fx_n.abs()).max(0.0)
    }

    /// The DYC of the paper and the speed loop.
    fn normal_step(&mut self, inp: &DycInput, speed_ok: bool) -> DycOutput {
        let fields = [
            inp.vx_mps,
            inp.yaw_rate_radps,
            inp.beta_rad,
            inp.beta_rate_radps,
            inp.delta_rad,
            inp.mu,
            inp.target_speed_mps,
        ];
        let mut out = DycOutput::idle(self.gains_at(inp.vx_mps.abs().min(1e3)));
        if fields.iter().any(|v| !v.is_finite()) || inp.mu <= 0.0 || !speed_ok {
            self.intervention.reset();
            self.speed.reset();
            out.status = DycStatus::InvalidInput;
            return out;
        }
        out.fx_n = self.speed_force(inp);
        if inp.vx_mps <= self.cfg.min_speed_mps {
            self.intervention.reset();
            out.status = DycStatus::LowSpeed;
            return out;
        }
        let gain = self.yaw_rate_gain(inp.vx_mps);
        self.intervention.set_road(inp.mu);
        self.yaw_reference(inp, gain, &mut out);
        if !inp.yaw_control_enabled {
            self.intervention.reset();
            return out;
        }
        self.yaw_moment(inp, &mut out);
        out
    }

    /// The speed loop's longitudinal force: resistance and target acceleration fed forward,
    /// limited by the motors and by friction.
    fn speed_force(&mut self, inp: &DycInput) -> f64 {
        if inp.coasting && !self.fallback.engaged() {
            self.speed.reset();
            return 0.0;
        }
        let p = &self.params;
        let fx_max = self
            .motor_force_max_n()
            .min(inp.mu * p.chassis.mass_kg * GRAVITY_MPS2);
        let feed_forward =
            self.resistance_n(inp.vx_mps) + p.chassis.mass_kg * inp.target_accel_mps2;
        self.speed.update(
            inp.target_speed_mps,
            inp.vx_mps,
            feed_forward,
            fx_max,
            self.period_s,
        )
    }

    /// The desired yaw rate φ̇_d = G δ (steady state of eq. 20), its friction limit φ̇_max
    /// (eq. 23) and the limited reference φ̇_ref (eq. 24); the yaw-rate error, the phase-plane index and the feed-forward gain.
    fn yaw_reference(&self, inp: &DycInput, gain: f64, out: &mut DycOutput) {
        let vx = inp.vx_mps;
        let r_d = gain * inp.delta_rad;
        let r_max = self.cfg.yaw_rate_limit_factor * inp.mu * GRAVITY_MPS2 / vx;
        out.yaw_rate_ref_radps = r_d.clamp(-r_max, r_max);
        out.yaw_rate_d_radps = r_d;
        out.yaw_rate_max_radps = r_max;
        out.yaw_rate_error_radps = inp.yaw_rate_radps - r_d;
        out.phase_plane = self
            .intervention
            .phase_plane(inp.beta_rad, inp.beta_rate_radps);
        out.k_ff = out.gains.k_ff(gain);
    }

    /// The LQR tracking moment (eq. 26-28), capped by friction, ramped in and out by the
    /// intervention rule (eq. 19).
    fn yaw_moment(&mut self, inp: &DycInput, out: &mut DycOutput) {
        let (r_d, r_max, r_ref) = (
            out.yaw_rate_d_radps,
            out.yaw_rate_max_radps,
            out.yaw_rate_ref_radps,
        );
        let state = self.intervention.update(
            inp.yaw_rate_radps - r_d,
            (inp.beta_rad, inp.beta_rate_radps),
            inp.mu,
            self.period_s,
        );
        let mz_cap = self.moment_cap_nm(inp.mu);
        // The steering the limited reference allows: when |φ̇_d| > φ̇_max the linear model's
        // E δ would promise yaw the tires cannot give, and its feed-forward would fight the
        // steering; with δ_eff = δ φ̇_ref/φ̇_d, X_d = A_d δ_eff and W = δ_eff stay consistent.
        let delta_eff = if r_d.abs() > r_max {
            inp.delta_rad * r_max / r_d.abs()
        } else {
            inp.delta_rad
        };
        let mz_lqr = out
            .gains
            .moment([inp.beta_rad, inp.yaw_rate_radps], [0.0, r_ref], delta_eff)
            .clamp(-mz_cap, mz_cap);
        out.mz_lqr_nm = mz_lqr;
        out.mz_nm = state.factor * mz_lqr;
        out.active = state.active;
        out.ramp = state.factor;
    }
}
