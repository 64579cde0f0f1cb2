//! The one trait of every wire message: its header (tick, time, trace) and its range check.

use iceoryx2::prelude::*;

use super::*;
use crate::header::Header;
use crate::validate::ValidationError;

/// What every wire message offers a subscriber: its header (tick, time, trace) and its
/// range check.
pub trait Message:
    Copy
    + std::fmt::Debug
    + Send
    + ZeroCopySend
    + serde::Serialize
    + serde::de::DeserializeOwned
    + schemars::JsonSchema
    + 'static
{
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

/// Every wire message type, once: `$m!(T1, T2, …)`.
macro_rules! with_message_types {
    ($m:ident) => {
        $m!(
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
            crate::Health,
            crate::AmpcDebug
        );
    };
}
with_message_types!(message);

/// Something to do with a topic's payload type, whichever it is: `ddev echo`, `ddev hz` and
/// the MCAP recorder subscribe by topic name through it (see [`visit_payload`]).
pub trait PayloadVisitor {
    type Out;
    fn visit<T: Message>(self, topic: crate::Topic<T>) -> Self::Out;
}

/// Call `v` with the payload type of `topic` (`None`: no message type has its type name).
pub fn visit_payload<V: PayloadVisitor>(topic: &crate::TopicInfo, v: V) -> Option<V::Out> {
    macro_rules! by_type_name {
        ($($t:ty),*) => {$(
            if let Some(typed) = crate::Topic::<$t>::checked(*topic) {
                return Some(v.visit::<$t>(typed));
            }
        )*};
    }
    with_message_types!(by_type_name);
    None
}
