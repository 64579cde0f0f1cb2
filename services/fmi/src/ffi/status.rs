//! The status queries, the asynchronous cancel and what the model descriptions declare
//! unsupported (FMU state, derivatives): each answers with its FMI status.

use std::ffi::{c_char, c_int, c_uint, c_void};

use super::{DISCARD, ERROR, LAST_SUCCESSFUL_TIME, OK, Status, TERMINATED, with};
use crate::instance::Phase;

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> Status {
    with(c, |i| {
        i.log(ERROR, c"logError", "fmi2CancelStep: steps are synchronous");
        ERROR
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut Status,
) -> Status {
    with(c, |_| DISCARD)
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, kind: c_int, value: *mut f64) -> Status {
    with(c, |i| {
        if kind != LAST_SUCCESSFUL_TIME || value.is_null() {
            return DISCARD;
        }
        // SAFETY: checked not null; the FMI contract.
        unsafe { *value = i.comp.time_s() };
        OK
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut c_int,
) -> Status {
    with(c, |_| DISCARD)
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: *mut c_void,
    kind: c_int,
    value: *mut c_int,
) -> Status {
    with(c, |i| {
        if kind != TERMINATED || value.is_null() {
            return DISCARD;
        }
        // SAFETY: checked not null; the FMI contract.
        unsafe { *value = c_int::from(i.comp.phase() == Phase::Terminated) };
        OK
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: *mut c_void,
    _kind: c_int,
    _value: *mut *const c_char,
) -> Status {
    with(c, |_| DISCARD)
}

macro_rules! unsupported {
    ($name:ident, $what:literal, $($arg:ident: $ty:ty),*) => {
        /// Not supported (the model description says so): fmi2Error.
        ///
        /// # Safety
        /// FMI 2.0.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(c: *mut c_void, $(_: $ty),*) -> Status {
            with(c, |i| {
                i.log(ERROR, c"logError", concat!(stringify!($name), ": ", $what));
                ERROR
            })
        }
    };
}

unsupported!(fmi2GetFMUstate, "FMU state is not supported", s: *mut *mut c_void);
unsupported!(fmi2SetFMUstate, "FMU state is not supported", s: *mut c_void);
unsupported!(fmi2FreeFMUstate, "FMU state is not supported", s: *mut *mut c_void);
unsupported!(fmi2SerializedFMUstateSize, "FMU state is not supported", s: *mut c_void, n: *mut usize);
unsupported!(fmi2SerializeFMUstate, "FMU state is not supported", s: *mut c_void, b: *mut c_char, n: usize);
unsupported!(fmi2DeSerializeFMUstate, "FMU state is not supported", b: *const c_char, n: usize, s: *mut *mut c_void);
unsupported!(fmi2GetDirectionalDerivative, "no directional derivatives", a: *const c_uint, na: usize, b: *const c_uint, nb: usize, dv: *const f64, df: *mut f64);
unsupported!(fmi2SetRealInputDerivatives, "inputs are not interpolated", vr: *const c_uint, n: usize, o: *const c_int, v: *const f64);
unsupported!(fmi2GetRealOutputDerivatives, "no output derivatives", vr: *const c_uint, n: usize, o: *const c_int, v: *mut f64);
