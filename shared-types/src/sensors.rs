//! The sensors' wire form and back: what the plant sends of a [`SensorFrame`] and what the
//! estimator steps on, in one place.

use crate::{GnssFix, Header, ImuSample, SteeringAngle, WheelSpeeds};
use ddev_vehicle::sensors::{
    GnssReading, ImuReading, SensorFrame, SteeringReading, WheelSpeedReading,
};

/// The sensor messages of one tick (the IMU's always, `fresh = 0` when it sent nothing).
#[derive(Debug, Clone, Copy)]
pub struct SensorMessages {
    pub imu: ImuSample,
    pub wheels: Option<WheelSpeeds>,
    pub steering: Option<SteeringAngle>,
    pub gnss: Option<GnssFix>,
}

/// What the plant sends of the readings of tick `header.seq`.
pub fn sensors_to_wire(header: Header, f: &SensorFrame) -> SensorMessages {
    let i = f.imu.unwrap_or_default();
    SensorMessages {
        imu: ImuSample {
            header,
            t_s: f.t_s,
            ax_mps2: i.ax_mps2,
            ay_mps2: i.ay_mps2,
            yaw_rate_radps: i.yaw_rate_radps,
            fresh: u8::from(f.imu.is_some()),
            _pad: [0; 7],
        },
        wheels: f.wheels.map(|w| WheelSpeeds {
            header,
            omega_radps: w.omega_radps,
        }),
        steering: f.steering.map(|s| SteeringAngle {
            header,
            delta_rad: s.delta_rad,
        }),
        gnss: f.gnss.map(|g| GnssFix {
            header,
            measured_s: g.measured_s,
            x_m: g.x_m,
            y_m: g.y_m,
            heading_rad: g.heading_rad,
            speed_mps: g.speed_mps,
        }),
    }
}

/// The frame the estimator steps on, from what arrived of tick `t_s`.
pub fn frame_from_wire(
    t_s: f64,
    imu: Option<&ImuSample>,
    wheels: Option<&WheelSpeeds>,
    steering: Option<&SteeringAngle>,
    gnss: Option<&GnssFix>,
    torque_nm: Option<[f64; 4]>,
) -> SensorFrame {
    SensorFrame {
        t_s,
        imu: imu.filter(|i| i.fresh == 1).map(|i| ImuReading {
            ax_mps2: i.ax_mps2,
            ay_mps2: i.ay_mps2,
            yaw_rate_radps: i.yaw_rate_radps,
        }),
        wheels: wheels.map(|w| WheelSpeedReading {
            omega_radps: w.omega_radps,
        }),
        steering: steering.map(|s| SteeringReading {
            delta_rad: s.delta_rad,
        }),
        gnss: gnss.map(|g| GnssReading {
            measured_s: g.measured_s,
            x_m: g.x_m,
            y_m: g.y_m,
            heading_rad: g.heading_rad,
            speed_mps: g.speed_mps,
        }),
        torque_nm,
    }
}
