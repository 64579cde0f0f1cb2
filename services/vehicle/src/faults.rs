//! Actuator faults active at one moment, per wheel (FL, FR, RL, RR) and of the steering: what a
//! scenario's `[[faults]]` schedule yields (ddev-plant) and what the emulated inverters and
//! steering ECU act on (ddev-can).

/// The faults of the vehicle side at one moment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ActuatorFaults {
    /// Inverter i has failed: its motor gives no torque and its feedback says Fault = 1.
    pub motor: [bool; 4],
    /// Inverter i sends no feedback (it still follows its commands).
    pub silent_inverter: [bool; 4],
    /// Inverter i receives its command frames with a bad CRC (damaged in transit).
    pub bad_crc: [bool; 4],
    /// The steering actuator's failure, if any.
    pub steering: Option<SteeringFailure>,
}

/// How the steering fails (what the steering-failure fallback of the DYC must survive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SteeringFailure {
    /// The actuator jams at the angle it had: commands are ignored; the ECU reports Fault = 1
    /// with the (frozen) angle.
    Stuck,
    /// The actuator loses its torque: the front wheels castor to where their aligning moment
    /// vanishes (zero front slip angle); the ECU reports Fault = 1 with the angle.
    Free,
    /// The ECU goes silent: no feedback frames, commands ignored, the (self-locking) actuator
    /// holds its angle.
    Silent,
}
