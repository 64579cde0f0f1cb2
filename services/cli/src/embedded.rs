//! The default configuration compiled into the binary, so `ddev` runs from anywhere with no
//! set-up. Each is the file of the same name under `configs/`; a path given on the command
//! line replaces it.

use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_vehicle::config::{Validate, load_toml, parse_toml};
use serde::de::DeserializeOwned;

macro_rules! embed {
    ($name:ident, $path:literal) => {
        pub const $name: (&str, &str) = ($path, include_str!(concat!("../../../", $path)));
    };
}

embed!(SCENARIO_DLC_72, "configs/scenarios/dlc_72kmh.toml");
embed!(
    SCENARIO_OPEN_LOOP,
    "configs/scenarios/step_steer_72kmh.toml"
);
embed!(AMPC, "configs/controllers/ampc.toml");
embed!(AMPC_PAPER, "configs/controllers/ampc_paper.toml");
embed!(LTV_MPC_40, "configs/controllers/ltv_mpc_40kmh.toml");
embed!(DYC, "configs/controllers/dyc.toml");
embed!(ALLOCATOR, "configs/controllers/allocator.toml");
embed!(ESTIMATOR, "configs/controllers/estimator.toml");
embed!(BRIDGE, "configs/can/bridge.toml");
embed!(DEPLOY_LOCKSTEP, "configs/deploy/lockstep.toml");

/// Load `path`, or the embedded `default` when `path` is `None`.
pub fn load_or<T: DeserializeOwned + Validate>(
    path: Option<&PathBuf>,
    default: (&str, &str),
) -> anyhow::Result<T> {
    match path {
        Some(p) => Ok(load_toml(p)?),
        None => parse_toml(default.1, Path::new(&format!("{} (embedded)", default.0)))
            .with_context(|| "embedded default"),
    }
}
