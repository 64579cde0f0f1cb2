//! `fmi2Get*` and `fmi2Set*`: each value reference through the model's table, its type and
//! causality checked (a refused one is logged and fails the instance).

use std::ffi::{CString, c_char, c_int, c_uint, c_void};

use super::{OK, Status, slice, slice_mut, text, with};
use crate::instance::{FmuError, Value};

macro_rules! get_set {
    ($get:ident, $set:ident, $variant:ident, $c:ty, $kind:expr, $to_c:expr, $from_c:expr) => {
        /// # Safety
        /// FMI 2.0: `vr` and `value` point to `n` elements.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $get(
            c: *mut c_void,
            vr: *const c_uint,
            n: usize,
            value: *mut $c,
        ) -> Status {
            with(c, |i| {
                // SAFETY: the FMI contract.
                let (Some(refs), Some(out)) =
                    (unsafe { slice(vr, n) }, unsafe { slice_mut(value, n) })
                else {
                    return i.report(Err(FmuError::Unsupported("null array")));
                };
                for (k, &r) in refs.iter().enumerate() {
                    match i.comp.get(r, &$kind) {
                        Ok(Value::$variant(x)) => out[k] = $to_c(x),
                        Ok(_) => {
                            return i.report(Err(FmuError::Unsupported("value of another type")));
                        }
                        Err(e) => return i.report(Err(e)),
                    }
                }
                OK
            })
        }

        /// # Safety
        /// FMI 2.0: `vr` and `value` point to `n` elements.
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $set(
            c: *mut c_void,
            vr: *const c_uint,
            n: usize,
            value: *const $c,
        ) -> Status {
            with(c, |i| {
                // SAFETY: the FMI contract.
                let (Some(refs), Some(input)) =
                    (unsafe { slice(vr, n) }, unsafe { slice(value, n) })
                else {
                    return i.report(Err(FmuError::Unsupported("null array")));
                };
                for (&r, &x) in refs.iter().zip(input) {
                    if let Err(e) = i.comp.set(r, Value::$variant($from_c(x))) {
                        return i.report(Err(e));
                    }
                }
                OK
            })
        }
    };
}

get_set!(
    fmi2GetReal,
    fmi2SetReal,
    Real,
    f64,
    Value::Real(0.0),
    |v: f64| v,
    |v: f64| v
);
get_set!(
    fmi2GetInteger,
    fmi2SetInteger,
    Integer,
    c_int,
    Value::Integer(0),
    |v: i32| v,
    |v: c_int| v
);
get_set!(
    fmi2GetBoolean,
    fmi2SetBoolean,
    Boolean,
    c_int,
    Value::Boolean(false),
    c_int::from,
    |v: c_int| v != 0
);

/// # Safety
/// FMI 2.0: `vr` and `value` point to `n` elements; the strings stay valid until the next
/// call on this instance.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *mut *const c_char,
) -> Status {
    with(c, |i| {
        // SAFETY: the FMI contract.
        let (Some(refs), Some(out)) = (unsafe { slice(vr, n) }, unsafe { slice_mut(value, n) })
        else {
            return i.report(Err(FmuError::Unsupported("null array")));
        };
        i.strings.clear();
        for (k, &r) in refs.iter().enumerate() {
            match i.comp.get(r, &Value::String(String::new())) {
                Ok(Value::String(s)) => {
                    let s = CString::new(s).unwrap_or_default();
                    out[k] = s.as_ptr();
                    i.strings.push(s);
                }
                Ok(_) => return i.report(Err(FmuError::Unsupported("value of another type"))),
                Err(e) => return i.report(Err(e)),
            }
        }
        OK
    })
}

/// # Safety
/// FMI 2.0: `vr` and `value` point to `n` elements, each a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    vr: *const c_uint,
    n: usize,
    value: *const *const c_char,
) -> Status {
    with(c, |i| {
        // SAFETY: the FMI contract.
        let (Some(refs), Some(input)) = (unsafe { slice(vr, n) }, unsafe { slice(value, n) })
        else {
            return i.report(Err(FmuError::Unsupported("null array")));
        };
        for (&r, &p) in refs.iter().zip(input) {
            // SAFETY: the FMI contract.
            let s = unsafe { text(p) }.unwrap_or_default();
            if let Err(e) = i.comp.set(r, Value::String(s)) {
                return i.report(Err(e));
            }
        }
        OK
    })
}
