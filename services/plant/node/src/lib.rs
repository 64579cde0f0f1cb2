//! The plant process (simulation) and the clock of the run: publishes vehicle state k, takes
//! the CAN frames of tick k, decodes them as the emulated inverters and steering ECU would,
//! and integrates to k + 1. Lockstep: it waits for all five frames of tick k. Realtime: it
//! ticks on an absolute periodic timer and applies what arrived by the next tick (zero-order
//! hold); frames of tick k not there by then are a deadline miss. Before each state it sends
//! the ECUs' feedback frames (actual torque, wheel speed, fault; the scenario's `[[faults]]`
//! make an inverter fail or fall silent). Writes its state trace.

pub mod checkpoint;
mod clock;
pub mod convert;
mod frames;
mod gnss_line;

use ddev_runtime::RuntimeError;
use ddev_stack::RunSpec;

use clock::{Next, PlantNode};

/// The plant process (`ddev node plant`, `ddev-plant`); its node gone, the run's prefix is
/// released if no other node uses it.
pub fn run(spec: &RunSpec) -> Result<(), RuntimeError> {
    let r = run_plant(spec);
    spec.release();
    r
}

fn run_plant(spec: &RunSpec) -> Result<(), RuntimeError> {
    ddev_runtime::telemetry::init_tracing();
    let mut plant = PlantNode::open(spec)?;
    ddev_runtime::ready("plant");
    let mut ended = Ok(());
    let first = match plant.wait_for_readers() {
        Ok(()) => plant.first_tick,
        // stopped before the first tick: a clean stop, reported as every stop is
        Err(e) if e.is_stop() => spec.tick_limit(),
        Err(e) => return Err(e),
    };
    for k in first..spec.tick_limit() {
        match plant.tick(k) {
            Ok(Next::Tick) => {}
            Ok(Next::Stop) => break, // SIGINT/SIGTERM
            Err(e) => {
                // e.g. a plant FMU that failed: the trace and counters of the ticks before stay
                ended = Err(e);
                break;
            }
        }
    }
    plant.finish();
    ended
}
