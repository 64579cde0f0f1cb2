//! Wire ↔ core, in one place.

use ddev_types::{Header, SolverStatus, WheelTorqueCmd};

/// The wheel torques the allocator node sends: the four torques, the AMPC's δ passed on, the
/// wheels it allocated over (bit i = wheel i) and its solver's status.
pub fn to_wire(
    header: Header,
    torque_nm: [f64; 4],
    delta_rad: f64,
    wheel_available_mask: u8,
    status: SolverStatus,
) -> WheelTorqueCmd {
    WheelTorqueCmd {
        header,
        torque_nm,
        delta_rad,
        wheel_available_mask,
        status: status as u8,
        _pad: [0; 6],
    }
}
