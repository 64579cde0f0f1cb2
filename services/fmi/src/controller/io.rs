//! The controller FMU's variables: the vehicle state and actuator status in, the parameters,
//! the commands out (value reference = index in [`VARS`]).

use ddev_vehicle::{State, Validity};

use ddev_vehicle::columns::{
    AX_MPS2, AY_MPS2, BETA_RAD, BETA_RATE_RADPS, BETA_STD_RAD, DELTA_RAD, DISTANCE_M, MU,
    POSITION_STD_M, VX_MPS, VX_STD_MPS, VY_MPS, WHEEL_LOAD_N, WHEEL_SPEED_RADPS, X_M, Y_M, YAW_RAD,
    YAW_RATE_RADPS, YAW_STD_RAD,
};

use crate::table::Var;
use ddev_fmi_host::{state_var, var};

/// Everything a master can read or write: the inputs of the next step, the parameters fixed
/// at initialisation and the outputs of the last step.
#[derive(Debug, Clone, PartialEq)]
pub struct Io {
    /// The vehicle state the controllers read (`t_s` is the step's communication point).
    pub state: State,
    pub validity: i32,
    pub sensors_lost: i32,
    pub available: [bool; 4],
    pub steering_failed: bool,
    pub params: Params,
    pub out: Outputs,
}

/// Fixed at initialisation; the files are read from the FMU's `resources/` (relative paths)
/// or from where they point (absolute paths).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub dyc_enabled: bool,
    pub period_s: f64,
    pub vehicle_file: String,
    pub mpc_file: String,
    pub dyc_file: String,
    pub allocator_file: String,
    pub scenario_file: String,
}

/// The commands of the last step and what produced them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Outputs {
    pub delta_cmd_rad: f64,
    pub torque_cmd_nm: [f64; 4],
    pub fx_n: f64,
    pub mz_nm: f64,
    pub yaw_rate_ref_radps: f64,
    pub target_speed_mps: f64,
    pub lateral_error_m: f64,
    pub heading_error_rad: f64,
    pub ampc_status: i32,
    pub ampc_iterations: i32,
    pub allocation_status: i32,
    pub inputs_rejected: i32,
    pub dyc_active: bool,
    pub steering_fallback: bool,
}

/// The resource file names `ddev export-fmu` writes (the file parameters' start values).
pub const RESOURCE_FILES: [&str; 5] = [
    "vehicle.toml",
    "mpc.toml",
    "dyc.toml",
    "allocator.toml",
    "scenario.toml",
];

impl Default for Io {
    fn default() -> Self {
        let [vehicle, mpc, dyc, allocator, scenario] = RESOURCE_FILES.map(String::from);
        Self {
            state: State {
                validity: Validity::ALL,
                ..State::default()
            },
            validity: i32::from(Validity::ALL.0),
            sensors_lost: 0,
            available: [true; 4],
            steering_failed: false,
            params: Params {
                dyc_enabled: true,
                period_s: 0.01,
                vehicle_file: vehicle,
                mpc_file: mpc,
                dyc_file: dyc,
                allocator_file: allocator,
                scenario_file: scenario,
            },
            out: Outputs::default(),
        }
    }
}

/// Every variable, value reference = index.
#[rustfmt::skip]
pub const VARS: &[Var<Io>] = &[
    // inputs: the vehicle state (`ddev_vehicle::State`, as `VehicleState` carries it)
    state_var!(Input, X_M, |io| io.state),
    state_var!(Input, Y_M, |io| io.state),
    state_var!(Input, YAW_RAD, |io| io.state,
        "yaw angle ψ"),
    state_var!(Input, VX_MPS, |io| io.state),
    state_var!(Input, VY_MPS, |io| io.state),
    state_var!(Input, YAW_RATE_RADPS, |io| io.state),
    state_var!(Input, BETA_RAD, |io| io.state,
        "sideslip at the CG, atan(vy/vx)"),
    state_var!(Input, BETA_RATE_RADPS, |io| io.state),
    state_var!(Input, AX_MPS2, |io| io.state),
    state_var!(Input, AY_MPS2, |io| io.state),
    state_var!(Input, DELTA_RAD, |io| io.state),
    state_var!(Input, WHEEL_SPEED_RADPS[0], |io| io.state),
    state_var!(Input, WHEEL_SPEED_RADPS[1], |io| io.state),
    state_var!(Input, WHEEL_SPEED_RADPS[2], |io| io.state),
    state_var!(Input, WHEEL_SPEED_RADPS[3], |io| io.state),
    state_var!(Input, WHEEL_LOAD_N[0], |io| io.state),
    state_var!(Input, WHEEL_LOAD_N[1], |io| io.state),
    state_var!(Input, WHEEL_LOAD_N[2], |io| io.state),
    state_var!(Input, WHEEL_LOAD_N[3], |io| io.state),
    state_var!(Input, MU, |io| io.state,
        "road friction coefficient the controllers assume"),
    state_var!(Input, DISTANCE_M, |io| io.state,
        "distance travelled (the speed profile's abscissa)"),
    state_var!(Input, VX_STD_MPS, |io| io.state),
    state_var!(Input, BETA_STD_RAD, |io| io.state),
    state_var!(Input, YAW_STD_RAD, |io| io.state),
    state_var!(Input, POSITION_STD_M, |io| io.state),
    var!(Integer, "validity", Input, "", |io| io.validity,
        "valid parts of the state, bits: 1 vx, 2 lateral (vy, beta, yaw rate), 4 yaw, 8 position"),
    var!(Integer, "sensors_lost", Input, "", |io| io.sensors_lost,
        "sensors the estimator has lost, bits 0..4 (0: none)"),
    // inputs: what the CAN bridge knows of the actuators after the previous step
    var!(Boolean, "wheel_available[1]", Input, "", |io| io.available[0],
        "front left motor may be used"),
    var!(Boolean, "wheel_available[2]", Input, "", |io| io.available[1],
        "front right motor may be used"),
    var!(Boolean, "wheel_available[3]", Input, "", |io| io.available[2],
        "rear left motor may be used"),
    var!(Boolean, "wheel_available[4]", Input, "", |io| io.available[3],
        "rear right motor may be used"),
    var!(Boolean, "steering_failed", Input, "", |io| io.steering_failed,
        "the steering actuator reports a failure (DYC tracks the path by yaw moment)"),
    // parameters
    var!(Boolean, "dyc_enabled", Parameter, "", |io| io.params.dyc_enabled,
        "LQR direct yaw moment control acts (the lower layer's Mz)"),
    var!(Real, "control_period_s", Parameter, "s", |io| io.params.period_s,
        "control tick; the communication step must equal it"),
    var!(String, "vehicle_file", Parameter, "", |io| io.params.vehicle_file,
        "vehicle parameters (TOML), relative to resources/"),
    var!(String, "mpc_file", Parameter, "", |io| io.params.mpc_file,
        "AMPC / LTV-MPC configuration (TOML), relative to resources/"),
    var!(String, "dyc_file", Parameter, "", |io| io.params.dyc_file,
        "DYC configuration (TOML), relative to resources/"),
    var!(String, "allocator_file", Parameter, "", |io| io.params.allocator_file,
        "torque allocator configuration (TOML), relative to resources/"),
    var!(String, "scenario_file", Parameter, "", |io| io.params.scenario_file,
        "the path tracked and the speed profile (scenario TOML), relative to resources/"),
    // outputs: the commands of the step
    var!(Real, "delta_cmd_rad", Output, "rad", |io| io.out.delta_cmd_rad,
        "front road-wheel angle command (AMPC, eqs. 7-18)"),
    var!(Real, "torque_cmd_nm[1]", Output, "N.m", |io| io.out.torque_cmd_nm[0],
        "wheel torque command, front left (allocation, eqs. 30-33)"),
    var!(Real, "torque_cmd_nm[2]", Output, "N.m", |io| io.out.torque_cmd_nm[1],
        "wheel torque command, front right"),
    var!(Real, "torque_cmd_nm[3]", Output, "N.m", |io| io.out.torque_cmd_nm[2],
        "wheel torque command, rear left"),
    var!(Real, "torque_cmd_nm[4]", Output, "N.m", |io| io.out.torque_cmd_nm[3],
        "wheel torque command, rear right"),
    var!(Real, "fx_n", Output, "N", |io| io.out.fx_n,
        "total longitudinal force demand (speed loop)"),
    var!(Real, "mz_nm", Output, "N.m", |io| io.out.mz_nm,
        "direct yaw moment demand (LQR DYC, eqs. 25-28)"),
    var!(Real, "yaw_rate_ref_radps", Output, "rad/s", |io| io.out.yaw_rate_ref_radps,
        "reference yaw rate (eq. 24)"),
    var!(Real, "target_speed_mps", Output, "m/s", |io| io.out.target_speed_mps,
        "the speed loop's target"),
    var!(Real, "lateral_error_m", Output, "m", |io| io.out.lateral_error_m,
        "offset from the path (positive: left)"),
    var!(Real, "heading_error_rad", Output, "rad", |io| io.out.heading_error_rad,
        "heading error to the path"),
    var!(Integer, "ampc_status", Output, "", |io| io.out.ampc_status,
        "AMPC QP outcome: 0 not run, 1 solved, 2 almost solved, 3 max iterations, 4 time limit, 5 primal infeasible, 6 dual infeasible, 7 numerical error, 8 invalid input, 9 below the lowest speed"),
    var!(Integer, "ampc_iterations", Output, "", |io| io.out.ampc_iterations,
        "AMPC QP iterations of the step"),
    var!(Integer, "allocation_status", Output, "", |io| io.out.allocation_status,
        "allocation outcome: 0 demand met, 1 saturated (Mz first), 2 input rejected (zero torque), 3 solver failed (zero torque)"),
    var!(Integer, "inputs_rejected", Output, "", |io| io.out.inputs_rejected,
        "steps whose inputs failed validation so far (those steps command zero torque and hold the angle)"),
    var!(Boolean, "dyc_active", Output, "", |io| io.out.dyc_active,
        "the direct yaw moment acts (the activation rule of eq. 19)"),
    var!(Boolean, "steering_fallback", Output, "", |io| io.out.steering_fallback,
        "the DYC tracks the path by yaw moment (steering failed)"),
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::Access;

    #[test]
    fn names_are_unique_and_every_variable_reads_back_what_was_written() {
        let mut names: Vec<_> = VARS.iter().map(|v| v.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), VARS.len());
        let mut io = Io::default();
        for (i, v) in VARS.iter().enumerate() {
            let x = i as f64 + 0.5;
            match v.access {
                Access::Real(f) => *f(&mut io) = x,
                Access::Integer(f) => *f(&mut io) = i as i32,
                Access::Boolean(f) => *f(&mut io) = i % 2 == 0,
                Access::String(f) => *f(&mut io) = format!("f{i}"),
            }
        }
        // no two variables share a place: each still holds its own value
        for (i, v) in VARS.iter().enumerate() {
            match v.access {
                Access::Real(f) => assert_eq!(*f(&mut io), i as f64 + 0.5, "{}", v.name),
                Access::Integer(f) => assert_eq!(*f(&mut io), i as i32, "{}", v.name),
                Access::Boolean(f) => assert_eq!(*f(&mut io), i % 2 == 0, "{}", v.name),
                Access::String(f) => assert_eq!(*f(&mut io), format!("f{i}"), "{}", v.name),
            }
        }
    }

    #[test]
    fn the_guid_is_a_braced_uuid_and_stable() {
        use crate::table::guid;
        let g = guid("ddev controller fmu", VARS);
        assert_eq!(g.len(), 38, "{g}");
        assert!(g.starts_with('{') && g.ends_with('}'));
        assert_eq!(g, guid("ddev controller fmu", VARS));
        assert_ne!(g, guid("another kind", VARS));
    }
}
