//! The allocator process: chassis demand k (the trigger) and state k in, wheel torques k out,
//! on the wheels the CAN bridge found available after its tick k − 1
//! (`ddev/can/actuator_status`; all four until the first status).

use ddev_allocator::{AllocationInput, AllocationStatus, Allocator, AllocatorConfig};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, Sub, create_node};
use ddev_types::{
    ACTUATOR_STATUS, ActuatorStatus, CHASSIS_DEMAND, ChassisDemand, SolverStatus, Stage,
    VehicleState, WHEEL_TORQUE_CMD, WheelTorqueCmd,
};

/// Bit i of a wheel mask → wheel i available.
fn available(mask: u8) -> [bool; 4] {
    [0, 1, 2, 3].map(|i| mask & (1 << i) != 0)
}

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let params = vehicle(spec)?;
    let cfg: AllocatorConfig = load(&spec.allocator)?;
    let allocator = Allocator::new(&params, cfg);
    let node = create_node("allocator", &spec.prefix)?;
    let state = Sub::<VehicleState>::open(&node, &spec.state_topic())?;
    let demand = Sub::<ChassisDemand>::open(&node, &CHASSIS_DEMAND)?;
    let actuators = Sub::<ActuatorStatus>::open(&node, &ACTUATOR_STATUS)?;
    let out = Pub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD)?;
    let mut mask = 0x0F;
    let mut mon = Monitor::open(&node, "allocator", spec)?;
    ddev_runtime::ready("allocator");
    out.wait_for_subscribers(spec.subscribers(1), LOCKSTEP_TIMEOUT)?;
    mon.run(&demand, Stage::AllocatorReceived, |mon, input| {
        let Input::Sample(d) = input else {
            return Ok(Flow::Continue);
        };
        let mut header = d.header;
        let Some(s) = mon.side(&state, header.seq)? else {
            return Ok(Flow::Continue);
        };
        if header.seq > 0 {
            // the bridge's status after its tick k − 1 (lockstep: exactly that one)
            if let Some(a) = mon.side_latest(&actuators, header.seq - 1)? {
                mask = a.available_mask;
            }
        }
        let a = allocator.allocate(&AllocationInput {
            fx_n: d.fx_n,
            mz_nm: d.mz_nm,
            wheel_load_n: allocator.wheel_loads_from_accel(s.ax_mps2, s.ay_mps2),
            mu: [s.mu; 4],
            available: available(mask),
        });
        let status = match a.status {
            AllocationStatus::Exact | AllocationStatus::Saturated => SolverStatus::Solved,
            AllocationStatus::InvalidInput(_) => SolverStatus::InvalidInput,
            AllocationStatus::SolverFailed => SolverStatus::NumericalError,
        };
        mon.set_status(status as u8, status != SolverStatus::Solved);
        header
            .trace
            .stamp(Stage::AllocatorPublished, monotonic_ns());
        out.send(WheelTorqueCmd {
            header,
            torque_nm: a.torque_nm,
            delta_rad: d.delta_rad,
            wheel_available_mask: mask,
            status: status as u8,
            _pad: [0; 6],
        })?;
        mon.publish_health(&header)?;
        Ok(spec.flow_after(header.seq))
    })?;
    mon.report(&[]);
    Ok(())
}
