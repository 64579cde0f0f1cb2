//! The default configuration compiled into the binary, so `ddev` runs from anywhere with no
//! set-up. Each is the file of the same name under `configs/`; a path given on the command
//! line replaces it.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use crate::{ConfigError, Validate, load_toml, parse_toml};

macro_rules! embed {
    ($name:ident, $path:literal) => {
        pub const $name: (&str, &str) = ($path, include_str!(concat!("../../../", $path)));
    };
}

embed!(SCENARIO_DLC_72, "configs/scenarios/dlc_72kmh.toml");
embed!(SCENARIO_ISO3888_1, "configs/scenarios/iso3888_1_80kmh.toml");
embed!(
    SCENARIO_OPEN_LOOP,
    "configs/scenarios/step_steer_72kmh.toml"
);
embed!(AMPC, "configs/controllers/ampc.toml");
embed!(AMPC_PAPER, "configs/controllers/ampc_paper.toml");
embed!(AMPC_MU, "configs/controllers/ampc_mu.toml");
embed!(LTV_MPC_40, "configs/controllers/ltv_mpc_40kmh.toml");
embed!(DYC, "configs/controllers/dyc.toml");
embed!(ALLOCATOR, "configs/controllers/allocator.toml");
embed!(ESTIMATOR, "configs/controllers/estimator.toml");
embed!(BRIDGE, "configs/can/bridge.toml");
embed!(DEPLOY_LOCKSTEP, "configs/deploy/lockstep.toml");
embed!(VEHICLE_PAPER, "configs/vehicle/paper.toml");

/// Load `path`, or the embedded `default` when `path` is `None` (its errors name it
/// `<file> (embedded)`).
pub fn load_or<T: DeserializeOwned + Validate>(
    path: Option<&PathBuf>,
    default: (&str, &str),
) -> Result<T, ConfigError> {
    match path {
        Some(p) => load_toml(p),
        None => parse_toml(default.1, Path::new(&format!("{} (embedded)", default.0))),
    }
}
