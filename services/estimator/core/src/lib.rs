//! The state estimator (`ddev-estimator`): each control tick it fuses what the sensors sent
//! ([`SensorFrame`]: IMU, wheel speeds, steering angle, hub-motor torque feedback, GNSS) into
//! the state the controllers use ([`State`]), with a validity flag per part and its 1σ.
//!
//! - v_x, v_y, r and the accelerometer's a_y bias: an EKF on the single-track model with the
//!   brush tire (eq. 3, eq. 7) and the current μ ([`lateral`], [`model`]);
//! - β = atan(v_y / v_x) and β̇ from the kinematics (the DYC's eq. 19 reads both);
//! - yaw and position: dead reckoning between GNSS fixes, each fix applied to the instant it
//!   describes (the receiver's latency) ([`pose`]).
//!
//! Every reading is checked before use: a non-finite or out-of-range value is *rejected*, a
//! value that contradicts the estimate beyond the gate is *gated* (a jump); both are counted
//! per sensor. A sensor with nothing accepted for its timeout is flagged lost. Covariances
//! grow while measurements are missing, and an estimate whose 1σ passes its limit loses its
//! validity bit ([`Validity`]); the controllers react to the bits.
//!
//! Pure and deterministic; no allocation after [`Estimator::new`].

pub mod config;
pub mod friction;
pub mod lateral;
pub mod model;
pub mod pose;
mod step;

use ddev_vehicle::sensors::{ImuReading, SensorFrame, Validity};
use ddev_vehicle::{State, VehicleParams};

pub use config::EstimatorConfig;
use lateral::{BIAS, LateralFilter, R, VX, VY};
use model::{ModelInput, VehicleModel};
use pose::PoseFilter;

/// The sensors, as indices of the per-sensor counters and bits of [`State::sensors_lost`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Sensor {
    Imu = 0,
    WheelSpeed = 1,
    Steering = 2,
    Gnss = 3,
    Torque = 4,
}

impl Sensor {
    pub const ALL: [Sensor; 5] = [
        Sensor::Imu,
        Sensor::WheelSpeed,
        Sensor::Steering,
        Sensor::Gnss,
        Sensor::Torque,
    ];
    pub fn name(self) -> &'static str {
        ["imu", "wheel_speed", "steering", "gnss", "torque"][self as usize]
    }
    pub fn bit(self) -> u8 {
        1 << self as u8
    }
}

/// Plausible ranges of raw readings (beyond them a reading is rejected outright).
const ACCEL_MAX_MPS2: f64 = 50.0;
const YAW_RATE_MAX_RADPS: f64 = 5.0;
const WHEEL_SPEED_MAX_RADPS: f64 = 500.0;
const STEER_MAX_RAD: f64 = 1.0;
/// The most the road-wheel angle can move in one tick (10 rad/s, far above any actuator).
const STEER_STEP_MAX_RAD_PER_S: f64 = 10.0;
const TORQUE_MAX_NM: f64 = 5000.0;
/// The most an IMU channel can change between two readings of a moving car (a jerk of
/// 150 m/s³, a yaw acceleration of 10 rad/s², at 100 Hz, far above noise): a bigger step is
/// a jump, and the IMU is suspect until it agrees with the model again.
const IMU_STEP_MAX_MPS2: f64 = 1.5;
const IMU_STEP_MAX_RADPS: f64 = 0.1;
/// Agreement with the model that re-admits a suspect IMU: a_y and r within these.
const IMU_READMIT_MPS2: f64 = 1.0;
const IMU_READMIT_RADPS: f64 = 0.05;
const POSITION_MAX_M: f64 = 1.0e6;
/// Four wheel speeds within this of each other (m/s) agree: only then may v_x restart from
/// them.
const WHEEL_AGREEMENT_MPS: f64 = 0.3;
/// A wheel whose circumferential acceleration differs from the car's by more than this
/// (m/s²; about 5σ of the difference of two readings at 100 Hz) spins up or down: it is
/// left out of v_x for [`WHEEL_SETTLE_TICKS`] more ticks.
const WHEEL_ACCEL_MAX_MPS2: f64 = 10.0;
const WHEEL_SETTLE_TICKS: u8 = 10;
/// The longest step the filters take at once (after skipped ticks), in ticks.
const MAX_STEP_TICKS: f64 = 5.0;

/// What the estimator refused, per sensor ([`Sensor`] order).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Non-finite or out of range.
    pub rejected: [u64; 5],
    /// Beyond the innovation gate (a jump).
    pub gated: [u64; 5],
    /// Ticks the sensor was flagged lost.
    pub lost_ticks: [u64; 5],
    /// v_x restarted from the wheels after they disagreed with it for too long.
    pub speed_restarts: u64,
    /// Wheel readings left out because the wheel's drive force used more of its friction
    /// than [`config::Gate::wheel_force_utilisation`] (it slips too much to tell v_x).
    pub wheels_slipping: u64,
}

/// The estimator of one run: call [`Estimator::step`] once per control tick.
#[derive(Debug, Clone)]
pub struct Estimator {
    cfg: EstimatorConfig,
    model: VehicleModel,
    lat: LateralFilter,
    pose: PoseFilter,
    dt: f64,
    started: bool,
    delta: f64,
    torque: [f64; 4],
    accel: (f64, f64),
    last_ok_s: [f64; 5],
    wheels_gated_in_row: u32,
    distance_m: f64,
    counters: Counters,
    /// The last finite IMU reading (for the step test), and whether the IMU is suspect.
    last_imu: Option<ImuReading>,
    imu_suspect: bool,
    /// When the last step was, s.
    last_t_s: Option<f64>,
    /// The last in-range steering reading (for its step test).
    last_steering: Option<f64>,
    /// The last wheel-speed reading, and per wheel the ticks it stays out after spinning.
    last_omega: Option<[f64; 4]>,
    wheel_settle: [u8; 4],
}

impl Estimator {
    pub fn new(params: &VehicleParams, cfg: EstimatorConfig, period_s: f64) -> Self {
        let model = VehicleModel::new(params);
        Self {
            cfg,
            model,
            lat: LateralFilter::new(model, cfg, period_s),
            pose: PoseFilter::new(cfg, period_s),
            dt: period_s,
            started: false,
            delta: 0.0,
            torque: [0.0; 4],
            accel: (0.0, 0.0),
            last_ok_s: [f64::NEG_INFINITY; 5],
            wheels_gated_in_row: 0,
            distance_m: 0.0,
            counters: Counters::default(),
            last_imu: None,
            imu_suspect: false,
            last_steering: None,
            last_t_s: None,
            last_omega: None,
            wheel_settle: [0; 4],
        }
    }

    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Distance travelled by the estimate so far, m (where to look up the road's μ).
    pub fn distance_m(&self) -> f64 {
        self.distance_m
    }

    fn reject(&mut self, s: Sensor) {
        self.counters.rejected[s as usize] += 1;
    }

    fn gate(&mut self, s: Sensor) {
        self.counters.gated[s as usize] += 1;
    }

    fn ok(&mut self, s: Sensor, t_s: f64) {
        self.last_ok_s[s as usize] = t_s;
    }

    /// Whether an in-range IMU reading may be used: no step beyond what a car can do since
    /// the last reading, no contradiction of the estimate beyond the gate; a suspect IMU
    /// (after a step) comes back only once it agrees with the model again.
    fn imu_trusted(&mut self, i: &ImuReading, u: &ModelInput) -> bool {
        let step = self.last_imu.is_some_and(|l| {
            (i.ax_mps2 - l.ax_mps2).abs() > IMU_STEP_MAX_MPS2
                || (i.ay_mps2 - l.ay_mps2).abs() > IMU_STEP_MAX_MPS2
                || (i.yaw_rate_radps - l.yaw_rate_radps).abs() > IMU_STEP_MAX_RADPS
        });
        self.last_imu = Some(*i);
        if step {
            self.imu_suspect = true;
        } else if self.imu_suspect {
            let z = &self.lat.z;
            let m = self.model.forces(z[VX], z[VY], z[R], u);
            self.imu_suspect = (i.ay_mps2 - z[BIAS] - m.ay_mps2).abs() > IMU_READMIT_MPS2
                || (i.yaw_rate_radps - z[R]).abs() > IMU_READMIT_RADPS;
        }
        let ok = !self.imu_suspect && self.lat.imu_plausible(i.ay_mps2, i.yaw_rate_radps, u);
        if !ok {
            self.gate(Sensor::Imu);
        }
        ok
    }

    /// Mark the wheels that spin up or down against the car (their speed says nothing of
    /// v_x until they settle).
    fn watch_wheel_acceleration(&mut self, omega: &[f64; 4], ok: &[bool; 4]) {
        let ax = self.accel.0;
        for i in 0..4 {
            self.wheel_settle[i] = self.wheel_settle[i].saturating_sub(1);
            if let Some(prev) = self.last_omega
                && ok[i]
                && prev[i].is_finite()
            {
                let a = (omega[i] - prev[i]) * self.model.r_w / self.dt;
                if (a - ax).abs() > WHEEL_ACCEL_MAX_MPS2 {
                    self.wheel_settle[i] = WHEEL_SETTLE_TICKS;
                }
            }
        }
        self.last_omega = Some(omega.map(|w| if w.is_finite() { w } else { f64::NAN }));
    }

    fn lost(&self, s: Sensor, t_s: f64) -> bool {
        let to = &self.cfg.timeout;
        let timeout = match s {
            Sensor::Imu => to.imu_s,
            Sensor::WheelSpeed => to.wheel_speed_s,
            Sensor::Steering => to.steering_s,
            Sensor::Gnss => to.gnss_s,
            Sensor::Torque => to.wheel_speed_s,
        };
        t_s - self.last_ok_s[s as usize] > timeout + 1e-9
    }

    fn output(
        &mut self,
        t: f64,
        rates: Option<(f64, f64)>,
        accel: (f64, f64),
        mu: f64,
        f: &SensorFrame,
    ) -> State {
        let mut lost = 0;
        for s in Sensor::ALL {
            if self.lost(s, t) {
                lost |= s.bit();
                self.counters.lost_ticks[s as usize] += 1;
            }
        }
        let z = self.lat.z;
        let p = self.lat.p;
        let (vx, vy) = (z[VX], z[VY]);
        let moving = vx > 0.5;
        let (beta, beta_rate) = match rates {
            Some((vx_dot, vy_dot)) if moving => (
                vy.atan2(vx),
                (vx * vy_dot - vy * vx_dot) / (vx * vx + vy * vy),
            ),
            _ => (0.0, 0.0),
        };
        let vx_std = p[(VX, VX)].max(0.0).sqrt();
        let beta_std = p[(VY, VY)].max(0.0).sqrt() / vx.abs().max(1.0);
        let yaw_std = self.pose.p_yaw.max(0.0).sqrt();
        let position_std = self.pose.p_pos.max(0.0).sqrt();
        let l = self.cfg.limits;
        let mut v = 0;
        if self.started {
            if vx_std <= l.vx_std_mps {
                v |= Validity::SPEED;
            }
            let measured = lost & (Sensor::Imu.bit() | Sensor::Steering.bit()) == 0;
            if beta_std <= l.beta_std_rad && rates.is_some() && measured {
                v |= Validity::LATERAL;
            }
            if self.pose.started && yaw_std <= l.yaw_std_rad {
                v |= Validity::YAW;
            }
            if self.pose.started && position_std <= l.position_std_m {
                v |= Validity::POSITION;
            }
        }
        let wheels = f.wheels.map(|w| w.omega_radps).unwrap_or_default();
        State {
            t_s: t,
            x_m: self.pose.x,
            y_m: self.pose.y,
            yaw_rad: self.pose.yaw,
            vx_mps: vx,
            vy_mps: vy,
            yaw_rate_radps: z[R],
            beta_rad: beta,
            beta_rate_radps: beta_rate,
            ax_mps2: accel.0,
            ay_mps2: accel.1,
            delta_rad: self.delta,
            wheel_speed_radps: wheels.map(|w| if w.is_finite() { w } else { 0.0 }),
            wheel_load_n: self.model.loads.loads_n(accel.0, accel.1, 0.0),
            mu,
            distance_m: self.distance_m,
            validity: Validity(v),
            sensors_lost: lost,
            vx_std_mps: vx_std,
            beta_std_rad: beta_std,
            yaw_std_rad: yaw_std,
            position_std_m: position_std,
        }
    }
}
