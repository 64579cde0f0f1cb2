//! Scenarios (`configs/scenarios/*.toml`): path, speed profile, road friction, initial state
//! and duration of one run.

use serde::Deserialize;

use ddev_vehicle::config::{FieldError, Validate, check_positive, check_range};
use ddev_vehicle::{ActuatorFaults, Path, PathSpec, SpeedProfile, SteeringFailure};

use crate::sensors::{SensorFault, SensorModel, SensorSpec, validate_faults};
use ddev_vehicle::Friction;
use ddev_vehicle::State;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub duration_s: f64,
    pub path: PathSpec,
    pub speed: SpeedProfile,
    pub friction: Friction,
    #[serde(default)]
    pub initial: InitialSpec,
    /// `[[faults]]`: actuator faults injected at given times.
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
    /// `[sensors]`: noise, bias, rate and latency of the simulated sensors.
    #[serde(default)]
    pub sensors: SensorSpec,
    /// `[[sensor_faults]]`: a sensor that stops, sends NaN or jumps.
    #[serde(default)]
    pub sensor_faults: Vec<SensorFault>,
    /// `[plant]`: a vehicle FMU to run instead of the two-track model.
    #[serde(default)]
    pub plant: PlantSpec,
}

/// `[plant]`: which vehicle model closes the loop.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSpec {
    /// A co-simulation FMU (FMI 2.0), stepped at the control tick; None: our two-track plant.
    /// A relative path is taken from the working directory.
    pub fmu: Option<std::path::PathBuf>,
    /// `[plant.variables]`: our variable name = the FMU's, where they differ (our names are
    /// those of `ddev export-fmu --plant`: `torque_cmd_nm[1]`, `x_m`, …). The scenario's
    /// `[friction]` must describe the FMU's road: the controllers are told μ from it.
    #[serde(default)]
    pub variables: std::collections::BTreeMap<String, String>,
}

/// One injected fault of the emulated vehicle side.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    pub kind: FaultKind,
    /// FL, FR, RL or RR: the inverter's wheel (an inverter fault needs one; a steering fault
    /// has none).
    #[serde(default)]
    pub wheel: Option<Wheel>,
    pub at_s: f64,
    /// End of the fault (default: to the end of the run).
    pub until_s: Option<f64>,
}

/// What fails.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// The hub motor's inverter fails: no torque, Fault = 1 in its feedback frame.
    Motor,
    /// The inverter sends no feedback frames (it still follows its commands).
    SilentInverter,
    /// The wheel's torque command frames arrive with a bad CRC (a damaged harness): the
    /// inverter drops them and, after its CAN timeout, drives nothing.
    BadCrc,
    /// The steering actuator jams at its angle (the ECU reports the fault).
    SteeringStuck,
    /// The steering actuator loses its torque: the front wheels castor freely.
    SteeringFree,
    /// The steering ECU falls silent (no feedback; the actuator holds its angle).
    SteeringSilent,
}

impl FaultKind {
    /// The steering failure this kind injects (`None`: an inverter fault).
    pub fn steering(self) -> Option<SteeringFailure> {
        match self {
            FaultKind::SteeringStuck => Some(SteeringFailure::Stuck),
            FaultKind::SteeringFree => Some(SteeringFailure::Free),
            FaultKind::SteeringSilent => Some(SteeringFailure::Silent),
            FaultKind::Motor | FaultKind::SilentInverter | FaultKind::BadCrc => None,
        }
    }
}

/// A wheel position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Wheel {
    FL,
    FR,
    RL,
    RR,
}

impl Wheel {
    /// Index in the FL, FR, RL, RR order.
    pub fn index(self) -> usize {
        self as usize
    }

    pub fn parse(s: &str) -> Option<Self> {
        Some(match s.to_ascii_uppercase().as_str() {
            "FL" => Wheel::FL,
            "FR" => Wheel::FR,
            "RL" => Wheel::RL,
            "RR" => Wheel::RR,
            _ => return None,
        })
    }
}

/// `[initial]`: pose and velocities at t = 0 (all default to 0; `vx_mps` defaults to the
/// speed profile's target at the start).
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    #[serde(default)]
    pub x_m: f64,
    #[serde(default)]
    pub y_m: f64,
    #[serde(default)]
    pub yaw_rad: f64,
    pub vx_mps: Option<f64>,
    #[serde(default)]
    pub vy_mps: f64,
    #[serde(default)]
    pub yaw_rate_radps: f64,
}

impl Scenario {
    /// The initial state of the run.
    pub fn initial_state(&self) -> State {
        let i = &self.initial;
        let vx = i.vx_mps.unwrap_or_else(|| self.speed.target_mps(0.0, 0.0));
        State::at(i.x_m, i.y_m, i.yaw_rad, vx, i.vy_mps, i.yaw_rate_radps)
    }

    /// The faults active at time `t_s`.
    pub fn faults_at(&self, t_s: f64) -> ActuatorFaults {
        faults_at(&self.faults, t_s)
    }

    /// The simulated sensors of this scenario, sampled every `period_s`.
    pub fn sensor_model(&self, period_s: f64) -> SensorModel {
        SensorModel::new(self.sensors, self.sensor_faults.clone(), period_s)
    }

    /// The reference path as an arc-length curve.
    pub fn build_path(&self) -> Path {
        Path::from_spec(&self.path)
    }
}

impl Validate for Scenario {
    fn validate(&self) -> Result<(), FieldError> {
        if self.name.trim().is_empty() {
            return Err(FieldError::new("name", "\"\"", "allowed: a non-empty name"));
        }
        check_positive("duration_s", self.duration_s, 3600.0)?;
        self.path.validate().map_err(|e| e.within("path"))?;
        self.speed.validate().map_err(|e| e.within("speed"))?;
        self.friction.validate().map_err(|e| e.within("friction"))?;
        let i = &self.initial;
        (|| {
            check_range("x_m", i.x_m, -1.0e6, 1.0e6)?;
            check_range("y_m", i.y_m, -1.0e6, 1.0e6)?;
            check_range("yaw_rad", i.yaw_rad, -10.0, 10.0)?;
            if let Some(vx) = i.vx_mps {
                check_range("vx_mps", vx, 0.0, 100.0)?;
            }
            check_range("vy_mps", i.vy_mps, -20.0, 20.0)?;
            check_range("yaw_rate_radps", i.yaw_rate_radps, -5.0, 5.0)
        })()
        .map_err(|e| e.within("initial"))?;
        for (i, f) in self.faults.iter().enumerate() {
            (|| {
                match (f.kind.steering(), f.wheel) {
                    (None, None) => {
                        return Err(FieldError::new(
                            "wheel",
                            "(none)",
                            "allowed: FL, FR, RL or RR (an inverter fault names its wheel)",
                        ));
                    }
                    (Some(_), Some(w)) => {
                        return Err(FieldError::new(
                            "wheel",
                            format!("{w:?}"),
                            "allowed: none (a steering fault has no wheel)",
                        ));
                    }
                    _ => {}
                }
                check_range("at_s", f.at_s, 0.0, self.duration_s)?;
                match f.until_s {
                    Some(u) if u.is_nan() || u <= f.at_s => Err(FieldError::new(
                        "until_s",
                        u,
                        format!("allowed: after at_s = {}", f.at_s),
                    )),
                    _ => Ok(()),
                }
            })()
            .map_err(|e| e.within(&format!("faults[{i}]")))?;
        }
        self.sensors.validate().map_err(|e| e.within("sensors"))?;
        validate_faults(&self.sensor_faults, self.duration_s)
    }
}

/// The actuator faults of the schedule `faults` in effect at `t_s`.
pub fn faults_at(faults: &[FaultSpec], t_s: f64) -> ActuatorFaults {
    let mut a = ActuatorFaults::default();
    for f in faults {
        if t_s < f.at_s || f.until_s.is_some_and(|u| t_s >= u) {
            continue;
        }
        if let Some(steering) = f.kind.steering() {
            a.steering = Some(steering);
            continue;
        }
        // validated: an inverter fault names its wheel
        let Some(w) = f.wheel.map(Wheel::index) else {
            continue;
        };
        match f.kind {
            FaultKind::Motor => a.motor[w] = true,
            FaultKind::SilentInverter => a.silent_inverter[w] = true,
            FaultKind::BadCrc => a.bad_crc[w] = true,
            FaultKind::SteeringStuck | FaultKind::SteeringFree | FaultKind::SteeringSilent => {}
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddev_vehicle::config::Load;
    use ddev_vehicle::config::parse_toml;

    const DLC: &str = r#"
name = "dlc"
duration_s = 8.0
[path]
kind = "double_lane_change"
length_m = 250.0
[speed]
kind = "constant"
speed_kmh = 62.0
[friction]
kind = "uniform"
mu = 0.6
"#;

    fn err(text: &str) -> String {
        parse_toml::<Scenario>(text, std::path::Path::new("s.toml"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_scenario_loads_with_defaults() {
        let s: Scenario = parse_toml(DLC, std::path::Path::new("s.toml")).unwrap();
        assert!((s.initial_state().vx_mps - 62.0 / 3.6).abs() < 1e-12);
        assert!(s.build_path().length() > 240.0);
    }

    #[test]
    fn every_scenario_in_configs_loads() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../configs/scenarios");
        let mut n = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "toml") {
                Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= 5, "found {n} scenarios");
    }

    #[test]
    fn bad_scenarios_are_refused_with_file_field_and_range() {
        let cases = [
            (
                DLC.replace("mu = 0.6", "mu = 0.0"),
                "s.toml: friction.mu = 0: allowed: (0, 1.5]",
            ),
            (
                DLC.replace("mu = 0.6", "mu = -0.2"),
                "s.toml: friction.mu = -0.2",
            ),
            (
                DLC.replace("speed_kmh = 62.0", "speed_kmh = -10.0"),
                "s.toml: speed.speed_kmh = -10: allowed: [0, 300]",
            ),
            (
                DLC.replace("duration_s = 8.0", "duration_s = 8.0\ndurations = 3"),
                "s.toml:4: durations: unknown field",
            ),
            (
                DLC.replace("duration_s = 8.0\n", ""),
                "s.toml:1: (top level): missing field `duration_s`",
            ),
            (
                DLC.replace("speed_kmh = 62.0", "speed_kmh = \"fast\""),
                "s.toml:9: speed.speed_kmh: invalid type",
            ),
            (
                DLC.replace(
                    "kind = \"double_lane_change\"\nlength_m = 250.0",
                    "kind = \"points\"\npoints = [[0.0, 0.0]]",
                ),
                "s.toml: path.points = 1 point(s): allowed: at least 2 points",
            ),
            (
                DLC.replace("kind = \"uniform\"", "kind = \"icy\""),
                "s.toml:11: friction.kind: unknown variant `icy`",
            ),
        ];
        for (text, want) in cases {
            let got = err(&text);
            assert!(got.starts_with(want), "got {got:?}\nwant {want:?}");
            assert!(!got.contains('\n'));
        }
    }
}
