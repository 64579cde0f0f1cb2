//! The AMPC process: vehicle state k in (the trigger), steering command k out (either clock).

pub mod convert;
mod garbage;
mod stage;

use ddev_runtime::RuntimeError;
use ddev_stack::RunSpec;
pub use stage::AmpcStage;

/// The AMPC process (`ddev node ampc`, `ddev-ampc`).
pub fn run(spec: &RunSpec) -> Result<(), RuntimeError> {
    ddev_runtime::run_stage::<AmpcStage>(spec)
}
