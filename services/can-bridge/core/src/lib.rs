//! The CAN layer's functional core: the DBC layout parsed at start-up ([`dbc`]), the vehicle
//! bus messages encoded through it ([`codec`]), end-to-end protection ([`e2e`]: alive counter
//! and CRC-8 SAE J1850), the bridge's safety rules ([`bridge`]), its view of the actuators
//! from their feedback frames ([`feedback`]), the sensors' frames ([`sensors`]), both ends of
//! the bus ([`bus`]), the bridge's side of a tick composed once ([`side`]) and candump logs
//! ([`candump`]). No I/O: the bridge node owns the SocketCAN, virtual-bus and log backends.

pub mod bridge;
pub mod bus;
pub mod candump;
pub mod codec;
pub mod dbc;
pub mod e2e;
pub mod feedback;
pub mod sensors;
pub mod side;

pub use bridge::{Bridge, BridgeCommand, BridgeConfig, BridgeFile, BridgeOutput, Rejection};
pub use bus::{BridgeTx, EcuFaults, Ecus, FeedbackFrames, TickFrames};
pub use codec::{CommandKind, DDEV_DBC, Frame, VehicleCodec};
pub use dbc::{DbcLoadError, Layout};
pub use feedback::{ActuatorStatus, FeedbackCounters, FeedbackMonitor, wheel_mask};
pub use sensors::{MessageCounters, SensorCodec, SensorEcus, SensorGateway, wheel_speeds_sent};
pub use side::{BridgeSide, BridgeTick};
