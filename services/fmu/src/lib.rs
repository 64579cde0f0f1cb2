//! The FMU's shared library, `libddev_fmu.so` (`cargo build --profile fmu -p ddev-fmu`):
//! the `fmi2*` functions of [`ddev_fmi::ffi`] exported from a cdylib. The FMI's
//! `modelIdentifier` is this library's name (`ddev_fmu`).

pub use ddev_fmi::ffi;
