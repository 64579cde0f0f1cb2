//! One FMU instance without the C boundary: the FMI 2.0 co-simulation life cycle
//! (instantiated → initialisation → stepping → terminated), variable access by value
//! reference through the model's table, and the model's step per `fmi2DoStep`.

use std::path::{Path, PathBuf};

use ddev_types::ValidationError;

use crate::table::{Access, Causality, Var};

/// A model behind the FMI interface (the controller stack, our plant).
pub trait Model: Sized {
    /// Everything a master can read or write; `Default` holds the start values.
    type Io: Default + Clone + 'static;
    /// "controller" | "plant" (part of the GUID).
    const KIND: &'static str;
    fn vars() -> &'static [Var<Self::Io>];
    /// Read the configuration named by the parameters and build the model (at
    /// `fmi2ExitInitializationMode`); the outputs then hold their initial values.
    fn build(io: &mut Self::Io, resources: &Path) -> Result<Self, FmuError>;
    /// One communication step from `t_s` to `t_s + h_s` on the inputs as set.
    fn step(&mut self, io: &mut Self::Io, t_s: f64, h_s: f64) -> Result<Stepped, FmuError>;
}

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
    #[error("value reference {0} does not exist")]
    UnknownReference(u32),
    #[error("{name} is of type {actual}, not {asked}")]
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
    #[error("communication step {h} s: {rule}")]
    Step { h: f64, rule: String },
    #[error("{0}")]
    Build(#[from] ddev_sim::SimError),
    #[error("resource location {0:?}: not a file:// URI of a folder")]
    Resources(String),
    #[error("{0}")]
    Unsupported(&'static str),
}

/// A step's outcome when it was carried out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stepped {
    Done,
    /// The inputs failed validation: a safe output, counted (fmi2Warning).
    InputRejected(ValidationError),
}

/// An instance of model `M`.
pub struct Fmu<M: Model> {
    pub io: M::Io,
    model: Option<M>,
    phase: Phase,
    resources: PathBuf,
    time_s: f64,
}

impl<M: Model> Fmu<M> {
    pub fn new(resources: PathBuf) -> Self {
        Self {
            io: M::Io::default(),
            model: None,
            phase: Phase::Instantiated,
            resources,
            time_s: 0.0,
        }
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

    /// The variable `vr` for writing: inputs at any time before termination, parameters
    /// until initialisation ends, outputs never.
    pub fn writable(&self, vr: u32) -> Result<&'static Var<M::Io>, FmuError> {
        let v = var::<M>(vr)?;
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
            _ => Ok(v),
        }
    }
}

/// The variable of value reference `vr` in `M`'s table.
pub fn var<M: Model>(vr: u32) -> Result<&'static Var<M::Io>, FmuError> {
    M::vars()
        .get(vr as usize)
        .ok_or(FmuError::UnknownReference(vr))
}

/// One value of an FMI base type.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
    String(String),
}

impl Value {
    fn type_name(&self) -> &'static str {
        match self {
            Value::Real(_) => "Real",
            Value::Integer(_) => "Integer",
            Value::Boolean(_) => "Boolean",
            Value::String(_) => "String",
        }
    }
}

/// What the C interface calls, whatever the model.
pub trait Component {
    fn setup_experiment(&mut self, start_s: f64) -> Result<(), FmuError>;
    fn enter_initialization(&mut self) -> Result<(), FmuError>;
    fn exit_initialization(&mut self) -> Result<(), FmuError>;
    fn terminate(&mut self) -> Result<(), FmuError>;
    /// Back to the state after instantiation (every variable at its start value).
    fn reset(&mut self);
    /// A failed call leaves the instance failed (FMI 2.0: only reset or free may follow).
    fn fail(&mut self);
    fn phase(&self) -> Phase;
    /// The end of the last step, s.
    fn time_s(&self) -> f64;
    fn do_step(&mut self, t_s: f64, h_s: f64) -> Result<Stepped, FmuError>;
    /// The value of `vr`, which must be of `kind`'s type (the value's contents are ignored).
    fn get(&mut self, vr: u32, kind: &Value) -> Result<Value, FmuError>;
    fn set(&mut self, vr: u32, value: Value) -> Result<(), FmuError>;
}

impl<M: Model> Component for Fmu<M> {
    fn setup_experiment(&mut self, start_s: f64) -> Result<(), FmuError> {
        self.expect("fmi2SetupExperiment", &[Phase::Instantiated])?;
        self.time_s = start_s;
        Ok(())
    }

    fn enter_initialization(&mut self) -> Result<(), FmuError> {
        self.expect("fmi2EnterInitializationMode", &[Phase::Instantiated])?;
        self.phase = Phase::Initialization;
        Ok(())
    }

    fn exit_initialization(&mut self) -> Result<(), FmuError> {
        self.expect("fmi2ExitInitializationMode", &[Phase::Initialization])?;
        self.model = Some(M::build(&mut self.io, &self.resources)?);
        self.phase = Phase::Stepping;
        Ok(())
    }

    fn terminate(&mut self) -> Result<(), FmuError> {
        self.expect("fmi2Terminate", &[Phase::Stepping, Phase::Initialization])?;
        self.phase = Phase::Terminated;
        Ok(())
    }

    fn reset(&mut self) {
        let resources = std::mem::take(&mut self.resources);
        *self = Self::new(resources);
    }

    fn fail(&mut self) {
        self.phase = Phase::Failed;
    }

    fn phase(&self) -> Phase {
        self.phase
    }

    fn time_s(&self) -> f64 {
        self.time_s
    }

    fn do_step(&mut self, t_s: f64, h_s: f64) -> Result<Stepped, FmuError> {
        self.expect("fmi2DoStep", &[Phase::Stepping])?;
        let Some(model) = self.model.as_mut() else {
            return Err(FmuError::Unsupported("fmi2DoStep before initialisation"));
        };
        let done = model.step(&mut self.io, t_s, h_s)?;
        self.time_s = t_s + h_s;
        Ok(done)
    }

    fn get(&mut self, vr: u32, kind: &Value) -> Result<Value, FmuError> {
        let v = var::<M>(vr)?;
        let io = &mut self.io;
        Ok(match (v.access, kind) {
            (Access::Real(f), Value::Real(_)) => Value::Real(*f(io)),
            (Access::Integer(f), Value::Integer(_)) => Value::Integer(*f(io)),
            (Access::Boolean(f), Value::Boolean(_)) => Value::Boolean(*f(io)),
            (Access::String(f), Value::String(_)) => Value::String(f(io).clone()),
            (a, k) => return Err(wrong(v.name, a, k)),
        })
    }

    fn set(&mut self, vr: u32, value: Value) -> Result<(), FmuError> {
        let v = self.writable(vr)?;
        let io = &mut self.io;
        match (v.access, value) {
            (Access::Real(f), Value::Real(x)) => *f(io) = x,
            (Access::Integer(f), Value::Integer(x)) => *f(io) = x,
            (Access::Boolean(f), Value::Boolean(x)) => *f(io) = x,
            (Access::String(f), Value::String(x)) => *f(io) = x,
            (a, k) => return Err(wrong(v.name, a, &k)),
        }
        Ok(())
    }
}

fn wrong<Io>(name: &'static str, a: Access<Io>, asked: &Value) -> FmuError {
    FmuError::WrongType {
        name,
        actual: a.type_name(),
        asked: asked.type_name(),
    }
}

/// A file parameter: relative to the FMU's `resources/`, or absolute.
pub fn resource(resources: &Path, name: &str) -> PathBuf {
    let p = Path::new(name);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        resources.join(p)
    }
}
