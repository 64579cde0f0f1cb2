//! The wire form of the one vehicle state: [`ddev_vehicle::State`] under a message header,
//! sent as it is (no field is copied by hand anywhere).

use ddev_vehicle::State;

use crate::{Header, VehicleState};

impl VehicleState {
    /// `state` as it goes on the wire under `header`.
    pub fn new(header: Header, state: State) -> Self {
        Self { header, state }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    /// The layout the wire's type name (`ddev.VehicleState.v4`) stands for: a change to
    /// `State` that moves a byte must bump the name, so peers of two builds refuse each other.
    #[test]
    fn state_layout_is_the_wire_layout() {
        assert_eq!(size_of::<State>(), 22 * 8 + 8 + 4 * 8);
        assert_eq!(align_of::<State>(), 8);
        assert_eq!(offset_of!(State, validity), 22 * 8);
        assert_eq!(offset_of!(State, vx_std_mps), 23 * 8);
        assert_eq!(offset_of!(VehicleState, state), size_of::<Header>());
        assert_eq!(
            size_of::<VehicleState>(),
            size_of::<Header>() + size_of::<State>()
        );
    }
}
