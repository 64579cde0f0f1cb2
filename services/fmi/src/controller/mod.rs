//! The controller stack as an FMU model: the AMPC, DYC, speed loop and allocator cores
//! ([`ddev_sim::ControlStack`], the code `ddev sim` runs), one control tick per
//! `fmi2DoStep` on the inputs as set; the outputs are that tick's commands.

use std::path::Path;

use ddev_allocator::{AllocationStatus, AllocatorConfig};
use ddev_ampc::MpcConfig;
use ddev_dyc::DycConfig;
use ddev_sim::{ActuatorView, ControlStack, StackConfig};
use ddev_types::{Header, ValidationError, VehicleState};
use ddev_vehicle::{SolverStatus, State, Validity};

use crate::instance::{FmuError, Model, Stepped, resource};
use crate::table::Var;

mod io;
pub use io::{Io, Outputs, Params, RESOURCE_FILES, VARS};

/// The controllers, built at initialisation.
pub struct Controller {
    stack: ControlStack,
    period_s: f64,
}

impl Model for Controller {
    type Io = Io;
    const KIND: &'static str = "ddev controller fmu";

    fn vars() -> &'static [Var<Io>] {
        VARS
    }

    fn build(io: &mut Io, resources: &Path) -> Result<Self, FmuError> {
        let p = &io.params;
        if !(p.period_s > 0.001 && p.period_s <= 0.1) {
            return Err(FmuError::Period(p.period_s));
        }
        let file = |name: &str| resource(resources, name);
        let params = ddev_config::load_toml(&file(&p.vehicle_file))?;
        let mut mpc: MpcConfig = ddev_config::load_toml(&file(&p.mpc_file))?;
        let dyc: DycConfig = ddev_config::load_toml(&file(&p.dyc_file))?;
        let allocator: AllocatorConfig = ddev_config::load_toml(&file(&p.allocator_file))?;
        let scenario: ddev_plant::Scenario = ddev_config::load_toml(&file(&p.scenario_file))?;
        // as in `ddev sim`: no wall-clock limit, so a step is a pure function of its inputs
        mpc.time_limit_fraction = 0.0;
        let stack = ControlStack::new(StackConfig {
            params,
            mpc,
            dyc,
            allocator,
            path: scenario.build_path(),
            speed: scenario.speed,
            dyc_enabled: p.dyc_enabled,
            period_s: p.period_s,
        })?;
        Ok(Self {
            stack,
            period_s: p.period_s,
        })
    }

    fn step(&mut self, io: &mut Io, t_s: f64, h_s: f64) -> Result<Stepped, FmuError> {
        let period = self.period_s;
        // NaN fails the check too
        if (h_s - period).abs().partial_cmp(&(1e-9 * period)) != Some(std::cmp::Ordering::Less) {
            return Err(FmuError::Step {
                h: h_s,
                rule: format!(
                    "this FMU runs one control tick per step, of control_period_s = {period} s"
                ),
            });
        }
        let out = &mut io.out;
        let state = match state_of(&io.state, io.validity, io.sensors_lost, t_s) {
            Ok(s) => s,
            Err(reason) => {
                // bad input never reaches a motor: zero torque, the last angle held
                out.torque_cmd_nm = [0.0; 4];
                out.fx_n = 0.0;
                out.mz_nm = 0.0;
                out.dyc_active = false;
                out.ampc_status = SolverStatus::InvalidInput as i32;
                out.allocation_status = 2;
                out.inputs_rejected = out.inputs_rejected.saturating_add(1);
                return Ok(Stepped::InputRejected(reason));
            }
        };
        let view = ActuatorView {
            available: io.available,
            steering_failed: io.steering_failed,
        };
        let o = self.stack.step(&state, state.mu, view);
        out.delta_cmd_rad = o.ampc.delta_rad;
        out.torque_cmd_nm = o.allocation.torque_nm;
        out.fx_n = o.dyc.fx_n;
        out.mz_nm = o.dyc.mz_nm;
        out.yaw_rate_ref_radps = o.dyc.yaw_rate_ref_radps;
        out.target_speed_mps = o.target_speed_mps;
        out.lateral_error_m = o.ampc.lateral_error_m;
        out.heading_error_rad = o.ampc.heading_error_rad;
        out.ampc_status = o.ampc.status as i32;
        out.ampc_iterations = i32::try_from(o.ampc.iterations).unwrap_or(i32::MAX);
        out.allocation_status = allocation_code(o.allocation.status);
        out.dyc_active = o.dyc.active;
        out.steering_fallback = o.dyc.steering_fallback;
        Ok(Stepped::Done)
    }
}

/// The state the controllers read, checked as the nodes check `VehicleState` at their
/// boundary (`VehicleState::validate`).
fn state_of(s: &State, validity: i32, lost: i32, t_s: f64) -> Result<State, ValidationError> {
    let bits = |field: &'static str, v: i32| {
        u8::try_from(v).map_err(|_| ValidationError::Invalid {
            field,
            reason: "a bit set of 0..255",
        })
    };
    let s = State {
        t_s,
        validity: Validity(bits("validity", validity)?),
        sensors_lost: bits("sensors_lost", lost)?,
        ..*s
    };
    VehicleState::new(Header::default(), s).validate()?;
    Ok(s)
}

/// `allocation_status`'s code (see its description).
fn allocation_code(s: AllocationStatus) -> i32 {
    match s {
        AllocationStatus::Exact => 0,
        AllocationStatus::Saturated => 1,
        AllocationStatus::InvalidInput(_) => 2,
        AllocationStatus::SolverFailed => 3,
    }
}
