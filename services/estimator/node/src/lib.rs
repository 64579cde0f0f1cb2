//! The estimator process: the sensors of tick k in (the IMU is the trigger; wheel speeds,
//! steering angle and GNSS beside it; the inverters' torque feedback from the bridge's
//! actuator status of tick k − 1), the estimated vehicle state k out
//! (`ddev/estimator/vehicle_state`), which the controllers read with
//! `state_source = "estimator"`. In real time a silent IMU is a deadline miss; the estimator
//! then steps on the other sensors alone (the estimate degrades, its flags say so).
//!
//! Sensor values are checked by the estimator core (counted per sensor: rejected, gated,
//! lost), not at the port: a NaN reading is the estimator's to reject and report.

mod stage;

use ddev_runtime::RuntimeError;
use ddev_stack::RunSpec;
pub use stage::EstimatorStage;

/// The estimator process (`ddev node estimator`, `ddev-estimator`).
pub fn run(spec: &RunSpec) -> Result<(), RuntimeError> {
    ddev_runtime::run_stage::<EstimatorStage>(spec)
}
