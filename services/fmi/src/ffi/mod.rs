//! The FMI 2.0 C interface (fmi2Functions.h, co-simulation) of both our models. Every entry
//! point checks its pointers, runs the instance's model inside `catch_unwind` (a panic ends as
//! fmi2Fatal, never across the C boundary) and reports a refused call through the master's
//! logger. Here: instantiation, the life cycle and the step; [`values`]: `fmi2Get*`/`fmi2Set*`;
//! [`status`]: the status queries and what is not supported.

#![allow(non_snake_case)]

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use crate::controller::Controller;
use crate::instance::{Component, Fmu, FmuError, Model, Stepped};
use crate::plant::PlantModel;
use crate::table::guid;

pub mod status;
pub mod values;
pub use status::*;
pub use values::*;

pub use ddev_fmi_host::fmi2::{
    CallbackFunctions, DISCARD, ERROR, FATAL, Logger, OK, Status, WARNING,
};

const CO_SIMULATION: c_int = 1;
/// fmi2StatusKind
const LAST_SUCCESSFUL_TIME: c_int = 2;
const TERMINATED: c_int = 3;

/// The categories `fmi2SetDebugLogging` takes (also written to `modelDescription.xml`).
pub const LOG_CATEGORIES: [(&str, &str); 3] = [
    ("logError", "a call refused with fmi2Error or fmi2Fatal"),
    (
        "logWarning",
        "a step whose inputs were rejected (zero torque, angle held)",
    ),
    (
        "logInfo",
        "life cycle: configuration read, controllers built",
    ),
];

struct Instance {
    comp: Box<dyn Component>,
    name: CString,
    logger: Option<Logger>,
    env: *mut c_void,
    logging_on: bool,
    /// What `fmi2GetString` handed out: valid until the next call.
    strings: Vec<CString>,
}

impl Instance {
    fn log(&self, status: Status, category: &CStr, message: &str) {
        if status == OK && !self.logging_on {
            return;
        }
        let Some(logger) = self.logger else { return };
        // '#' starts a value-reference escape in FMI log messages
        let text = CString::new(message.replace('#', "##").replace('\0', " ")).unwrap_or_default();
        // SAFETY: the master's logger, called as fmi2CallbackLogger with a "%s" format and
        // one NUL-terminated string, so no text of ours is read as a format.
        unsafe {
            logger(
                self.env,
                self.name.as_ptr(),
                status,
                category.as_ptr(),
                c"%s".as_ptr(),
                text.as_ptr(),
            )
        };
    }

    /// The status of a call's result; a refused call is logged and leaves the instance failed.
    fn report(&mut self, r: Result<(), FmuError>) -> Status {
        match r {
            Ok(()) => OK,
            Err(e) => {
                self.log(ERROR, c"logError", &e.to_string());
                self.comp.fail();
                ERROR
            }
        }
    }
}

/// Run `f` on the instance behind `c` (fmi2Error for a null pointer, fmi2Fatal on a panic).
fn with(c: *mut c_void, f: impl FnOnce(&mut Instance) -> Status) -> Status {
    if c.is_null() {
        return ERROR;
    }
    let inst = c.cast::<Instance>();
    // SAFETY: `c` is what fmi2Instantiate returned and fmi2FreeInstance has not freed (the
    // FMI contract); the master calls one instance from one thread at a time.
    match catch_unwind(AssertUnwindSafe(|| f(unsafe { &mut *inst }))) {
        Ok(s) => s,
        Err(_) => {
            // SAFETY: as above; the closure's borrow ended with the unwind.
            let inst = unsafe { &mut *inst };
            inst.log(FATAL, c"logError", "internal error (panic) in the FMU");
            inst.comp.fail();
            FATAL
        }
    }
}

/// `n` elements at `p` (an empty slice for n = 0; None for a null pointer with n > 0).
///
/// # Safety
/// `p` points to `n` valid elements when not null.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    match (n, p.is_null()) {
        (0, _) => Some(&[]),
        (_, true) => None,
        // SAFETY: the caller's contract.
        _ => Some(unsafe { std::slice::from_raw_parts(p, n) }),
    }
}

/// # Safety
/// As [`slice`], writable.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    match (n, p.is_null()) {
        (0, _) => Some(&mut []),
        (_, true) => None,
        // SAFETY: the caller's contract.
        _ => Some(unsafe { std::slice::from_raw_parts_mut(p, n) }),
    }
}

/// The folder a `file://` resource URI names (`file:///a/b`, `file:/a/b`, `file://localhost/a/b`,
/// with %-escapes).
pub fn resource_dir(uri: &str) -> Result<PathBuf, FmuError> {
    let bad = || FmuError::Resources(uri.to_string());
    let rest = uri.strip_prefix("file:").ok_or_else(bad)?;
    let path = match rest.strip_prefix("//") {
        Some(r) => {
            let slash = r.find('/').ok_or_else(bad)?;
            match &r[..slash] {
                "" | "localhost" => &r[slash..],
                _ => return Err(bad()),
            }
        }
        None => rest,
    };
    let mut bytes = Vec::with_capacity(path.len());
    let mut it = path.bytes();
    while let Some(b) = it.next() {
        if b == b'%' {
            let hex = [it.next().ok_or_else(bad)?, it.next().ok_or_else(bad)?];
            let s = std::str::from_utf8(&hex).map_err(|_| bad())?;
            bytes.push(u8::from_str_radix(s, 16).map_err(|_| bad())?);
        } else {
            bytes.push(b);
        }
    }
    let s = String::from_utf8(bytes).map_err(|_| bad())?;
    Ok(PathBuf::from(native_path(&s, cfg!(windows))))
}

/// A URI's path as a path of this system: on Windows a drive letter follows the root slash
/// (`file:///C:/Models/x` is `C:/Models/x`, RFC 8089), and `/C:/Models/x` would name no folder.
fn native_path(path: &str, windows: bool) -> &str {
    let b = path.as_bytes();
    let drive = b.len() >= 3 && b[0] == b'/' && b[1].is_ascii_alphabetic() && b[2] == b':';
    if windows && drive { &path[1..] } else { path }
}

/// The instance of the model whose GUID is `guid` (None: no model of this binary).
fn component(guid_in: &str, dir: PathBuf) -> Option<Box<dyn Component>> {
    fn of<M: Model + 'static>(g: &str, dir: &Path) -> Option<Box<dyn Component>> {
        (g == guid(M::KIND, M::vars())).then(|| Box::new(Fmu::<M>::new(dir.to_path_buf())) as _)
    }
    of::<Controller>(guid_in, &dir).or_else(|| of::<PlantModel>(guid_in, &dir))
}

/// # Safety
/// `p` is null or a NUL-terminated string.
unsafe fn text(p: *const c_char) -> Option<String> {
    // SAFETY: the caller's contract.
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// # Safety
/// FMI 2.0: the strings are NUL-terminated, `functions` points to the callbacks.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    let made = catch_unwind(|| {
        // SAFETY: the FMI contract on the arguments.
        let (logger, env) = match unsafe { functions.as_ref() } {
            Some(f) => (f.logger, f.component_environment),
            None => (None, std::ptr::null_mut()),
        };
        // SAFETY: as above.
        let name = unsafe { text(instance_name) }.unwrap_or_default();
        let mut inst = Instance {
            comp: Box::new(Fmu::<Controller>::new(PathBuf::new())),
            name: CString::new(name).unwrap_or_default(),
            logger,
            env,
            logging_on: logging_on != 0,
            strings: Vec::new(),
        };
        // SAFETY: as above.
        let (guid_in, uri) = unsafe { (text(fmu_guid), text(resource_location)) };
        let checked = if fmu_type != CO_SIMULATION {
            Err(FmuError::Unsupported("this FMU is for co-simulation only"))
        } else {
            resource_dir(uri.as_deref().unwrap_or_default()).and_then(|dir| {
                component(guid_in.as_deref().unwrap_or_default(), dir).ok_or(
                    FmuError::Unsupported(
                        "GUID differs from this binary's: modelDescription.xml was written for another build",
                    ),
                )
            })
        };
        match checked {
            Ok(comp) => {
                inst.comp = comp;
                Box::into_raw(Box::new(inst)).cast::<c_void>()
            }
            Err(e) => {
                inst.log(ERROR, c"logError", &format!("fmi2Instantiate: {e}"));
                std::ptr::null_mut()
            }
        }
    });
    made.unwrap_or(std::ptr::null_mut())
}

/// # Safety
/// `c` is null or what fmi2Instantiate returned, not yet freed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: the FMI contract: freed once, by the owner.
        drop(unsafe { Box::from_raw(c.cast::<Instance>()) });
    }
}

/// # Safety
/// FMI 2.0 (`c` from fmi2Instantiate).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    logging_on: c_int,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Status {
    with(c, |i| {
        i.logging_on = logging_on != 0;
        OK
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tolerance_defined: c_int,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: c_int,
    _stop_time: f64,
) -> Status {
    with(c, |i| {
        let r = i.comp.setup_experiment(start_time);
        i.report(r)
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Status {
    with(c, |i| {
        let r = i.comp.enter_initialization();
        i.report(r)
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Status {
    with(c, |i| {
        let r = i.comp.exit_initialization();
        if r.is_ok() {
            i.log(OK, c"logInfo", "configuration read, controllers built");
        }
        i.report(r)
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Status {
    with(c, |i| {
        let r = i.comp.terminate();
        i.report(r)
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Status {
    with(c, |i| {
        i.comp.reset();
        OK
    })
}

/// # Safety
/// FMI 2.0.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: *mut c_void,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: c_int,
) -> Status {
    with(c, |i| {
        match i
            .comp
            .do_step(current_communication_point, communication_step_size)
        {
            Ok(Stepped::Done) => OK,
            Ok(Stepped::InputRejected(why)) => {
                // the line is formatted only for a master's logger (a step allocates nothing)
                if i.logger.is_some() {
                    i.log(
                        WARNING,
                        c"logWarning",
                        &format!(
                            "t = {current_communication_point} s: input rejected ({why}): safe \
                         output (no torque, angle held)"
                        ),
                    );
                }
                WARNING
            }
            Err(e) => i.report(Err(e)),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris_of_every_usual_form_name_the_folder() {
        for uri in [
            "file:///tmp/a%20b/resources",
            "file:/tmp/a%20b/resources",
            "file://localhost/tmp/a%20b/resources",
        ] {
            assert_eq!(
                resource_dir(uri).ok(),
                Some(PathBuf::from("/tmp/a b/resources")),
                "{uri}"
            );
        }
        // a Windows master's folder: the drive letter after the root slash
        assert_eq!(native_path("/C:/Models/x", true), "C:/Models/x");
        assert_eq!(native_path("/C:/Models/x", false), "/C:/Models/x");
        assert_eq!(native_path("/tmp/x", true), "/tmp/x");
        for bad in [
            "",
            "/tmp/x",
            "http://host/x",
            "file://host/x",
            "file:///x%2",
        ] {
            assert!(resource_dir(bad).is_err(), "{bad}");
        }
    }
}
