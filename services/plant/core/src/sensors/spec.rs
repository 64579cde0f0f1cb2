//! A scenario's `[sensors]` (noise, bias, rate of each sensor, with automotive-grade
//! defaults) and `[[sensor_faults]]`, checked on load.

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, check_positive, check_range};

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
    pub(super) fn active(&self, t_s: f64) -> bool {
        t_s >= self.at_s && self.until_s.is_none_or(|u| t_s < u)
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
