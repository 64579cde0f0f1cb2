//! The simulated sensors' topics (with `state_source = "estimator"`).

use ddev_runtime::Pub;
use ddev_runtime::RuntimeError;
use ddev_types::{
    GNSS, GnssFix, Header, IMU, ImuSample, STEERING_ANGLE, SteeringAngle, WHEEL_SPEED, WheelSpeeds,
};

/// The simulated sensors' topics (with `state_source = "estimator"`).
pub struct SensorPorts {
    pub imu: Pub<ImuSample>,
    wheels: Pub<WheelSpeeds>,
    steering: Pub<SteeringAngle>,
    gnss: Pub<GnssFix>,
}

impl SensorPorts {
    pub fn open(node: &ddev_runtime::IoxNode) -> Result<Self, RuntimeError> {
        Ok(Self {
            imu: Pub::open(node, &IMU)?,
            wheels: Pub::open(node, &WHEEL_SPEED)?,
            steering: Pub::open(node, &STEERING_ANGLE)?,
            gnss: Pub::open(node, &GNSS)?,
        })
    }

    /// What the sensors report of tick `header.seq`; the IMU last (the estimator's trigger).
    /// A silent IMU sends nothing in real time; in lockstep it sends `fresh = 0`, so that
    /// the run goes on deterministically.
    pub fn send(
        &self,
        header: Header,
        f: &ddev_vehicle::SensorFrame,
        lockstep: bool,
    ) -> Result<(), RuntimeError> {
        let m = ddev_types::sensors::sensors_to_wire(header, f);
        if let Some(w) = m.wheels {
            self.wheels.send(w)?;
        }
        if let Some(s) = m.steering {
            self.steering.send(s)?;
        }
        if let Some(g) = m.gnss {
            self.gnss.send(g)?;
        }
        if m.imu.fresh == 1 || lockstep {
            self.imu.send(m.imu)?;
        }
        Ok(())
    }
}
