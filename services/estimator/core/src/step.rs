//! One estimator tick as a skeleton over named steps: check the raw readings (range, steps
//! beyond the actuator), start on the first IMU and wheel readings, predict the velocity
//! filter and fuse the IMU, then the wheel speeds (front wheels only with the steering
//! known, no wheel near its friction limit), then the pose with the GNSS fix.

use ddev_vehicle::State;
use ddev_vehicle::sensors::{GnssReading, ImuReading, SensorFrame, WheelSpeedReading};

use crate::lateral::{BIAS, R, Update, VX, VY};
use crate::model::ModelInput;
use crate::pose::{self, Fix};
use crate::{
    ACCEL_MAX_MPS2, Estimator, MAX_STEP_TICKS, POSITION_MAX_M, STEER_MAX_RAD,
    STEER_STEP_MAX_RAD_PER_S, Sensor, TORQUE_MAX_NM, WHEEL_AGREEMENT_MPS, WHEEL_SPEED_MAX_RADPS,
    YAW_RATE_MAX_RADPS,
};

/// The readings of a tick that passed their range checks.
struct Checked {
    imu: Option<ImuReading>,
    wheel_ok: [bool; 4],
    gnss: Option<GnssReading>,
}

impl Estimator {
    /// One tick: the readings that arrived, and the road friction μ known to the vehicle.
    pub fn step(&mut self, f: &SensorFrame, mu: f64) -> State {
        let t = f.t_s;
        let mu = if mu.is_finite() && mu > 0.0 { mu } else { 0.1 };
        let c = self.check_readings(f, t);
        let u = ModelInput {
            delta_rad: self.delta,
            torque_nm: self.torque,
            wheel_load_n: self.model.loads.loads_n(self.accel.0, self.accel.1, 0.0),
            mu,
        };
        if !self.started {
            if let (Some(i), Some(w)) = (c.imu, f.wheels)
                && !c.wheel_ok.contains(&false)
            {
                let (vx, _) = self.lat.speed_from_wheels(&w.omega_radps, &u);
                self.lat.start(vx, i.yaw_rate_radps);
                self.started = true;
            } else {
                return self.output(t, None, (0.0, 0.0), mu, f);
            }
        }
        let imu = c.imu.filter(|i| self.imu_trusted(i, &u));
        let steering_known = !self.lost(Sensor::Steering, t);
        // the time since the last step: one tick, or more after a skipped one (realtime)
        let dt = match self.last_t_s {
            Some(l) if t > l => (t - l).min(MAX_STEP_TICKS * self.dt),
            _ => self.dt,
        };
        self.last_t_s = Some(t);
        let imu_accel = imu.map(|i| (i.ax_mps2, i.ay_mps2));
        let rates = self.lat.predict(dt, imu_accel, &u, steering_known);
        self.fuse_imu(imu, &u, steering_known, t);
        if let Some(w) = f.wheels {
            self.fuse_wheels(&w, &c.wheel_ok, &u, steering_known, t);
        }
        self.fuse_pose(c.gnss, t, dt);
        self.output(t, Some(rates), self.accel, mu, f)
    }

    /// Range checks of every reading (rejections counted); the steering angle and the
    /// torque feedback are taken here when they pass (a steering step beyond what the
    /// actuator can do since the last reading is gated, except as the first after a loss).
    fn check_readings(&mut self, f: &SensorFrame, t: f64) -> Checked {
        let imu = f.imu.filter(|i| {
            i.ax_mps2.abs() <= ACCEL_MAX_MPS2
                && i.ay_mps2.abs() <= ACCEL_MAX_MPS2
                && i.yaw_rate_radps.abs() <= YAW_RATE_MAX_RADPS
        });
        if f.imu.is_some() && imu.is_none() {
            self.reject(Sensor::Imu);
        }
        let mut wheel_ok = [false; 4];
        if let Some(w) = f.wheels {
            for (ok, om) in wheel_ok.iter_mut().zip(w.omega_radps) {
                *ok = om.abs() <= WHEEL_SPEED_MAX_RADPS;
            }
            if wheel_ok.contains(&false) {
                self.reject(Sensor::WheelSpeed);
            }
        }
        if let Some(s) = f.steering {
            let step_max = STEER_STEP_MAX_RAD_PER_S * self.dt;
            let stepped = self
                .last_steering
                .is_some_and(|d| (s.delta_rad - d).abs() > step_max);
            if s.delta_rad.abs() > STEER_MAX_RAD || s.delta_rad.is_nan() {
                self.reject(Sensor::Steering);
            } else if stepped && !self.lost(Sensor::Steering, t) {
                self.gate(Sensor::Steering);
            } else {
                self.delta = s.delta_rad;
                self.ok(Sensor::Steering, t);
            }
            self.last_steering = Some(s.delta_rad).filter(|d| d.abs() <= STEER_MAX_RAD);
        }
        if let Some(tq) = f.torque_nm {
            if tq.iter().all(|v| v.abs() <= TORQUE_MAX_NM) {
                self.torque = tq;
                self.ok(Sensor::Torque, t);
            } else {
                self.reject(Sensor::Torque);
            }
        }
        let gnss = f.gnss.filter(|g| {
            let age = t - g.measured_s;
            g.x_m.abs() <= POSITION_MAX_M
                && g.y_m.abs() <= POSITION_MAX_M
                && g.heading_rad.abs() <= 10.0
                && g.speed_mps.abs() <= 200.0
                && (0.0..=self.dt * pose::HISTORY as f64).contains(&age)
        });
        if f.gnss.is_some() && gnss.is_none() {
            self.reject(Sensor::Gnss);
        }
        Checked {
            imu,
            wheel_ok,
            gnss,
        }
    }

    /// The gyro and (with the steering known: the model's a_y needs it) the lateral
    /// acceleration; the acceleration the wheel loads use next tick (the model's without an
    /// IMU).
    fn fuse_imu(&mut self, imu: Option<ImuReading>, u: &ModelInput, steering_known: bool, t: f64) {
        if let Some(i) = imu {
            self.ok(Sensor::Imu, t);
            let _ = self.lat.update_gyro(i.yaw_rate_radps);
            if steering_known {
                let _ = self.lat.update_ay(i.ay_mps2, u);
            }
            self.accel = (i.ax_mps2, i.ay_mps2 - self.lat.z[BIAS]);
        } else {
            let m = self
                .model
                .forces(self.lat.z[VX], self.lat.z[VY], self.lat.z[R], u);
            self.accel = (m.ax_mps2, m.ay_mps2);
        }
    }

    /// The wheel speeds that may be used: in range, front wheels only with the steering
    /// known (their rolling speed depends on it), none driven near its friction limit or
    /// settling after a jump. Four wheels that agree with each other but not with the filter
    /// for long enough restart its speed (spinning wheels rarely agree).
    fn fuse_wheels(
        &mut self,
        w: &WheelSpeedReading,
        wheel_ok: &[bool; 4],
        u: &ModelInput,
        steering_known: bool,
        t: f64,
    ) {
        let (mut used, mut gated) = (0, 0);
        let first = if steering_known { 0 } else { 2 };
        self.watch_wheel_acceleration(&w.omega_radps, wheel_ok);
        let mu = u.mu;
        let utilisation =
            |i: usize| (self.torque[i] / self.model.r_w).abs() / (mu * u.wheel_load_n[i]).max(1.0);
        let settle = self.wheel_settle;
        let gripping =
            |i: &usize| utilisation(*i) <= self.cfg.gate.wheel_force_utilisation && settle[*i] == 0;
        let slipping = (first..4).filter(|i| wheel_ok[*i] && !gripping(i)).count();
        self.counters.wheels_slipping += slipping as u64;
        for i in (first..4).filter(|i| wheel_ok[*i]).filter(gripping) {
            used += 1;
            if self.lat.update_wheel(i, w.omega_radps[i], u) == Update::Gated {
                gated += 1;
            }
        }
        if gated > 0 {
            self.gate(Sensor::WheelSpeed);
        }
        if used > gated {
            self.ok(Sensor::WheelSpeed, t);
            self.wheels_gated_in_row = 0;
        } else if used == 4 {
            self.wheels_gated_in_row += 1;
            let (vx, spread) = self.lat.speed_from_wheels(&w.omega_radps, u);
            if self.wheels_gated_in_row >= self.cfg.gate.wheel_reset_ticks
                && spread <= WHEEL_AGREEMENT_MPS
            {
                self.lat.restart_speed(vx);
                self.counters.speed_restarts += 1;
                self.wheels_gated_in_row = 0;
            }
        }
    }

    /// The pose filter: dead reckoning on the velocity estimate, then the GNSS fix; the
    /// distance travelled.
    fn fuse_pose(&mut self, gnss: Option<GnssReading>, t: f64, dt: f64) {
        let z = self.lat.z;
        let p = self.lat.p;
        self.pose.predict(
            t,
            dt,
            (z[VX], z[VY], z[R]),
            (p[(VX, VX)], p[(VY, VY)], p[(R, R)]),
        );
        if let Some(g) = gnss {
            match self.pose.fix(&g, t, (z[VX], z[VY])) {
                Fix::Accepted => self.ok(Sensor::Gnss, t),
                Fix::Rejected => self.gate(Sensor::Gnss),
            }
        }
        self.distance_m += z[VX].hypot(z[VY]) * dt;
    }
}
