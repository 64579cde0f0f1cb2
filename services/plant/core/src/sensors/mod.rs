//! The vehicle's sensors in simulation: what an IMU, the wheel-speed sensors, the
//! steering-angle sensor and a GNSS receiver would report of the plant's state, with white
//! noise, constant biases, sample rates and the GNSS receiver's latency (a scenario's
//! `[sensors]`; every value has a default typical of automotive-grade sensors). Sensor faults
//! (a scenario's `[[sensor_faults]]`) make a sensor stop, send NaN or jump.
//!
//! Deterministic: the noise comes from a seeded generator, one stream per sensor.

use ddev_vehicle::sensors::{
    GnssReading, ImuReading, SensorFrame, SteeringReading, WheelSpeedReading,
};

use crate::PlantOutputs;

mod spec;

pub use spec::{
    GnssSpec, ImuSpec, MAX_GNSS_LATENCY_S, SensorFault, SensorFaultKind, SensorKind, SensorSpec,
    SteeringSpec, WheelSpeedSpec, validate_faults,
};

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
