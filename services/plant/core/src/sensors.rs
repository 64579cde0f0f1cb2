//! The vehicle's sensors in simulation: what an IMU, the wheel-speed sensors, the
//! steering-angle sensor and a GNSS receiver would report of the plant's state, with white
//! noise, constant biases, sample rates and the GNSS receiver's latency (a scenario's
//! `[sensors]`; every value has a default typical of automotive-grade sensors). Sensor faults
//! (a scenario's `[[sensor_faults]]`) make a sensor stop, send NaN or jump.
//!
//! Deterministic: the noise comes from a seeded generator, one stream per sensor.

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, check_positive, check_range};
use ddev_vehicle::sensors::{
    GnssReading, ImuReading, SensorFrame, SteeringReading, WheelSpeedReading,
};

use crate::PlantOutputs;

/// `[sensors]`: noise (1σ), bias and rate of each sensor.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    /// Seed of the noise generator.
    pub seed: u64,
    pub imu: ImuSpec,
    pub wheel_speed: WheelSpeedSpec,
    pub steering: SteeringSpec,
    pub gnss: GnssSpec,
}

/// An automotive MEMS IMU after calibration (e.g. the class of Bosch SMI, Murata SCC):
/// 0.05 m/s² of accelerometer noise at 100 Hz with the body's vibration, 0.1 °/s gyro noise,
/// residual biases 0.03 m/s² and 0.03 °/s.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuSpec {
    pub rate_hz: f64,
    pub accel_noise_mps2: f64,
    /// [a_x, a_y] bias.
    pub accel_bias_mps2: [f64; 2],
    pub gyro_noise_radps: f64,
    pub gyro_bias_radps: f64,
}

/// ABS wheel-speed sensors: 0.05 rad/s (1.5 cm/s at the tire) of quantisation and jitter.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WheelSpeedSpec {
    pub rate_hz: f64,
    pub noise_radps: f64,
}

/// The steering-angle sensor, as road-wheel angle: 0.03° (an EPS column sensor of 0.5° at
/// the hand wheel, over a steering ratio of 16).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SteeringSpec {
    pub rate_hz: f64,
    pub noise_rad: f64,
}

/// A dual-antenna RTK GNSS receiver: 10 Hz, 2 cm position, 0.2° heading, 0.03 m/s speed,
/// delivered 50 ms after the instant it describes.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnssSpec {
    pub rate_hz: f64,
    pub latency_s: f64,
    pub position_noise_m: f64,
    pub heading_noise_rad: f64,
    pub speed_noise_mps: f64,
}

impl Default for SensorSpec {
    fn default() -> Self {
        Self {
            seed: 1,
            imu: ImuSpec::default(),
            wheel_speed: WheelSpeedSpec::default(),
            steering: SteeringSpec::default(),
            gnss: GnssSpec::default(),
        }
    }
}

impl Default for ImuSpec {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            accel_noise_mps2: 0.05,
            accel_bias_mps2: [0.03, -0.03],
            gyro_noise_radps: 0.1_f64.to_radians(),
            gyro_bias_radps: 0.03_f64.to_radians(),
        }
    }
}

impl Default for WheelSpeedSpec {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            noise_radps: 0.05,
        }
    }
}

impl Default for SteeringSpec {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            noise_rad: 0.03_f64.to_radians(),
        }
    }
}

impl Default for GnssSpec {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            latency_s: 0.05,
            position_noise_m: 0.02,
            heading_noise_rad: 0.2_f64.to_radians(),
            speed_noise_mps: 0.03,
        }
    }
}

/// Longest GNSS latency the model (and the estimator's history) holds, s.
pub const MAX_GNSS_LATENCY_S: f64 = 0.5;

impl SensorSpec {
    pub fn validate(&self) -> Result<(), FieldError> {
        let rate = |f: &str, v: f64| check_positive(f, v, 1000.0);
        let noise = |f: &str, v: f64, max: f64| check_range(f, v, 0.0, max);
        let i = &self.imu;
        rate("imu.rate_hz", i.rate_hz)?;
        noise("imu.accel_noise_mps2", i.accel_noise_mps2, 5.0)?;
        noise("imu.gyro_noise_radps", i.gyro_noise_radps, 0.5)?;
        check_range("imu.accel_bias_mps2", i.accel_bias_mps2[0], -2.0, 2.0)?;
        check_range("imu.accel_bias_mps2", i.accel_bias_mps2[1], -2.0, 2.0)?;
        check_range("imu.gyro_bias_radps", i.gyro_bias_radps, -0.1, 0.1)?;
        rate("wheel_speed.rate_hz", self.wheel_speed.rate_hz)?;
        noise(
            "wheel_speed.noise_radps",
            self.wheel_speed.noise_radps,
            10.0,
        )?;
        rate("steering.rate_hz", self.steering.rate_hz)?;
        noise("steering.noise_rad", self.steering.noise_rad, 0.1)?;
        let g = &self.gnss;
        rate("gnss.rate_hz", g.rate_hz)?;
        noise("gnss.latency_s", g.latency_s, MAX_GNSS_LATENCY_S)?;
        noise("gnss.position_noise_m", g.position_noise_m, 100.0)?;
        noise("gnss.heading_noise_rad", g.heading_noise_rad, 1.0)?;
        noise("gnss.speed_noise_mps", g.speed_noise_mps, 10.0)
    }
}

/// Which sensor a fault hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorKind {
    Imu,
    WheelSpeed,
    Steering,
    Gnss,
}

impl SensorKind {
    pub const ALL: [SensorKind; 4] = [
        SensorKind::Imu,
        SensorKind::WheelSpeed,
        SensorKind::Steering,
        SensorKind::Gnss,
    ];
    pub fn name(self) -> &'static str {
        match self {
            SensorKind::Imu => "imu",
            SensorKind::WheelSpeed => "wheel_speed",
            SensorKind::Steering => "steering",
            SensorKind::Gnss => "gnss",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// What goes wrong with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorFaultKind {
    /// Nothing arrives.
    Stop,
    /// Every value is NaN.
    Nan,
    /// A constant offset on its main channel (IMU a_y, m/s²; FL wheel speed, rad/s;
    /// steering angle, rad; GNSS x, m).
    Jump,
}

/// `[[sensor_faults]]`: one sensor fault from `at_s` to `until_s` (default: the end).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFault {
    pub sensor: SensorKind,
    pub kind: SensorFaultKind,
    pub at_s: f64,
    pub until_s: Option<f64>,
    /// The offset of a jump (default 5 in the channel's unit).
    #[serde(default = "default_jump")]
    pub offset: f64,
}

fn default_jump() -> f64 {
    5.0
}

impl SensorFault {
    fn active(&self, t_s: f64) -> bool {
        t_s >= self.at_s && self.until_s.is_none_or(|u| t_s < u)
    }
}

/// splitmix64 with Box–Muller: a small, seeded, reproducible normal generator.
#[derive(Debug, Clone)]
struct Normal {
    state: u64,
    spare: Option<f64>,
}

impl Normal {
    fn new(seed: u64, stream: u64) -> Self {
        Self {
            state: seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15),
            spare: None,
        }
    }

    fn uniform(&mut self) -> f64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        // (0, 1]: never 0, so ln is finite
        ((z >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// One N(0, σ²) sample.
    fn sample(&mut self, sigma: f64) -> f64 {
        let n = match self.spare.take() {
            Some(n) => n,
            None => {
                let (u1, u2) = (self.uniform(), self.uniform());
                let r = (-2.0 * u1.ln()).sqrt();
                let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
                self.spare = Some(r * s);
                r * c
            }
        };
        n * sigma
    }
}

/// GNSS fixes measured but not yet delivered (at most latency × rate + 1 of them).
const PENDING: usize = 64;

/// The sensors of one run: call [`SensorModel::sample`] once per control tick.
#[derive(Debug, Clone)]
pub struct SensorModel {
    spec: SensorSpec,
    faults: Vec<SensorFault>,
    /// Sample every n-th tick, per sensor (IMU, wheels, steering, GNSS).
    every: [u64; 4],
    noise: [Normal; 4],
    pending: [GnssReading; PENDING],
    pending_len: usize,
    tick: u64,
}

impl SensorModel {
    /// Sensors sampled on a `period_s` tick; a rate above the tick rate samples every tick.
    pub fn new(spec: SensorSpec, faults: Vec<SensorFault>, period_s: f64) -> Self {
        let every = |rate: f64| ((1.0 / (rate * period_s)).round() as u64).max(1);
        Self {
            every: [
                every(spec.imu.rate_hz),
                every(spec.wheel_speed.rate_hz),
                every(spec.steering.rate_hz),
                every(spec.gnss.rate_hz),
            ],
            noise: [0, 1, 2, 3].map(|i| Normal::new(spec.seed, i + 1)),
            spec,
            faults,
            pending: [GnssReading::default(); PENDING],
            pending_len: 0,
            tick: 0,
        }
    }

    fn due(&self, k: usize) -> bool {
        self.tick.is_multiple_of(self.every[k])
    }

    fn fault(&self, sensor: SensorKind, t_s: f64) -> Option<SensorFault> {
        self.faults
            .iter()
            .find(|f| f.sensor == sensor && f.active(t_s))
            .copied()
    }

    /// What the sensors report at the plant's instant `o` (one control tick). The torque
    /// feedback is left to the CAN side.
    pub fn sample(&mut self, o: &PlantOutputs) -> SensorFrame {
        let t = o.state.t_s;
        let mut f = SensorFrame {
            t_s: t,
            ..SensorFrame::default()
        };
        if self.due(0) {
            let s = self.spec.imu;
            let n = &mut self.noise[0];
            f.imu = Some(ImuReading {
                ax_mps2: o.state.ax_mps2 + s.accel_bias_mps2[0] + n.sample(s.accel_noise_mps2),
                ay_mps2: o.state.ay_mps2 + s.accel_bias_mps2[1] + n.sample(s.accel_noise_mps2),
                yaw_rate_radps: o.state.yaw_rate_radps
                    + s.gyro_bias_radps
                    + n.sample(s.gyro_noise_radps),
            });
        }
        if self.due(1) {
            let sigma = self.spec.wheel_speed.noise_radps;
            let n = &mut self.noise[1];
            f.wheels = Some(WheelSpeedReading {
                omega_radps: o.state.wheel_speed_radps.map(|w| w + n.sample(sigma)),
            });
        }
        if self.due(2) {
            let sigma = self.spec.steering.noise_rad;
            f.steering = Some(SteeringReading {
                delta_rad: o.state.delta_rad + self.noise[2].sample(sigma),
            });
        }
        if self.due(3) && self.pending_len < PENDING {
            let g = self.spec.gnss;
            let n = &mut self.noise[3];
            self.pending[self.pending_len] = GnssReading {
                measured_s: t,
                x_m: o.state.x_m + n.sample(g.position_noise_m),
                y_m: o.state.y_m + n.sample(g.position_noise_m),
                heading_rad: o.state.yaw_rad + n.sample(g.heading_noise_rad),
                speed_mps: o.state.vx_mps.hypot(o.state.vy_mps) + n.sample(g.speed_noise_mps),
            };
            self.pending_len += 1;
        }
        f.gnss = self.deliver_gnss(t);
        self.apply_faults(&mut f);
        self.tick += 1;
        f
    }

    /// The oldest pending fix whose latency has passed.
    fn deliver_gnss(&mut self, t_s: f64) -> Option<GnssReading> {
        let first = self.pending[..self.pending_len].first().copied()?;
        if t_s + 1e-9 < first.measured_s + self.spec.gnss.latency_s {
            return None;
        }
        self.pending.copy_within(1..self.pending_len, 0);
        self.pending_len -= 1;
        Some(first)
    }

    fn apply_faults(&self, f: &mut SensorFrame) {
        use SensorFaultKind::*;
        let t = f.t_s;
        if let Some(fault) = self.fault(SensorKind::Imu, t) {
            match fault.kind {
                Stop => f.imu = None,
                Nan => {
                    f.imu = f.imu.map(|_| ImuReading {
                        ax_mps2: f64::NAN,
                        ay_mps2: f64::NAN,
                        yaw_rate_radps: f64::NAN,
                    })
                }
                Jump => {
                    if let Some(i) = f.imu.as_mut() {
                        i.ay_mps2 += fault.offset;
                    }
                }
            }
        }
        if let Some(fault) = self.fault(SensorKind::WheelSpeed, t) {
            match fault.kind {
                Stop => f.wheels = None,
                Nan => {
                    f.wheels = f.wheels.map(|_| WheelSpeedReading {
                        omega_radps: [f64::NAN; 4],
                    })
                }
                Jump => {
                    if let Some(w) = f.wheels.as_mut() {
                        w.omega_radps[0] += fault.offset;
                    }
                }
            }
        }
        if let Some(fault) = self.fault(SensorKind::Steering, t) {
            match fault.kind {
                Stop => f.steering = None,
                Nan => {
                    f.steering = f.steering.map(|_| SteeringReading {
                        delta_rad: f64::NAN,
                    })
                }
                Jump => {
                    if let Some(s) = f.steering.as_mut() {
                        s.delta_rad += fault.offset;
                    }
                }
            }
        }
        if let Some(fault) = self.fault(SensorKind::Gnss, t) {
            match fault.kind {
                Stop => f.gnss = None,
                Nan => {
                    f.gnss = f.gnss.map(|g| GnssReading {
                        x_m: f64::NAN,
                        y_m: f64::NAN,
                        heading_rad: f64::NAN,
                        speed_mps: f64::NAN,
                        ..g
                    })
                }
                Jump => {
                    if let Some(g) = f.gnss.as_mut() {
                        g.x_m += fault.offset;
                    }
                }
            }
        }
    }
}

/// Check the `[[sensor_faults]]` of a scenario of `duration_s`.
pub fn validate_faults(faults: &[SensorFault], duration_s: f64) -> Result<(), FieldError> {
    for (i, f) in faults.iter().enumerate() {
        (|| {
            check_range("at_s", f.at_s, 0.0, duration_s)?;
            check_range("offset", f.offset, -1.0e3, 1.0e3)?;
            match f.until_s {
                Some(u) if u.is_nan() || u <= f.at_s => Err(FieldError::new(
                    "until_s",
                    u,
                    format!("allowed: after at_s = {}", f.at_s),
                )),
                _ => Ok(()),
            }
        })()
        .map_err(|e| e.within(&format!("sensor_faults[{i}]")))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outputs(t: f64) -> PlantOutputs {
        let state = ddev_vehicle::State {
            t_s: t,
            wheel_speed_radps: [33.0; 4],
            ..ddev_vehicle::State::at(10.0 * t, 0.0, 0.0, 10.0, 0.0, 0.0)
        };
        PlantOutputs {
            state,
            ..PlantOutputs::default()
        }
    }

    /// Rates and latency: at 100 Hz ticks, the IMU reports every tick, GNSS every tenth
    /// with the state of 50 ms before; the noise has the configured spread and the seed
    /// reproduces it.
    #[test]
    fn sensors_keep_their_rates_latency_and_noise() {
        let spec = SensorSpec::default();
        let mut m = SensorModel::new(spec, vec![], 0.01);
        let (mut imu, mut gnss, mut sq) = (0, 0, 0.0);
        let mut first = None;
        for k in 0..1000 {
            let f = m.sample(&outputs(k as f64 * 0.01));
            imu += usize::from(f.imu.is_some());
            if let Some(g) = f.gnss {
                gnss += 1;
                assert!((f.t_s - g.measured_s - 0.05).abs() < 1e-9, "{f:?}");
                assert!((g.x_m - 10.0 * g.measured_s).abs() < 0.1);
            }
            let i = f.imu.unwrap();
            sq += (i.yaw_rate_radps - spec.imu.gyro_bias_radps).powi(2);
            first.get_or_insert(i);
        }
        assert_eq!(imu, 1000);
        assert_eq!(gnss, 100);
        let sd = (sq / 1000.0).sqrt();
        assert!((sd / spec.imu.gyro_noise_radps - 1.0).abs() < 0.1, "{sd}");
        let again = SensorModel::new(spec, vec![], 0.01).sample(&outputs(0.0));
        assert_eq!(again.imu, first);
    }

    #[test]
    fn faults_stop_poison_or_offset_a_sensor() {
        let fault = |sensor, kind| SensorFault {
            sensor,
            kind,
            at_s: 0.5,
            until_s: Some(0.7),
            offset: 5.0,
        };
        let mut m = SensorModel::new(
            SensorSpec::default(),
            vec![
                fault(SensorKind::Imu, SensorFaultKind::Stop),
                fault(SensorKind::WheelSpeed, SensorFaultKind::Nan),
                fault(SensorKind::Steering, SensorFaultKind::Jump),
            ],
            0.01,
        );
        for k in 0..100 {
            let t = k as f64 * 0.01;
            let f = m.sample(&outputs(t));
            let on = (0.5..0.7).contains(&t);
            assert_eq!(f.imu.is_none(), on, "t {t}");
            assert_eq!(f.wheels.unwrap().omega_radps[2].is_nan(), on);
            assert_eq!(f.steering.unwrap().delta_rad.abs() > 4.0, on);
        }
    }
}
