//! The plant FMU's variables: the decoded commands in, the vehicle state and the wheels out
//! (value reference = index in [`VARS`]). Output names equal the controller FMU's input
//! names where they are the same quantity, so a master can connect the two by name.

use ddev_plant::{Commands, PlantOutputs};

use ddev_vehicle::columns::{
    AX_MPS2, AY_MPS2, BETA_RAD, BETA_RATE_RADPS, DELTA_RAD, DISTANCE_M, MU, T_S, VX_MPS, VY_MPS,
    WHEEL_LOAD_N, WHEEL_SPEED_RADPS, X_M, Y_M, YAW_RAD, YAW_RATE_RADPS,
};

use crate::table::Var;
use crate::{state_var, var};

/// Everything a master can read or write.
#[derive(Debug, Clone, PartialEq)]
pub struct Io {
    /// The commands of the next step.
    pub u: Commands,
    pub params: Params,
    /// After the last step: the plant's outputs with the commands it held.
    pub out: PlantOutputs,
    pub rejected: i32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub vehicle_file: String,
    pub scenario_file: String,
}

/// The resource file names `ddev export-fmu --plant` writes.
pub const RESOURCE_FILES: [&str; 2] = ["vehicle.toml", "scenario.toml"];

impl Default for Io {
    fn default() -> Self {
        let [vehicle, scenario] = RESOURCE_FILES.map(String::from);
        Self {
            u: Commands::default(),
            params: Params {
                vehicle_file: vehicle,
                scenario_file: scenario,
            },
            out: PlantOutputs::default(),
            rejected: 0,
        }
    }
}

/// Every variable, value reference = index.
#[rustfmt::skip]
pub const VARS: &[Var<Io>] = &[
    // inputs: the commands as the actuators decoded them
    var!(Real, "torque_cmd_nm[1]", Input, "N.m", |io| io.u.torque_nm[0],
        "hub-motor torque command, front left"),
    var!(Real, "torque_cmd_nm[2]", Input, "N.m", |io| io.u.torque_nm[1],
        "hub-motor torque command, front right"),
    var!(Real, "torque_cmd_nm[3]", Input, "N.m", |io| io.u.torque_nm[2],
        "hub-motor torque command, rear left"),
    var!(Real, "torque_cmd_nm[4]", Input, "N.m", |io| io.u.torque_nm[3],
        "hub-motor torque command, rear right"),
    var!(Real, "delta_cmd_rad", Input, "rad", |io| io.u.delta_rad,
        "front road-wheel angle the steering actuator follows"),
    // parameters
    var!(String, "vehicle_file", Parameter, "", |io| io.params.vehicle_file,
        "vehicle parameters (TOML), relative to resources/"),
    var!(String, "scenario_file", Parameter, "", |io| io.params.scenario_file,
        "initial state and road friction (scenario TOML), relative to resources/"),
    // outputs: the vehicle state (`ddev_vehicle::State`'s ground truth) and the wheels
    state_var!(Output, T_S, |io| io.out.state),
    state_var!(Output, X_M, |io| io.out.state),
    state_var!(Output, Y_M, |io| io.out.state),
    state_var!(Output, YAW_RAD, |io| io.out.state),
    state_var!(Output, VX_MPS, |io| io.out.state),
    state_var!(Output, VY_MPS, |io| io.out.state),
    state_var!(Output, YAW_RATE_RADPS, |io| io.out.state),
    state_var!(Output, BETA_RAD, |io| io.out.state),
    state_var!(Output, BETA_RATE_RADPS, |io| io.out.state),
    state_var!(Output, AX_MPS2, |io| io.out.state),
    state_var!(Output, AY_MPS2, |io| io.out.state),
    state_var!(Output, DELTA_RAD, |io| io.out.state),
    state_var!(Output, MU, |io| io.out.state),
    state_var!(Output, DISTANCE_M, |io| io.out.state),
    state_var!(Output, WHEEL_SPEED_RADPS[0], |io| io.out.state),
    state_var!(Output, WHEEL_SPEED_RADPS[1], |io| io.out.state),
    state_var!(Output, WHEEL_SPEED_RADPS[2], |io| io.out.state),
    state_var!(Output, WHEEL_SPEED_RADPS[3], |io| io.out.state),
    state_var!(Output, WHEEL_LOAD_N[0], |io| io.out.state),
    state_var!(Output, WHEEL_LOAD_N[1], |io| io.out.state),
    state_var!(Output, WHEEL_LOAD_N[2], |io| io.out.state),
    state_var!(Output, WHEEL_LOAD_N[3], |io| io.out.state),
    var!(Real, "motor_torque_nm[1]", Output, "N.m", |io| io.out.wheels.motor_torque_nm[0],
        "actual hub-motor torque, front left"),
    var!(Real, "motor_torque_nm[2]", Output, "N.m", |io| io.out.wheels.motor_torque_nm[1],
        "actual hub-motor torque, front right"),
    var!(Real, "motor_torque_nm[3]", Output, "N.m", |io| io.out.wheels.motor_torque_nm[2],
        "actual hub-motor torque, rear left"),
    var!(Real, "motor_torque_nm[4]", Output, "N.m", |io| io.out.wheels.motor_torque_nm[3],
        "actual hub-motor torque, rear right"),
    var!(Real, "slip_ratio[1]", Output, "", |io| io.out.wheels.slip_ratio[0],
        "longitudinal slip ratio, front left"),
    var!(Real, "slip_ratio[2]", Output, "", |io| io.out.wheels.slip_ratio[1],
        "longitudinal slip ratio, front right"),
    var!(Real, "slip_ratio[3]", Output, "", |io| io.out.wheels.slip_ratio[2],
        "longitudinal slip ratio, rear left"),
    var!(Real, "slip_ratio[4]", Output, "", |io| io.out.wheels.slip_ratio[3],
        "longitudinal slip ratio, rear right"),
    var!(Real, "slip_angle_rad[1]", Output, "rad", |io| io.out.wheels.slip_angle_rad[0],
        "tire slip angle (paper's sign), front left"),
    var!(Real, "slip_angle_rad[2]", Output, "rad", |io| io.out.wheels.slip_angle_rad[1],
        "tire slip angle (paper's sign), front right"),
    var!(Real, "slip_angle_rad[3]", Output, "rad", |io| io.out.wheels.slip_angle_rad[2],
        "tire slip angle (paper's sign), rear left"),
    var!(Real, "slip_angle_rad[4]", Output, "rad", |io| io.out.wheels.slip_angle_rad[3],
        "tire slip angle (paper's sign), rear right"),
    var!(Real, "tire_fx_n[1]", Output, "N", |io| io.out.wheels.fx_n[0],
        "longitudinal tire force, wheel frame, front left"),
    var!(Real, "tire_fx_n[2]", Output, "N", |io| io.out.wheels.fx_n[1],
        "longitudinal tire force, wheel frame, front right"),
    var!(Real, "tire_fx_n[3]", Output, "N", |io| io.out.wheels.fx_n[2],
        "longitudinal tire force, wheel frame, rear left"),
    var!(Real, "tire_fx_n[4]", Output, "N", |io| io.out.wheels.fx_n[3],
        "longitudinal tire force, wheel frame, rear right"),
    var!(Real, "tire_fy_n[1]", Output, "N", |io| io.out.wheels.fy_n[0],
        "lateral tire force, wheel frame, front left"),
    var!(Real, "tire_fy_n[2]", Output, "N", |io| io.out.wheels.fy_n[1],
        "lateral tire force, wheel frame, front right"),
    var!(Real, "tire_fy_n[3]", Output, "N", |io| io.out.wheels.fy_n[2],
        "lateral tire force, wheel frame, rear left"),
    var!(Real, "tire_fy_n[4]", Output, "N", |io| io.out.wheels.fy_n[3],
        "lateral tire force, wheel frame, rear right"),
    var!(Real, "wheel_mu[1]", Output, "", |io| io.out.wheels.mu[0],
        "road friction coefficient under the wheel, front left"),
    var!(Real, "wheel_mu[2]", Output, "", |io| io.out.wheels.mu[1],
        "road friction coefficient under the wheel, front right"),
    var!(Real, "wheel_mu[3]", Output, "", |io| io.out.wheels.mu[2],
        "road friction coefficient under the wheel, rear left"),
    var!(Real, "wheel_mu[4]", Output, "", |io| io.out.wheels.mu[3],
        "road friction coefficient under the wheel, rear right"),
    var!(Integer, "inputs_rejected", Output, "", |io| io.rejected,
        "steps whose commands failed validation so far (those steps hold zero torque and the last angle)"),
];
