//! The sensor topics' publishers: the plant's (sensor link `direct`: all four; `bus`: none,
//! they go out as CAN frames and NMEA sentences) or the bridge's sensor gateway's (`bus`:
//! the IMU, the wheel speeds, the steering angle, decoded from the frames). The GNSS ingest
//! publishes the fix it reads off its serial line on its own.

use ddev_types::{
    GNSS, GnssFix, Header, IMU, ImuSample, STEERING_ANGLE, SteeringAngle, WHEEL_SPEED, WheelSpeeds,
};

use ddev_runtime::{IoxNode, LOCKSTEP_TIMEOUT, Pub, RuntimeError};

use crate::RunSpec;

/// The publisher of sensor topic `t` under `spec` when `yes`.
fn open_if<T: ddev_types::Message>(
    node: &IoxNode,
    spec: &RunSpec,
    yes: bool,
    t: &ddev_types::Topic<T>,
) -> Result<Option<Pub<T>>, RuntimeError> {
    yes.then(|| Pub::open(node, &spec.sensor_topic(t)))
        .transpose()
}

/// Which side publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorPublisher {
    Plant,
    Gateway,
}

/// The sensor topics one process publishes under a spec.
pub struct SensorPorts {
    imu: Option<Pub<ImuSample>>,
    wheels: Option<Pub<WheelSpeeds>>,
    steering: Option<Pub<SteeringAngle>>,
    gnss: Option<Pub<GnssFix>>,
}

impl SensorPorts {
    pub fn open(
        node: &IoxNode,
        spec: &RunSpec,
        who: SensorPublisher,
    ) -> Result<Self, RuntimeError> {
        let bus = spec.sensors_over_bus();
        // the plant: all of them without the bus
        let (on_bus, gnss) = match who {
            SensorPublisher::Plant => (!bus, !bus),
            SensorPublisher::Gateway => (bus, false),
        };
        Ok(Self {
            imu: open_if(node, spec, on_bus, &IMU)?,
            wheels: open_if(node, spec, on_bus, &WHEEL_SPEED)?,
            steering: open_if(node, spec, on_bus, &STEERING_ANGLE)?,
            gnss: open_if(node, spec, gnss, &GNSS)?,
        })
    }

    /// Lockstep start-up: the estimator reads the IMU (its trigger), or at least the GNSS.
    pub fn wait_for_readers(&self, spec: &RunSpec) -> Result<(), RuntimeError> {
        if let Some(p) = &self.imu {
            p.wait_for_subscribers(spec.subscribers_of(&IMU), LOCKSTEP_TIMEOUT)?;
        } else if let Some(p) = &self.gnss {
            p.wait_for_subscribers(spec.subscribers_of(&GNSS), LOCKSTEP_TIMEOUT)?;
        }
        Ok(())
    }

    /// What the sensors report of tick `header.seq`, on the topics this side publishes; the
    /// IMU last (the estimator's trigger). A silent IMU sends nothing in real time; in
    /// lockstep it sends `fresh = 0`, so that the run goes on deterministically.
    pub fn send(
        &self,
        header: Header,
        f: &ddev_vehicle::SensorFrame,
        lockstep: bool,
    ) -> Result<(), RuntimeError> {
        let m = ddev_types::sensors::sensors_to_wire(header, f);
        if let (Some(p), Some(w)) = (&self.wheels, m.wheels) {
            p.send(w)?;
        }
        if let (Some(p), Some(s)) = (&self.steering, m.steering) {
            p.send(s)?;
        }
        if let (Some(p), Some(g)) = (&self.gnss, m.gnss) {
            p.send(g)?;
        }
        if let Some(p) = &self.imu
            && (m.imu.fresh == 1 || lockstep)
        {
            p.send(m.imu)?;
        }
        Ok(())
    }
}
