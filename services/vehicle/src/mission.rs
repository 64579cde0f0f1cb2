//! What the controllers follow: the reference path, the speed profile and the road's friction
//! as they are told it. A scenario file holds it beside what only the plant reads (the
//! vehicle's start, its faults, its sensors, a vehicle FMU); a controller, the estimator or
//! the bridge reads just this part of the file, so that no node of the vehicle computer links
//! the plant.

use std::path::Path as FilePath;

use serde::Deserialize;

use crate::config::{ConfigError, FieldError, Validate};
use crate::{Friction, Path, PathSpec, SpeedProfile};

/// A scenario's `[path]`, `[speed]` and `[friction]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Mission {
    pub path: PathSpec,
    pub speed: SpeedProfile,
    pub friction: Friction,
}

impl Validate for Mission {
    fn validate(&self) -> Result<(), FieldError> {
        self.path.validate().map_err(|e| e.within("path"))?;
        self.speed.validate().map_err(|e| e.within("speed"))?;
        self.friction.validate().map_err(|e| e.within("friction"))
    }
}

/// A scenario file as a mission: its other tables and keys are the plant's (it checks them
/// when it reads the whole file); these three are checked here.
#[derive(Deserialize)]
struct MissionOfScenario {
    #[serde(flatten)]
    mission: Mission,
    #[serde(flatten)]
    _plant: toml::Table,
}

impl Validate for MissionOfScenario {
    fn validate(&self) -> Result<(), FieldError> {
        self.mission.validate()
    }
}

impl Mission {
    /// The mission of the scenario file at `path` (read within the config bound, its three
    /// tables checked, naming file, field and range).
    pub fn load(path: &FilePath) -> Result<Self, ConfigError> {
        crate::config::load_toml::<MissionOfScenario>(path).map(|m| m.mission)
    }

    /// The reference path as an arc-length curve.
    pub fn build_path(&self) -> Path {
        Path::from_spec(&self.path)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Every shipped scenario's mission is what the plant's full reading of the file holds
    /// (the plant crate's test checks the other half).
    #[test]
    fn a_scenario_file_reads_as_a_mission_and_a_bad_table_is_named() {
        let root = FilePath::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/scenarios"
        ));
        let mut n = 0;
        for e in std::fs::read_dir(root).unwrap().flatten() {
            let m = Mission::load(&e.path()).unwrap();
            assert!(m.build_path().length() > 10.0, "{}", e.path().display());
            n += 1;
        }
        assert!(n >= 5);
        let dir = std::env::temp_dir().join(format!("ddev-mission-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let bad = dir.join("bad.toml");
        std::fs::write(
            &bad,
            "name = \"x\"\n[path]\nkind = \"straight\"\nlength_m = 100.0\ntypo = 1\n\
             [speed]\nkind = \"constant\"\nvx_mps = 10.0\n[friction]\nkind = \"uniform\"\nmu = 0.6\n",
        )
        .unwrap();
        let e = Mission::load(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("typo"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
