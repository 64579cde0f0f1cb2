//! FMI 2.0 co-simulation, the export side: the controller stack as an FMU — the AMPC, DYC,
//! speed loop and allocator cores of [`ddev_sim::ControlStack`], the code `ddev sim` runs,
//! behind the FMI C interface, one control tick per `fmi2DoStep` — and our plant as an FMU.
//!
//! - [`controller`], [`plant`]: the two models' life cycle and step, without the C boundary;
//! - [`instance`]: what both share between the C calls and a model (phases, values, errors);
//! - [`ffi`]: the `fmi2*` functions, exported by the shared library (the `ddev-fmu` crate,
//!   `libddev_fmu.so`);
//! - [`description`], [`package`]: `modelDescription.xml` and the `.fmu` archive of
//!   `ddev export-fmu`.
//!
//! The host side — a vehicle FMU loaded and stepped as the plant — is the crate
//! `ddev-fmi-host`, re-exported here as [`host`], with the variable [`table`] both sides
//! write their models in. It links no controller, so the plant process depends on it alone.

pub use ddev_fmi_host as host;
pub use ddev_fmi_host::table;

pub mod controller;
pub mod description;
pub mod ffi;
pub mod instance;
pub mod package;
pub mod plant;
