//! The controller FMU's variables: one table that `modelDescription.xml` is written from and
//! that `fmi2Get*`/`fmi2Set*` dispatch on. A variable's value reference is its index; its
//! start value is what [`Io::default`] holds.

use ddev_vehicle::{State, Validity};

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

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Input,
    Output,
    /// Fixed once initialisation ends.
    Parameter,
}

/// Where a variable lives in [`Io`], by FMI base type.
#[derive(Clone, Copy)]
pub enum Access {
    Real(fn(&mut Io) -> &mut f64),
    Integer(fn(&mut Io) -> &mut i32),
    Boolean(fn(&mut Io) -> &mut bool),
    String(fn(&mut Io) -> &mut String),
}

impl Access {
    pub fn type_name(&self) -> &'static str {
        match self {
            Access::Real(_) => "Real",
            Access::Integer(_) => "Integer",
            Access::Boolean(_) => "Boolean",
            Access::String(_) => "String",
        }
    }
}

#[derive(Clone, Copy)]
pub struct Var {
    pub name: &'static str,
    pub causality: Causality,
    /// SI unit as `UnitDefinitions` declares it ("" for none).
    pub unit: &'static str,
    pub description: &'static str,
    pub access: Access,
}

macro_rules! var {
    ($kind:ident, $name:literal, $c:ident, $unit:literal, $desc:literal, |$io:ident| $place:expr) => {
        Var {
            name: $name,
            causality: Causality::$c,
            unit: $unit,
            description: $desc,
            access: Access::$kind(|$io| &mut $place),
        }
    };
}

/// Every variable, value reference = index.
pub const VARS: &[Var] = &[
    // inputs: the vehicle state (`ddev_vehicle::State`, as `VehicleState` carries it)
    var!(Real, "x_m", Input, "m", "CG position, map frame", |io| io
        .state
        .x_m),
    var!(Real, "y_m", Input, "m", "CG position, map frame", |io| io
        .state
        .y_m),
    var!(Real, "yaw_rad", Input, "rad", "yaw angle ψ", |io| io
        .state
        .yaw_rad),
    var!(
        Real,
        "vx_mps",
        Input,
        "m/s",
        "longitudinal speed at the CG, body frame",
        |io| io.state.vx_mps
    ),
    var!(
        Real,
        "vy_mps",
        Input,
        "m/s",
        "lateral speed at the CG, body frame",
        |io| io.state.vy_mps
    ),
    var!(Real, "yaw_rate_radps", Input, "rad/s", "yaw rate", |io| io
        .state
        .yaw_rate_radps),
    var!(
        Real,
        "beta_rad",
        Input,
        "rad",
        "sideslip at the CG, atan(vy/vx)",
        |io| io.state.beta_rad
    ),
    var!(
        Real,
        "beta_rate_radps",
        Input,
        "rad/s",
        "sideslip rate",
        |io| io.state.beta_rate_radps
    ),
    var!(
        Real,
        "ax_mps2",
        Input,
        "m/s2",
        "longitudinal acceleration at the CG, body frame",
        |io| io.state.ax_mps2
    ),
    var!(
        Real,
        "ay_mps2",
        Input,
        "m/s2",
        "lateral acceleration at the CG, body frame",
        |io| io.state.ay_mps2
    ),
    var!(
        Real,
        "delta_rad",
        Input,
        "rad",
        "actual front road-wheel angle",
        |io| io.state.delta_rad
    ),
    var!(
        Real,
        "wheel_speed_radps[1]",
        Input,
        "rad/s",
        "wheel speed, front left",
        |io| io.state.wheel_speed_radps[0]
    ),
    var!(
        Real,
        "wheel_speed_radps[2]",
        Input,
        "rad/s",
        "wheel speed, front right",
        |io| io.state.wheel_speed_radps[1]
    ),
    var!(
        Real,
        "wheel_speed_radps[3]",
        Input,
        "rad/s",
        "wheel speed, rear left",
        |io| io.state.wheel_speed_radps[2]
    ),
    var!(
        Real,
        "wheel_speed_radps[4]",
        Input,
        "rad/s",
        "wheel speed, rear right",
        |io| io.state.wheel_speed_radps[3]
    ),
    var!(
        Real,
        "wheel_load_n[1]",
        Input,
        "N",
        "vertical wheel load, front left",
        |io| io.state.wheel_load_n[0]
    ),
    var!(
        Real,
        "wheel_load_n[2]",
        Input,
        "N",
        "vertical wheel load, front right",
        |io| io.state.wheel_load_n[1]
    ),
    var!(
        Real,
        "wheel_load_n[3]",
        Input,
        "N",
        "vertical wheel load, rear left",
        |io| io.state.wheel_load_n[2]
    ),
    var!(
        Real,
        "wheel_load_n[4]",
        Input,
        "N",
        "vertical wheel load, rear right",
        |io| io.state.wheel_load_n[3]
    ),
    var!(
        Real,
        "mu",
        Input,
        "",
        "road friction coefficient the controllers assume",
        |io| io.state.mu
    ),
    var!(
        Real,
        "distance_m",
        Input,
        "m",
        "distance travelled (the speed profile's abscissa)",
        |io| io.state.distance_m
    ),
    var!(
        Real,
        "vx_std_mps",
        Input,
        "m/s",
        "1-sigma of vx (0: ground truth)",
        |io| io.state.vx_std_mps
    ),
    var!(
        Real,
        "beta_std_rad",
        Input,
        "rad",
        "1-sigma of beta (0: ground truth)",
        |io| io.state.beta_std_rad
    ),
    var!(
        Real,
        "yaw_std_rad",
        Input,
        "rad",
        "1-sigma of yaw (0: ground truth)",
        |io| io.state.yaw_std_rad
    ),
    var!(
        Real,
        "position_std_m",
        Input,
        "m",
        "1-sigma of each position axis (0: ground truth)",
        |io| io.state.position_std_m
    ),
    var!(
        Integer,
        "validity",
        Input,
        "",
        "valid parts of the state, bits: 1 vx, 2 lateral (vy, beta, yaw rate), 4 yaw, 8 position",
        |io| io.validity
    ),
    var!(
        Integer,
        "sensors_lost",
        Input,
        "",
        "sensors the estimator has lost, bits 0..4 (0: none)",
        |io| io.sensors_lost
    ),
    // inputs: what the CAN bridge knows of the actuators after the previous step
    var!(
        Boolean,
        "wheel_available[1]",
        Input,
        "",
        "front left motor may be used",
        |io| io.available[0]
    ),
    var!(
        Boolean,
        "wheel_available[2]",
        Input,
        "",
        "front right motor may be used",
        |io| io.available[1]
    ),
    var!(
        Boolean,
        "wheel_available[3]",
        Input,
        "",
        "rear left motor may be used",
        |io| io.available[2]
    ),
    var!(
        Boolean,
        "wheel_available[4]",
        Input,
        "",
        "rear right motor may be used",
        |io| io.available[3]
    ),
    var!(
        Boolean,
        "steering_failed",
        Input,
        "",
        "the steering actuator reports a failure (DYC tracks the path by yaw moment)",
        |io| io.steering_failed
    ),
    // parameters
    var!(
        Boolean,
        "dyc_enabled",
        Parameter,
        "",
        "LQR direct yaw moment control acts (the lower layer's Mz)",
        |io| io.params.dyc_enabled
    ),
    var!(
        Real,
        "control_period_s",
        Parameter,
        "s",
        "control tick; the communication step must equal it",
        |io| io.params.period_s
    ),
    var!(
        String,
        "vehicle_file",
        Parameter,
        "",
        "vehicle parameters (TOML), relative to resources/",
        |io| io.params.vehicle_file
    ),
    var!(
        String,
        "mpc_file",
        Parameter,
        "",
        "AMPC / LTV-MPC configuration (TOML), relative to resources/",
        |io| io.params.mpc_file
    ),
    var!(
        String,
        "dyc_file",
        Parameter,
        "",
        "DYC configuration (TOML), relative to resources/",
        |io| io.params.dyc_file
    ),
    var!(
        String,
        "allocator_file",
        Parameter,
        "",
        "torque allocator configuration (TOML), relative to resources/",
        |io| io.params.allocator_file
    ),
    var!(
        String,
        "scenario_file",
        Parameter,
        "",
        "the path tracked and the speed profile (scenario TOML), relative to resources/",
        |io| io.params.scenario_file
    ),
    // outputs: the commands of the step
    var!(
        Real,
        "delta_cmd_rad",
        Output,
        "rad",
        "front road-wheel angle command (AMPC, eqs. 16-22)",
        |io| io.out.delta_cmd_rad
    ),
    var!(
        Real,
        "torque_cmd_nm[1]",
        Output,
        "N.m",
        "wheel torque command, front left (allocation, eqs. 29-33)",
        |io| io.out.torque_cmd_nm[0]
    ),
    var!(
        Real,
        "torque_cmd_nm[2]",
        Output,
        "N.m",
        "wheel torque command, front right",
        |io| io.out.torque_cmd_nm[1]
    ),
    var!(
        Real,
        "torque_cmd_nm[3]",
        Output,
        "N.m",
        "wheel torque command, rear left",
        |io| io.out.torque_cmd_nm[2]
    ),
    var!(
        Real,
        "torque_cmd_nm[4]",
        Output,
        "N.m",
        "wheel torque command, rear right",
        |io| io.out.torque_cmd_nm[3]
    ),
    var!(
        Real,
        "fx_n",
        Output,
        "N",
        "total longitudinal force demand (speed loop)",
        |io| io.out.fx_n
    ),
    var!(
        Real,
        "mz_nm",
        Output,
        "N.m",
        "direct yaw moment demand (LQR DYC, eqs. 25-28)",
        |io| io.out.mz_nm
    ),
    var!(
        Real,
        "yaw_rate_ref_radps",
        Output,
        "rad/s",
        "reference yaw rate (eq. 24)",
        |io| io.out.yaw_rate_ref_radps
    ),
    var!(
        Real,
        "target_speed_mps",
        Output,
        "m/s",
        "the speed loop's target",
        |io| io.out.target_speed_mps
    ),
    var!(
        Real,
        "lateral_error_m",
        Output,
        "m",
        "offset from the path (positive: left)",
        |io| io.out.lateral_error_m
    ),
    var!(
        Real,
        "heading_error_rad",
        Output,
        "rad",
        "heading error to the path",
        |io| io.out.heading_error_rad
    ),
    var!(
        Integer,
        "ampc_status",
        Output,
        "",
        "AMPC QP outcome: 0 not run, 1 solved, 2 almost solved, 3 max iterations, 4 time limit, 5 primal infeasible, 6 dual infeasible, 7 numerical error, 8 invalid input, 9 below the lowest speed",
        |io| io.out.ampc_status
    ),
    var!(
        Integer,
        "ampc_iterations",
        Output,
        "",
        "AMPC QP iterations of the step",
        |io| io.out.ampc_iterations
    ),
    var!(
        Integer,
        "allocation_status",
        Output,
        "",
        "allocation outcome: 0 demand met, 1 saturated (Mz first), 2 input rejected (zero torque), 3 solver failed (zero torque)",
        |io| io.out.allocation_status
    ),
    var!(
        Integer,
        "inputs_rejected",
        Output,
        "",
        "steps whose inputs failed validation so far (those steps command zero torque and hold the angle)",
        |io| io.out.inputs_rejected
    ),
    var!(
        Boolean,
        "dyc_active",
        Output,
        "",
        "the direct yaw moment acts (eq. 27's activation)",
        |io| io.out.dyc_active
    ),
    var!(
        Boolean,
        "steering_fallback",
        Output,
        "",
        "the DYC tracks the path by yaw moment (steering failed)",
        |io| io.out.steering_fallback
    ),
];

/// A fingerprint of the table (names, types, causalities, order): the FMU's GUID, so an
/// archive whose `modelDescription.xml` was written for another table is refused.
pub fn guid() -> String {
    fn fnv1a(seed: u64, bytes: &[u8]) -> u64 {
        bytes.iter().fold(seed, |h, b| {
            (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
        })
    }
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for v in VARS {
        h = fnv1a(h, v.name.as_bytes());
        h = fnv1a(h, v.access.type_name().as_bytes());
        h = fnv1a(h, &[v.causality as u8]);
    }
    let lo = h;
    let hi = fnv1a(h, b"ddev controller fmu");
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        lo >> 32,
        (lo >> 16) & 0xffff,
        lo & 0xffff,
        hi >> 48,
        hi & 0xffff_ffff_ffff
    )
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let g = guid();
        assert_eq!(g.len(), 38, "{g}");
        assert!(g.starts_with('{') && g.ends_with('}'));
        assert_eq!(g, guid());
    }
}
