//! The controller FMU's behaviour without the C boundary: the FMI 2.0 co-simulation life
//! cycle (instantiated → initialisation → stepping → terminated), variable access by value
//! reference, and one control tick per `fmi2DoStep` on the inputs as set.

use std::path::{Path, PathBuf};

use ddev_allocator::{AllocationStatus, AllocatorConfig};
use ddev_ampc::MpcConfig;
use ddev_dyc::DycConfig;
use ddev_sim::{ActuatorView, ControlStack, SimError, StackConfig};
use ddev_types::{Header, ValidationError, VehicleState};
use ddev_vehicle::{SolverStatus, State, Validity};

use crate::variables::{Access, Causality, Io, VARS};

/// Where the instance is in the FMI 2.0 co-simulation state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Instantiated,
    Initialization,
    Stepping,
    Terminated,
    /// A call failed with fmi2Error: only reset and free are allowed.
    Failed,
}

/// Why a call was refused (every one is logged through the FMI logger).
#[derive(Debug, thiserror::Error)]
pub enum FmuError {
    #[error("value reference {0} does not exist (0..{n})", n = VARS.len())]
    UnknownReference(u32),
    #[error("{name} is a {actual}, not a {asked}")]
    WrongType {
        name: &'static str,
        actual: &'static str,
        asked: &'static str,
    },
    #[error("{0} is an output: a master cannot set it")]
    Output(&'static str),
    #[error("{0} is a parameter, fixed once initialisation has ended")]
    Fixed(&'static str),
    #[error("{call} is not allowed in phase {phase:?}")]
    Phase { call: &'static str, phase: Phase },
    #[error("{0}")]
    Config(#[from] ddev_config::ConfigError),
    #[error("control_period_s = {0}: allowed (0.001, 0.1]")]
    Period(f64),
    #[error(
        "communication step {h} s: this FMU runs one control tick per step, of \
         control_period_s = {period} s"
    )]
    Step { h: f64, period: f64 },
    #[error("{0}")]
    Build(#[from] SimError),
    #[error("resource location {0:?}: not a file:// URI of a folder")]
    Resources(String),
    #[error("{0}")]
    Unsupported(&'static str),
}

/// A step's outcome when it was carried out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stepped {
    Commanded,
    /// The inputs failed validation: zero torque, δ held, counted (fmi2Warning).
    InputRejected(ValidationError),
}

/// One FMU instance.
pub struct Controller {
    pub io: Io,
    phase: Phase,
    resources: PathBuf,
    stack: Option<ControlStack>,
    time_s: f64,
}

impl Controller {
    pub fn new(resources: PathBuf) -> Self {
        Self {
            io: Io::default(),
            phase: Phase::Instantiated,
            resources,
            stack: None,
            time_s: 0.0,
        }
    }

    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The end of the last step, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// A failed call leaves the instance failed (FMI 2.0: only reset or free may follow).
    pub fn fail(&mut self) {
        self.phase = Phase::Failed;
    }

    fn expect(&self, call: &'static str, allowed: &[Phase]) -> Result<(), FmuError> {
        if allowed.contains(&self.phase) {
            Ok(())
        } else {
            Err(FmuError::Phase {
                call,
                phase: self.phase,
            })
        }
    }

    pub fn setup_experiment(&mut self, start_s: f64) -> Result<(), FmuError> {
        self.expect("fmi2SetupExperiment", &[Phase::Instantiated])?;
        self.time_s = start_s;
        Ok(())
    }

    pub fn enter_initialization(&mut self) -> Result<(), FmuError> {
        self.expect("fmi2EnterInitializationMode", &[Phase::Instantiated])?;
        self.phase = Phase::Initialization;
        Ok(())
    }

    /// Read the configuration files and build the controllers.
    pub fn exit_initialization(&mut self) -> Result<(), FmuError> {
        self.expect("fmi2ExitInitializationMode", &[Phase::Initialization])?;
        self.stack = Some(self.build()?);
        self.phase = Phase::Stepping;
        Ok(())
    }

    fn file(&self, name: &str) -> PathBuf {
        let p = Path::new(name);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.resources.join(p)
        }
    }

    fn build(&self) -> Result<ControlStack, FmuError> {
        let p = &self.io.params;
        if !(p.period_s > 0.001 && p.period_s <= 0.1) {
            return Err(FmuError::Period(p.period_s));
        }
        let params = ddev_config::load_toml(&self.file(&p.vehicle_file))?;
        let mut mpc: MpcConfig = ddev_config::load_toml(&self.file(&p.mpc_file))?;
        let dyc: DycConfig = ddev_config::load_toml(&self.file(&p.dyc_file))?;
        let allocator: AllocatorConfig = ddev_config::load_toml(&self.file(&p.allocator_file))?;
        let scenario: ddev_plant::Scenario = ddev_config::load_toml(&self.file(&p.scenario_file))?;
        // as in `ddev sim`: no wall-clock limit, so a step is a pure function of its inputs
        mpc.time_limit_fraction = 0.0;
        Ok(ControlStack::new(StackConfig {
            params,
            mpc,
            dyc,
            allocator,
            path: scenario.build_path(),
            speed: scenario.speed,
            dyc_enabled: p.dyc_enabled,
            period_s: p.period_s,
        })?)
    }

    pub fn terminate(&mut self) -> Result<(), FmuError> {
        self.expect("fmi2Terminate", &[Phase::Stepping, Phase::Initialization])?;
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// Back to the state after instantiation (every variable at its start value).
    pub fn reset(&mut self) {
        let resources = std::mem::take(&mut self.resources);
        *self = Self::new(resources);
    }

    /// The variable `vr` for writing: inputs at any time before termination, parameters
    /// until initialisation ends, outputs never.
    pub fn writable(&mut self, vr: u32) -> Result<(&'static str, Access), FmuError> {
        let v = var(vr)?;
        match v.causality {
            Causality::Output => Err(FmuError::Output(v.name)),
            Causality::Parameter
                if !matches!(self.phase, Phase::Instantiated | Phase::Initialization) =>
            {
                Err(FmuError::Fixed(v.name))
            }
            _ if matches!(self.phase, Phase::Terminated | Phase::Failed) => Err(FmuError::Phase {
                call: "fmi2Set*",
                phase: self.phase,
            }),
            _ => Ok((v.name, v.access)),
        }
    }

    /// One control tick from `t_s` to `t_s + h_s` on the inputs as set; the outputs are its
    /// commands, for the master to hold over the step.
    pub fn do_step(&mut self, t_s: f64, h_s: f64) -> Result<Stepped, FmuError> {
        self.expect("fmi2DoStep", &[Phase::Stepping])?;
        let period = self.io.params.period_s;
        // NaN fails the check too
        if (h_s - period).abs().partial_cmp(&(1e-9 * period)) != Some(std::cmp::Ordering::Less) {
            return Err(FmuError::Step { h: h_s, period });
        }
        let Some(stack) = self.stack.as_mut() else {
            return Err(FmuError::Unsupported("fmi2DoStep before initialisation"));
        };
        self.time_s = t_s + h_s;
        let out = &mut self.io.out;
        let state = match state_of(&self.io.state, self.io.validity, self.io.sensors_lost, t_s) {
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
            available: self.io.available,
            steering_failed: self.io.steering_failed,
        };
        let o = stack.step(&state, state.mu, view);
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
        Ok(Stepped::Commanded)
    }
}

/// The variable of value reference `vr`.
pub fn var(vr: u32) -> Result<&'static crate::variables::Var, FmuError> {
    VARS.get(vr as usize).ok_or(FmuError::UnknownReference(vr))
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
