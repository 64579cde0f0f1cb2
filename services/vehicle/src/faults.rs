//! Actuator faults active at one moment, per wheel (FL, FR, RL, RR): what a scenario's
//! `[[faults]]` schedule yields (ddev-plant) and what the emulated inverters act on (ddev-can).

/// The faults of the vehicle side at one moment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ActuatorFaults {
    /// Inverter i has failed: its motor gives no torque and its feedback says Fault = 1.
    pub motor: [bool; 4],
    /// Inverter i sends no feedback (it still follows its commands).
    pub silent_inverter: [bool; 4],
    /// Inverter i receives its command frames with a bad CRC (damaged in transit).
    pub bad_crc: [bool; 4],
}
