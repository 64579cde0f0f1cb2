//! The DYC process: steering command k (the trigger) and state k in, chassis demand k out.

pub mod convert;
mod stage;

use ddev_runtime::RuntimeError;
use ddev_stack::RunSpec;
pub use stage::DycStage;

/// The DYC process (`ddev node dyc`, `ddev-dyc`).
pub fn run(spec: &RunSpec) -> Result<(), RuntimeError> {
    ddev_runtime::run_stage::<DycStage>(spec)
}
