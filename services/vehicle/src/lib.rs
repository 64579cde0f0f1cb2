//! Vehicle models shared by the plant and the controllers.
//!
//! - [`params`]: Table 1 of the paper plus the values it leaves open (`configs/vehicle/`);
//! - [`tire`]: the brush lateral force of eq. 3 and the effective cornering stiffness;
//! - [`single_track`]: the 3-DOF model of eq. 7, Jacobians (eq. 9-10), eq. 11-13;
//! - [`two_dof`]: the 2-DOF (β, φ̇) model of eq. 20-21;
//! - [`path`], [`speed_profile`], [`friction`]: what a scenario asks the vehicle to follow on
//!   which road, together the [`mission`] every controller reads;
//! - [`state`]: the one vehicle state all stages share, and the solver status;
//! - [`columns`]: the state's columns (name, unit, description, accessor) that files and
//!   FMUs carry;
//! - [`sensors`]: the readings of the vehicle's sensors in one tick;
//! - [`config`]: TOML loading with one-line errors that name file, field and range.
//!
//! Pure and deterministic: no clock, no I/O beyond reading a config file, no logging.

pub use ddev_config as config;
pub mod columns;
pub mod faults;
pub mod friction;
pub mod mission;
pub mod params;
pub mod path;
pub mod sensors;
pub mod single_track;
pub mod speed_profile;
pub mod state;
pub mod tire;
pub mod two_dof;

pub use config::{ConfigError, FieldError, Validate};
pub use faults::{ActuatorFaults, SteeringFailure};
pub use friction::Friction;
pub use mission::Mission;
pub use params::{GRAVITY_MPS2, VehicleParams};
pub use path::{Path, PathPoint, PathSpec, Projection};
pub use sensors::{GnssReading, SIM_EPOCH_UNIX_S, SensorFrame, SensorLink, StateSource, Validity};
pub use speed_profile::SpeedProfile;
pub use state::{SolverStatus, State};
