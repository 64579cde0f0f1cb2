//! Wire messages of ddev-control.
//!
//! Every message is `#[repr(C)]`, `Copy`, [`ZeroCopySend`] and carries an explicit
//! `#[type_name("ddev.<Name>.v<N>")]`: bump `N` on any layout change so that iceoryx2
//! refuses a mismatched peer at start-up instead of misreading it.
//!
//! Wire conventions, which every message here follows:
//! - SI units with the unit in the field name (`vx_mps`, `torque_nm`, `delta_rad`);
//! - per-wheel arrays in the order FL, FR, RL, RR ([`Wheel`]);
//! - frame ISO 8855: x forward, y left, z up; positive yaw rate and steering turn left;
//! - every message starts with a [`Header`] (tick `seq`, simulated time, [`Trace`] stamps);
//! - every message has `validate()`: a subscriber rejects, counts and reports what fails.

pub mod codes;
pub mod counters;
mod debug;
mod header;
mod health;
mod messages;
mod nodes;
pub mod sensors;
mod state;
mod topics;
pub mod validate;

pub use counters::ExitCounter;
pub use ddev_vehicle::SolverStatus;
pub use debug::AmpcDebug;
pub use header::{Header, Stamp, Trace};
pub use health::{Health, NodeState};
pub use messages::{
    ActuatorStatus, CanFrame, ChassisDemand, Message, PayloadVisitor, PlantCheckpoint, SteeringCmd,
    VehicleState, WheelTorqueCmd, visit_payload,
};
pub use nodes::{NodeId, NotANode};
pub use sensors::{GnssFix, ImuSample, SteeringAngle, WheelSpeeds};
pub use topics::{
    ACTUATOR_STATUS, AMPC_DEBUG, CAN_BUS, CAN_FEEDBACK, CHASSIS_DEMAND, ESTIMATED_STATE, GNSS,
    GNSS_READ, HEALTH, IMU, PLANT_CHECKPOINT, RECORDED, STEERING_ANGLE, STEERING_CMD, TOPICS,
    Topic, TopicInfo, VEHICLE_STATE, WHEEL_SPEED, WHEEL_TORQUE_CMD, all_topics, find_topic,
    health_topic,
};
pub use validate::{Limits, ValidationError};

/// Wheel index into every per-wheel array: FL, FR, RL, RR.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Wheel {
    FrontLeft = 0,
    FrontRight = 1,
    RearLeft = 2,
    RearRight = 3,
}

impl Wheel {
    /// All four wheels in array order.
    pub const ALL: [Wheel; 4] = [
        Wheel::FrontLeft,
        Wheel::FrontRight,
        Wheel::RearLeft,
        Wheel::RearRight,
    ];
    /// Short name used in CSV headers and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Wheel::FrontLeft => "fl",
            Wheel::FrontRight => "fr",
            Wheel::RearLeft => "rl",
            Wheel::RearRight => "rr",
        }
    }
}
