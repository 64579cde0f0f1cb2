//! The allocator process: chassis demand k (the trigger) and state k in, wheel torques k out,
//! on the wheels the CAN bridge found available after its tick k − 1
//! (`ddev/can/actuator_status`; all four until the first status).

pub mod convert;
mod stage;

use ddev_runtime::RuntimeError;
use ddev_stack::RunSpec;
pub use stage::AllocatorStage;

/// The allocator process (`ddev node allocator`, `ddev-allocator`).
pub fn run(spec: &RunSpec) -> Result<(), RuntimeError> {
    ddev_runtime::run_stage::<AllocatorStage>(spec)
}
