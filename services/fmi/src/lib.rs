//! The controller stack as an FMI 2.0 co-simulation FMU (issue 21): the AMPC, DYC, speed
//! loop and allocator cores — [`ddev_sim::ControlStack`], the code `ddev sim` runs — behind
//! the FMI C interface, one control tick per `fmi2DoStep`.
//!
//! - [`variables`]: the inputs, parameters and outputs (one table for the XML and the calls);
//! - [`controller`]: the life cycle and the step, without the C boundary;
//! - [`ffi`]: the `fmi2*` functions, exported by the shared library (the `ddev-fmu` crate,
//!   `libddev_fmu.so`);
//! - [`description`], [`package`]: `modelDescription.xml` and the `.fmu` archive of
//!   `ddev export-fmu`.

pub mod controller;
pub mod description;
pub mod ffi;
pub mod host;
pub mod instance;
pub mod package;
pub mod plant;
pub mod table;
