//! What a user asks to run, in plain types: a [`Variant`] (the controllers, their files, the
//! faults and the state source) and the [`Fault`]s of `--fault`, one grammar for `ddev sim`
//! and `ddev run`. The command line declares its flags once and converts them into these;
//! the studies, the FMU export and the process launcher take them.

pub mod fault;
mod plant_fmu;
mod summary;
mod variant;

pub use fault::Fault;
pub use plant_fmu::plant_fmu;
pub use summary::{print_cones, print_summary, summary_json};
pub use variant::{Controller, Variant, load_scenario, load_vehicle};
