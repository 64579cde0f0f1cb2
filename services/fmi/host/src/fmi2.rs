//! The C types of fmi2FunctionTypes.h that both sides of the interface share: the status a
//! call returns and the callbacks a host hands to an FMU at instantiation. The exported
//! functions of our own FMUs (ddev-fmi's `ffi`) take them as any FMU does.

use std::ffi::{c_char, c_int, c_void};

/// fmi2Status.
pub type Status = c_int;
pub const OK: Status = 0;
pub const WARNING: Status = 1;
pub const DISCARD: Status = 2;
pub const ERROR: Status = 3;
pub const FATAL: Status = 4;

/// fmi2CallbackLogger: printf-style, so C-variadic.
pub type Logger =
    unsafe extern "C" fn(*mut c_void, *const c_char, Status, *const c_char, *const c_char, ...);

/// fmi2CallbackFunctions.
#[repr(C)]
pub struct CallbackFunctions {
    pub logger: Option<Logger>,
    pub allocate_memory: *const c_void,
    pub free_memory: *const c_void,
    pub step_finished: *const c_void,
    pub component_environment: *mut c_void,
}
