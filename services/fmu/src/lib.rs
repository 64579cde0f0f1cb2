//! The FMU's shared library, `libddev_fmu.so` (`cargo build --profile fmu -p ddev-fmu`), and
//! for Windows `ddev_fmu.dll` (the same with `--target x86_64-pc-windows-gnu`): the `fmi2*`
//! functions of [`ddev_fmi::ffi`] exported from a cdylib. The FMI's `modelIdentifier` is this
//! library's name (`ddev_fmu`).

pub use ddev_fmi::ffi;
