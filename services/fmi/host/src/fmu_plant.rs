//! [`FmuPlant`]: a vehicle FMU stepped at the control tick. Opening it checks the mapping of
//! its variables to ours, unpacks the archive, loads its library and initialises it; a step
//! sets the commands, calls `fmi2DoStep` and reads the outputs back.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use ddev_plant::{Commands, ExternalPlant, PlantOutputs};
use ddev_vehicle::columns::{
    AX_MPS2, AY_MPS2, BETA_RAD, BETA_RATE_RADPS, DELTA_RAD, DISTANCE_M, VX_MPS, VY_MPS,
    WHEEL_LOAD_N, WHEEL_SPEED_RADPS, X_M, Y_M, YAW_RAD, YAW_RATE_RADPS,
};

use crate::HostError;
use crate::archive::{self, Description, Unpacked, Variable};
use crate::library;
use crate::plant::{Io, VARS};
use crate::table::{Access, Causality, Var};

/// Our names the controllers cannot run without; any other output the FMU lacks is held at
/// 0 (and an absent motor torque is taken as the command: an ideal motor).
const REQUIRED: &[&str] = &[
    X_M.name,
    Y_M.name,
    YAW_RAD.name,
    VX_MPS.name,
    VY_MPS.name,
    YAW_RATE_RADPS.name,
    BETA_RAD.name,
    BETA_RATE_RADPS.name,
    AX_MPS2.name,
    AY_MPS2.name,
    DELTA_RAD.name,
    DISTANCE_M.name,
    WHEEL_SPEED_RADPS[0].name,
    WHEEL_SPEED_RADPS[1].name,
    WHEEL_SPEED_RADPS[2].name,
    WHEEL_SPEED_RADPS[3].name,
    WHEEL_LOAD_N[0].name,
    WHEEL_LOAD_N[1].name,
    WHEEL_LOAD_N[2].name,
    WHEEL_LOAD_N[3].name,
];

/// Where one of our Real variables lives in the plant's [`Io`].
type Place = fn(&mut Io) -> &mut f64;

/// A vehicle FMU stepped at the control tick.
pub struct FmuPlant {
    // dropped first: the library is closed before its folder goes
    instance: library::Instance,
    _unpacked: Unpacked,
    inputs: Vec<(u32, Place)>,
    outputs: Vec<(u32, Place, &'static str)>,
    input_vr: Vec<u32>,
    input_values: Vec<f64>,
    output_vr: Vec<u32>,
    output_values: Vec<f64>,
    io: Io,
    motor_torque_mapped: bool,
    /// The FMU has a `t_s` output (else the rows carry the host's time).
    time_mapped: bool,
    time_s: f64,
    /// Our outputs the FMU does not have (held at 0; the time: the host's).
    pub absent: Vec<&'static str>,
}

impl std::fmt::Debug for FmuPlant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FmuPlant at t = {} s", self.time_s)
    }
}

/// Our variables matched with the FMU's: the value references to set and read, and which of
/// our outputs the FMU lacks.
#[derive(Default)]
struct Mapping {
    inputs: Vec<(u32, Place)>,
    outputs: Vec<(u32, Place, &'static str)>,
    absent: Vec<&'static str>,
    motor_torque_mapped: bool,
}

impl Mapping {
    /// Map every Real input and output of ours to the FMU's variable of the same name, or of
    /// the name `variables` gives it; refused when a variable's type or causality does not
    /// fit, or when the FMU lacks an input or a [`REQUIRED`] output.
    fn of(d: &Description, variables: &BTreeMap<String, String>) -> Result<Self, HostError> {
        let mut m = Self {
            motor_torque_mapped: true,
            ..Self::default()
        };
        for v in VARS {
            let Access::Real(place) = v.access else {
                continue;
            };
            if v.causality == Causality::Parameter {
                continue;
            }
            let theirs = variables.get(v.name).map_or(v.name, String::as_str);
            match d.variables.get(theirs) {
                Some(x) => m.connect(v, place, theirs, x)?,
                None if v.causality == Causality::Input || REQUIRED.contains(&v.name) => {
                    return Err(HostError::Mapping(format!(
                        "the FMU has no variable {theirs:?} (our {}); name it in [plant.variables]",
                        v.name
                    )));
                }
                None => {
                    m.motor_torque_mapped &= !v.name.starts_with("motor_torque_nm[");
                    m.absent.push(v.name);
                }
            }
        }
        Ok(m)
    }

    /// Our `v` (at `place`) is the FMU's `x`, named `theirs` there.
    fn connect(
        &mut self,
        v: &Var<Io>,
        place: Place,
        theirs: &str,
        x: &Variable,
    ) -> Result<(), HostError> {
        if x.kind != "Real" {
            return Err(HostError::Mapping(format!(
                "{} = {theirs:?}: a {} in the FMU, not a Real",
                v.name, x.kind
            )));
        }
        match v.causality {
            Causality::Input if x.causality == "input" => {
                self.inputs.push((x.value_reference, place))
            }
            Causality::Output if matches!(x.causality.as_str(), "output" | "local") => {
                self.outputs.push((x.value_reference, place, v.name))
            }
            _ => {
                return Err(HostError::Mapping(format!(
                    "{} = {theirs:?}: causality {} in the FMU",
                    v.name, x.causality
                )));
            }
        }
        Ok(())
    }
}

/// Every name `variables` maps must be one of our plant's inputs or outputs.
fn check_our_names(variables: &BTreeMap<String, String>) -> Result<(), HostError> {
    for ours in variables.keys() {
        if !VARS
            .iter()
            .any(|v| v.name == ours && v.causality != Causality::Parameter)
        {
            return Err(HostError::Mapping(format!(
                "{ours} is not one of our plant variables (`ddev export-fmu --plant` lists them)"
            )));
        }
    }
    Ok(())
}

/// The FMU's shared library for x86_64 Linux in the unpacked archive.
fn linux64_library(fmu: &Path, unpacked: &Unpacked) -> Result<PathBuf, HostError> {
    let id = &unpacked.description.model_identifier;
    let library = unpacked
        .dir
        .join("binaries/linux64")
        .join(format!("{id}.so"));
    if !library.is_file() {
        return Err(HostError::Archive {
            fmu: fmu.to_path_buf(),
            why: format!("no binaries/linux64/{id}.so: the FMU has no binary for x86_64 Linux"),
        });
    }
    Ok(library)
}

impl FmuPlant {
    /// Open `fmu` and initialise it, with `variables` naming the FMU's variable for each of
    /// ours where the names differ. Nothing is started when any check fails.
    pub fn open(fmu: &Path, variables: &BTreeMap<String, String>) -> Result<Self, HostError> {
        if !fmu.is_file() {
            return Err(HostError::Archive {
                fmu: fmu.to_path_buf(),
                why: "no such file".into(),
            });
        }
        check_our_names(variables)?;
        let unpacked = archive::unpack(fmu)?;
        let mapping = Mapping::of(&unpacked.description, variables)?;
        let library = linux64_library(fmu, &unpacked)?;
        let instance = library::Instance::new(
            &library,
            &unpacked.description.guid,
            &unpacked.dir.join("resources"),
            "ddev_plant",
        )?;
        let mut p = Self::mapped(instance, unpacked, mapping);
        p.read_outputs()?;
        Ok(p)
    }

    /// The plant around an initialised instance, before its first outputs are read.
    fn mapped(instance: library::Instance, unpacked: Unpacked, m: Mapping) -> Self {
        let mut io = Io::default();
        // the model's state is ground truth, as our plant's: every part valid
        io.out.state.validity = ddev_vehicle::Validity::ALL;
        Self {
            instance,
            _unpacked: unpacked,
            input_vr: m.inputs.iter().map(|(vr, _)| *vr).collect(),
            input_values: vec![0.0; m.inputs.len()],
            output_vr: m.outputs.iter().map(|(vr, _, _)| *vr).collect(),
            output_values: vec![0.0; m.outputs.len()],
            inputs: m.inputs,
            outputs: m.outputs,
            io,
            motor_torque_mapped: m.motor_torque_mapped,
            time_mapped: !m.absent.contains(&"t_s"),
            time_s: 0.0,
            absent: m.absent,
        }
    }

    /// Every mapped output after a step; a non-finite one ends the run.
    fn read_outputs(&mut self) -> Result<(), HostError> {
        self.instance
            .get_real(&self.output_vr, &mut self.output_values)?;
        for ((_, place, _), &x) in self.outputs.iter().zip(&self.output_values) {
            *place(&mut self.io) = x;
        }
        if let Some(i) = self.output_values.iter().position(|x| !x.is_finite()) {
            return Err(HostError::Output(format!(
                "the FMU's {} is not finite",
                self.outputs[i].2
            )));
        }
        if !self.motor_torque_mapped {
            self.io.out.wheels.motor_torque_nm = self.io.u.torque_nm;
        }
        if !self.time_mapped {
            self.io.out.state.t_s = self.time_s;
        }
        Ok(())
    }
}

impl ExternalPlant for FmuPlant {
    fn outputs(&self) -> PlantOutputs {
        self.io.out
    }

    fn advance(&mut self, u: &Commands, period_s: f64) -> Result<(), String> {
        self.io.u = *u;
        for ((_, place), x) in self.inputs.iter().zip(self.input_values.iter_mut()) {
            *x = *place(&mut self.io);
        }
        let mut step = || -> Result<(), HostError> {
            self.instance.set_real(&self.input_vr, &self.input_values)?;
            self.instance.do_step(self.time_s, period_s)?;
            self.time_s += period_s;
            self.read_outputs()
        };
        step().map_err(|e| e.to_string())
    }
}
