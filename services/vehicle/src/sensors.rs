//! What the vehicle's sensors report in one control tick: the readings the sensor model of
//! the simulation produces (ddev-plant) and the state estimator fuses (ddev-estimator).
//! Units and frames as on the wire (ISO 8855, SI, FL FR RL RR).

/// The inertial measurement unit at the CG: body-frame accelerations and yaw rate.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuReading {
    pub ax_mps2: f64,
    pub ay_mps2: f64,
    pub yaw_rate_radps: f64,
}

/// The four wheel-speed sensors (ABS tone wheels), rad/s.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WheelSpeedReading {
    pub omega_radps: [f64; 4],
}

/// The steering-angle sensor, as a front road-wheel angle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SteeringReading {
    pub delta_rad: f64,
}

/// A GNSS fix (dual antenna: position, heading and speed over ground). It describes the
/// vehicle at `measured_s`, which is earlier than the tick that delivers it (the receiver's
/// latency).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GnssReading {
    pub measured_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub speed_mps: f64,
}

/// Every reading that arrived in one tick; `None`: nothing new from that sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorFrame {
    pub t_s: f64,
    pub imu: Option<ImuReading>,
    pub wheels: Option<WheelSpeedReading>,
    pub steering: Option<SteeringReading>,
    pub gnss: Option<GnssReading>,
    /// Hub-motor torques from the inverters' CAN feedback (the bridge's last valid frames).
    pub torque_nm: Option<[f64; 4]>,
}
