//! The allocator process: state k and chassis demand k in, wheel torques k out (lockstep).

use ddev_allocator::{AllocationInput, AllocationStatus, Allocator, AllocatorConfig};
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{LOCKSTEP_TIMEOUT, Pub, RunSpec, Sub, create_node};
use ddev_types::{
    CHASSIS_DEMAND, ChassisDemand, SolverStatus, VEHICLE_STATE, VehicleState, WHEEL_TORQUE_CMD,
    WheelTorqueCmd,
};

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    let params = vehicle(spec)?;
    let cfg: AllocatorConfig = load(&spec.allocator)?;
    let allocator = Allocator::new(&params, cfg);
    let node = create_node("allocator", &spec.prefix)?;
    let state = Sub::<VehicleState>::open(&node, &VEHICLE_STATE)?;
    let demand = Sub::<ChassisDemand>::open(&node, &CHASSIS_DEMAND)?;
    let out = Pub::<WheelTorqueCmd>::open(&node, &WHEEL_TORQUE_CMD)?;
    ddev_runtime::ready("allocator");
    out.wait_for_subscribers(spec.subscribers(1), LOCKSTEP_TIMEOUT)?;
    for k in 0..spec.ticks {
        let s = state.wait_for(LOCKSTEP_TIMEOUT, |s| s.header.seq == k)?;
        let d = demand.wait_for(LOCKSTEP_TIMEOUT, |d| d.header.seq == k)?;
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
        out.send(WheelTorqueCmd {
            header: d.header,
            torque_nm: a.torque_nm,
            delta_rad: d.delta_rad,
            wheel_available_mask: 0x0F,
            status: status as u8,
            _pad: [0; 6],
        })?;
    }
    Ok(())
}
