//! The allocator process: chassis demand k (the trigger) and state k in, wheel torques k out.

use ddev_allocator::{AllocationInput, AllocationStatus, Allocator, AllocatorConfig};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, Sub, create_node};
use ddev_types::{
    CHASSIS_DEMAND, ChassisDemand, SolverStatus, Stage, VEHICLE_STATE, VehicleState,
    WHEEL_TORQUE_CMD, WheelTorqueCmd,
};

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let params = vehicle(spec)?;
    let cfg: AllocatorConfig = load(&spec.allocator)?;
    let allocator = Allocator::new(&params, cfg);
    let node = create_node("allocator", &spec.prefix)?;
    let state = Sub::<VehicleState>::open(&node, &VEHICLE_STATE)?;
    let demand = Sub::<ChassisDemand>::open(&node, &CHASSIS_DEMAND)?;
    let out = Pub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD)?;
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
        let a = allocator.allocate(&AllocationInput {
            fx_n: d.fx_n,
            mz_nm: d.mz_nm,
            wheel_load_n: allocator.wheel_loads_from_accel(s.ax_mps2, s.ay_mps2),
            mu: [s.mu; 4],
            available: [true; 4],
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
            wheel_available_mask: 0x0F,
            status: status as u8,
            _pad: [0; 6],
        })?;
        mon.publish_health(&header)?;
        Ok(spec.flow_after(header.seq))
    })?;
    mon.report(&[]);
    Ok(())
}
