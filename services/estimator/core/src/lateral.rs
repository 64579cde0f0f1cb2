//! The velocity filter: an extended Kalman filter on z = [v_x, v_y, r, b_ay].
//!
//! Prediction integrates the IMU kinematically (v̇_x = a_x + r v_y, v̇_y = a_y − b_ay − r v_x)
//! and the yaw rate with the model's yaw acceleration (eq. 7 with the brush tire). The
//! updates are the gyro (r), the model's lateral acceleration as a pseudo-measurement of
//! a_y (which ties v_y, so β, to the tire forces and lets b_ay be estimated), and the four
//! wheel speeds, each corrected for the slip its drive torque causes and weighted down by it.
//! Without an IMU reading the model alone predicts, with more process noise.

use nalgebra::{SMatrix, SVector};

use crate::config::EstimatorConfig;
use crate::model::{ModelInput, VehicleModel};

pub type V4 = SVector<f64, 4>;
pub type M4 = SMatrix<f64, 4, 4>;
type Row4 = SMatrix<f64, 1, 4>;

pub const VX: usize = 0;
pub const VY: usize = 1;
pub const R: usize = 2;
pub const BIAS: usize = 3;

/// Finite-difference step of the model Jacobians, m/s or rad/s.
const FD_STEP: f64 = 1e-4;

#[derive(Debug, Clone, Copy)]
pub struct LateralFilter {
    pub z: V4,
    pub p: M4,
    model: VehicleModel,
    cfg: EstimatorConfig,
    dt: f64,
}

/// Outcome of one scalar update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Update {
    Accepted,
    /// Innovation beyond the gate: the reading jumped.
    Gated,
}

impl LateralFilter {
    pub fn new(model: VehicleModel, cfg: EstimatorConfig, dt: f64) -> Self {
        Self {
            z: V4::zeros(),
            p: M4::identity(),
            model,
            cfg,
            dt,
        }
    }

    /// Start at v_x, r with v_y = 0 and no bias known.
    pub fn start(&mut self, vx: f64, r: f64) {
        self.z = V4::new(vx, 0.0, r, 0.0);
        self.p = M4::from_diagonal(&V4::new(
            0.3_f64.powi(2),
            0.3_f64.powi(2),
            0.02_f64.powi(2),
            0.1_f64.powi(2),
        ));
    }

    /// Restart v_x alone (the wheels disagreed with the filter for too long).
    pub fn restart_speed(&mut self, vx: f64) {
        self.z[VX] = vx;
        for j in 0..4 {
            self.p[(VX, j)] = 0.0;
            self.p[(j, VX)] = 0.0;
        }
        self.p[(VX, VX)] = 0.3_f64.powi(2);
    }

    /// The model's [a_x, a_y, ṙ] at z and its Jacobian rows with respect to (v_x, v_y, r).
    fn forces_with_jacobian(&self, u: &ModelInput) -> ([f64; 3], [[f64; 3]; 3]) {
        let m = &self.model;
        let (vx, vy, r) = (self.z[VX], self.z[VY], self.z[R]);
        let f0 = m.forces(vx, vy, r, u);
        let base = [f0.ax_mps2, f0.ay_mps2, f0.yaw_accel_radps2];
        let mut jac = [[0.0; 3]; 3];
        for (k, (dvx, dvy, dr)) in [
            (FD_STEP, 0.0, 0.0),
            (0.0, FD_STEP, 0.0),
            (0.0, 0.0, FD_STEP),
        ]
        .into_iter()
        .enumerate()
        {
            let f = m.forces(vx + dvx, vy + dvy, r + dr, u);
            let d = [f.ax_mps2, f.ay_mps2, f.yaw_accel_radps2];
            for (row, (di, bi)) in jac.iter_mut().zip(d.iter().zip(base)) {
                row[k] = (di - bi) / FD_STEP;
            }
        }
        (base, jac)
    }

    /// Would the IMU's (a_y, r) be accepted? Checked before the reading drives the
    /// prediction, so that a jump in it never reaches v_y.
    pub fn imu_plausible(&self, ay: f64, r_meas: f64, u: &ModelInput) -> bool {
        let (f, jac) = self.forces_with_jacobian(u);
        let h = Row4::new(jac[1][0], jac[1][1], jac[1][2], 1.0);
        let g2 = self.cfg.gate.sigma.powi(2);
        let nu_ay = ay - f[1] - self.z[BIAS];
        let s_ay = (h * self.p * h.transpose())[0] + self.ay_variance() * 4.0;
        let nu_r = r_meas - self.z[R];
        let q_r = (self.cfg.process.yaw_accel_radps2 * self.cfg.process.model_only_factor).powi(2)
            * self.dt;
        let s_r = self.p[(R, R)] + self.cfg.noise.gyro_radps.powi(2) + q_r;
        nu_ay * nu_ay <= g2 * s_ay && nu_r * nu_r <= g2 * s_r
    }

    fn ay_variance(&self) -> f64 {
        self.cfg.noise.accel_mps2.powi(2) + self.cfg.process.model_ay_mps2.powi(2)
    }

    /// Propagate by `dt` (one tick, or more after a skipped one) with the IMU's (a_x, a_y)
    /// or, without it, the model's. Returns (v̇_x, v̇_y) used, for β̇.
    pub fn predict(
        &mut self,
        dt: f64,
        imu: Option<(f64, f64)>,
        u: &ModelInput,
        steering_known: bool,
    ) -> (f64, f64) {
        let (f, jac) = self.forces_with_jacobian(u);
        let (vx, vy, r, b) = (self.z[VX], self.z[VY], self.z[R], self.z[BIAS]);
        let mut fm = M4::identity();
        let (ax, ay_kin) = match imu {
            Some((ax, ay)) => (ax, ay - b),
            None => (f[0], f[1]),
        };
        let vx_dot = ax + r * vy;
        let vy_dot = ay_kin - r * vx;
        fm[(VX, VY)] = dt * r;
        fm[(VX, R)] = dt * vy;
        fm[(VY, VX)] = -dt * r;
        fm[(VY, R)] = -dt * vx;
        if imu.is_some() {
            fm[(VY, BIAS)] = -dt;
        } else {
            for k in 0..3 {
                fm[(VX, k)] += dt * jac[0][k];
                fm[(VY, k)] += dt * jac[1][k];
            }
        }
        for k in 0..3 {
            fm[(R, k)] += dt * jac[2][k];
        }
        self.z[VX] += dt * vx_dot;
        self.z[VY] += dt * vy_dot;
        self.z[R] += dt * f[2];
        let pc = self.cfg.process;
        let k = if imu.is_some() {
            1.0
        } else {
            pc.model_only_factor
        };
        let ks = if steering_known {
            1.0
        } else {
            pc.model_only_factor
        };
        let q = V4::new(
            (pc.vx_mps2 * k).powi(2) * dt,
            (pc.vy_mps2 * k * ks).powi(2) * dt,
            (pc.yaw_accel_radps2 * k * ks).powi(2) * dt,
            pc.ay_bias_mps2.powi(2) * dt,
        );
        self.p = fm * self.p * fm.transpose() + M4::from_diagonal(&q);
        (vx_dot, vy_dot)
    }

    /// A scalar measurement y = h z (+ offset in `nu`) with variance `var`, gated.
    fn update(&mut self, nu: f64, h: Row4, var: f64) -> Update {
        let ph = self.p * h.transpose();
        let s = (h * ph)[0] + var;
        if nu * nu > self.cfg.gate.sigma.powi(2) * s {
            return Update::Gated;
        }
        let k = ph / s;
        self.z += k * nu;
        self.p -= k * ph.transpose();
        self.p = (self.p + self.p.transpose()) * 0.5;
        Update::Accepted
    }

    pub fn update_gyro(&mut self, r_meas: f64) -> Update {
        let nu = r_meas - self.z[R];
        self.update(
            nu,
            Row4::new(0.0, 0.0, 1.0, 0.0),
            self.cfg.noise.gyro_radps.powi(2),
        )
    }

    /// The accelerometer's a_y against the model's lateral force plus the bias.
    pub fn update_ay(&mut self, ay: f64, u: &ModelInput) -> Update {
        let (f, jac) = self.forces_with_jacobian(u);
        let nu = ay - f[1] - self.z[BIAS];
        let h = Row4::new(jac[1][0], jac[1][1], jac[1][2], 1.0);
        self.update(nu, h, self.ay_variance())
    }

    /// Wheel i's speed sensor, ω_i r_w = v_roll,i (1 + F_x,i / C_x): its variance grows with
    /// the slip its torque asks for.
    pub fn update_wheel(&mut self, i: usize, omega: f64, u: &ModelInput) -> Update {
        let m = &self.model;
        let (sd, cd) = u.delta_rad.sin_cos();
        let slip = m.drive_slip(u.torque_nm[i]);
        let (s, c) = if i < 2 { (sd, cd) } else { (0.0, 1.0) };
        let k = 1.0 + slip;
        let v_roll = m.rolling_speed(i, self.z[VX], self.z[VY], self.z[R], sd, cd);
        let nu = omega * m.r_w - v_roll * k;
        let h = Row4::new(c * k, s * k, (-m.wy[i] * c + m.wx[i] * s) * k, 0.0);
        let slip_sd = self.cfg.process.slip_fraction * slip.abs() * v_roll.abs();
        let var = self.cfg.noise.wheel_speed_mps.powi(2) + slip_sd * slip_sd;
        self.update(nu, h, var)
    }

    /// The speed the wheels say, for a start or restart: the median of the four rolling
    /// speeds corrected for slip, yaw and steering, and the spread of the four (m/s).
    pub fn speed_from_wheels(&self, omega: &[f64; 4], u: &ModelInput) -> (f64, f64) {
        let m = &self.model;
        let (sd, cd) = u.delta_rad.sin_cos();
        let mut v = [0.0; 4];
        for (i, vi) in v.iter_mut().enumerate() {
            let (_, c) = if i < 2 { (sd, cd) } else { (0.0, 1.0) };
            let k = 1.0 + m.drive_slip(u.torque_nm[i]);
            *vi = omega[i] * m.r_w / k / c + self.z[R] * m.wy[i];
        }
        v.sort_by(f64::total_cmp);
        (0.5 * (v[1] + v[2]), v[3] - v[0])
    }
}
