//! The sensors' wire form and back: the sensor messages, what the plant sends of a
//! [`SensorFrame`] and what the estimator steps on, in one place.

use ddev_vehicle::sensors::{
    GnssReading, ImuReading, SensorFrame, SteeringReading, WheelSpeedReading,
};
use iceoryx2::prelude::*;

use crate::Header;
use crate::messages::flag;
use crate::validate::ValidationError;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The IMU at tick k (`ddev/sensors/imu`): body-frame accelerations at the CG, yaw rate.
/// The sensor messages carry raw readings: their values are checked, counted and rejected
/// by the estimator (per sensor), not here.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.ImuSample.v1")]
#[repr(C)]
pub struct ImuSample {
    pub header: Header,
    /// The tick's instant, s (the estimator's clock, exactly as the plant has it).
    pub t_s: f64,
    pub ax_mps2: f64,
    pub ay_mps2: f64,
    pub yaw_rate_radps: f64,
    /// 0: the IMU delivered nothing this tick (a lockstep run's form of a stopped IMU; in
    /// real time a stopped IMU sends nothing).
    pub fresh: u8,
    #[serde(skip)]
    pub _pad: [u8; 7],
}

impl ImuSample {
    pub fn validate(&self) -> Result<(), ValidationError> {
        flag("fresh", self.fresh)
    }
}

/// The four wheel-speed sensors at tick k (`ddev/sensors/wheel_speed`), rad/s.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.WheelSpeeds.v1")]
#[repr(C)]
pub struct WheelSpeeds {
    pub header: Header,
    pub omega_radps: [f64; 4],
}

impl WheelSpeeds {
    pub fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

/// The steering-angle sensor at tick k (`ddev/sensors/steering`), road-wheel angle.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.SteeringAngle.v1")]
#[repr(C)]
pub struct SteeringAngle {
    pub header: Header,
    pub delta_rad: f64,
}

impl SteeringAngle {
    pub fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }
}

/// A GNSS fix delivered at tick k (`ddev/sensors/gnss`), describing the vehicle at
/// `measured_s` (earlier: the receiver's latency).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.GnssFix.v1")]
#[repr(C)]
pub struct GnssFix {
    pub header: Header,
    pub measured_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
}

impl GnssFix {
    pub fn validate(&self) -> Result<(), ValidationError> {
        Ok(())
    }

    /// The fix `g` as delivered at tick `header.seq`.
    pub fn new(header: Header, g: &GnssReading) -> Self {
        Self {
            header,
            measured_s: g.measured_s,
            x_m: g.x_m,
            y_m: g.y_m,
            heading_rad: g.heading_rad,
            speed_mps: g.speed_mps,
        }
    }
}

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
        gnss: f.gnss.map(|g| GnssFix::new(header, &g)),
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
