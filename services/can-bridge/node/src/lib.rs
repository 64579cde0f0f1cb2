//! The CAN bridge process: wheel torques k in, the five command frames of tick k out on the
//! topology's CAN backend (virtual bus or SocketCAN), logged in candump -L format. The safety
//! rules and the DBC encoding are ddev-can's. When no valid command arrives by the deadline
//! (realtime), the bridge still sends that tick's frames: held, then zero torque once stale.
//! It measures every cycle's per-hop latency from the trace stamps and, in realtime, names
//! the hop of every cycle over budget. Each tick it first reads the ECUs' feedback frames
//! (E2E-checked, with its own timeout per ECU), zeroes the wheels it finds faulted or silent,
//! and publishes what it found (`ddev/can/actuator_status`) for the allocator's next tick.
//! With the sensors on the bus, its sensor gateway (a thread beside the command loop) decodes
//! the IMU's, the steering-angle sensor's and the inverters' wheel-speed frames and publishes
//! the sensor topics for the estimator.

mod gateway;
mod stage;

use ddev_runtime::RuntimeError;
use ddev_stack::RunSpec;
pub use stage::BridgeStage;

/// The CAN bridge process (`ddev node can-bridge`, `ddev-can-bridge`).
pub fn run(spec: &RunSpec) -> Result<(), RuntimeError> {
    ddev_runtime::run_stage::<BridgeStage>(spec)
}
