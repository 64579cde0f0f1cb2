//! The one trait of every wire message: its header (tick, time, trace) and its range check.

use iceoryx2::prelude::*;

use super::*;
use crate::header::Header;
use crate::validate::ValidationError;

/// What every wire message offers a subscriber: its header (tick, time, trace) and its
/// range check.
pub trait Message: Copy + std::fmt::Debug + ZeroCopySend + 'static {
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
    fn check(&self) -> Result<(), ValidationError>;
}

macro_rules! message {
    ($($t:ty),*) => {$(
        impl Message for $t {
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
            fn check(&self) -> Result<(), ValidationError> {
                self.validate()
            }
        }
    )*};
}
message!(
    VehicleState,
    SteeringCmd,
    ChassisDemand,
    WheelTorqueCmd,
    CanFrame,
    ActuatorStatus,
    PlantCheckpoint,
    crate::ImuSample,
    crate::WheelSpeeds,
    crate::SteeringAngle,
    crate::GnssFix,
    crate::Health
);
