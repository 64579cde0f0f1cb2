//! An FMU's shared library, loaded with `dlopen`, and one co-simulation instance of it: the
//! FMI 2.0 calls a host needs, each status checked, the FMU's log kept for the error.

use std::ffi::{CStr, CString, c_char, c_int, c_uint, c_void};
use std::path::Path;
use std::sync::Mutex;

use super::HostError;
use crate::fmi2::CallbackFunctions;

type Instantiate = unsafe extern "C" fn(
    *const c_char,
    c_int,
    *const c_char,
    *const c_char,
    *const CallbackFunctions,
    c_int,
    c_int,
) -> *mut c_void;
type FreeInstance = unsafe extern "C" fn(*mut c_void);
type SetupExperiment = unsafe extern "C" fn(*mut c_void, c_int, f64, f64, c_int, f64) -> c_int;
type Plain = unsafe extern "C" fn(*mut c_void) -> c_int;
type SetReal = unsafe extern "C" fn(*mut c_void, *const c_uint, usize, *const f64) -> c_int;
type GetReal = unsafe extern "C" fn(*mut c_void, *const c_uint, usize, *mut f64) -> c_int;
type DoStep = unsafe extern "C" fn(*mut c_void, f64, f64, c_int) -> c_int;

unsafe extern "C" {
    /// logger.c: formats the message, calls [`ddev_fmi2_log_sink`].
    fn ddev_fmi2_logger(
        env: *mut c_void,
        instance: *const c_char,
        status: c_int,
        category: *const c_char,
        format: *const c_char,
        ...
    );
}

/// The FMU's last log lines (a refused call reports them).
#[derive(Debug, Default)]
pub struct Log(Mutex<Vec<String>>);

const LOG_LINES: usize = 16;

impl Log {
    fn tail(&self) -> String {
        self.0.lock().map(|l| l.join(" | ")).unwrap_or_default()
    }
}

/// Called by logger.c with the formatted message.
///
/// # Safety
/// `env` is the `Log` this host registered; the strings are NUL-terminated or null.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn ddev_fmi2_log_sink(
    env: *mut c_void,
    _instance: *const c_char,
    status: c_int,
    _category: *const c_char,
    message: *const c_char,
) {
    // SAFETY: the caller's contract.
    let (Some(log), false) = (unsafe { env.cast::<Log>().as_ref() }, message.is_null()) else {
        return;
    };
    // SAFETY: checked not null; NUL-terminated by vsnprintf.
    let text = unsafe { CStr::from_ptr(message) }.to_string_lossy();
    let kind = ["ok", "warning", "discard", "error", "fatal", "pending"]
        .get(status as usize)
        .copied()
        .unwrap_or("?");
    if let Ok(mut lines) = log.0.lock() {
        if lines.len() == LOG_LINES {
            lines.remove(0);
        }
        lines.push(format!("[{kind}] {text}"));
    }
}

extern "C" fn allocate(n: usize, size: usize) -> *mut c_void {
    // SAFETY: calloc has no preconditions; the FMU frees with `free_memory`.
    unsafe { libc::calloc(n, size) }
}

extern "C" fn free_memory(p: *mut c_void) {
    // SAFETY: `p` came from `allocate` (calloc) or is null.
    unsafe { libc::free(p) }
}

/// One instance of a loaded FMU; freed (and the library closed) when dropped.
pub struct Instance {
    handle: *mut c_void,
    comp: *mut c_void,
    free_instance: FreeInstance,
    terminate: Plain,
    set_real: SetReal,
    get_real: GetReal,
    do_step: DoStep,
    stepping: bool,
    // boxed: the FMU may keep pointers to both for the instance's lifetime
    log: Box<Log>,
    callbacks: Box<CallbackFunctions>,
}

// SAFETY: the instance is used from one thread at a time (it moves with the simulation that
// owns it; FMI 2.0 allows calls from any thread when they are not concurrent).
unsafe impl Send for Instance {}

impl std::fmt::Debug for Instance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("fmi2 instance")
    }
}

fn dl_error() -> String {
    // SAFETY: dlerror returns null or a NUL-terminated string valid until the next dl call.
    let e = unsafe { libc::dlerror() };
    if e.is_null() {
        "unknown error".into()
    } else {
        // SAFETY: as above.
        unsafe { CStr::from_ptr(e) }.to_string_lossy().into_owned()
    }
}

fn cstring(s: &str) -> CString {
    CString::new(s.replace('\0', "")).unwrap_or_default()
}

/// The FMI 2.0 functions a host calls, looked up in an open library.
struct Functions {
    instantiate: Instantiate,
    setup: SetupExperiment,
    enter: Plain,
    exit: Plain,
    free_instance: FreeInstance,
    terminate: Plain,
    set_real: SetReal,
    get_real: GetReal,
    do_step: DoStep,
}

impl Functions {
    /// Every function, in the order of the life cycle; `Err` names the first one missing.
    fn of(handle: *mut c_void) -> Result<Self, &'static str> {
        macro_rules! sym {
            ($name:literal, $ty:ty) => {{
                // SAFETY: `handle` is open; the symbol name is NUL-terminated.
                let p = unsafe { libc::dlsym(handle, concat!($name, "\0").as_ptr().cast()) };
                if p.is_null() {
                    return Err($name);
                }
                // SAFETY: an FMI 2.0 library exports this function with this signature.
                unsafe { std::mem::transmute::<*mut c_void, $ty>(p) }
            }};
        }
        Ok(Self {
            instantiate: sym!("fmi2Instantiate", Instantiate),
            setup: sym!("fmi2SetupExperiment", SetupExperiment),
            enter: sym!("fmi2EnterInitializationMode", Plain),
            exit: sym!("fmi2ExitInitializationMode", Plain),
            free_instance: sym!("fmi2FreeInstance", FreeInstance),
            terminate: sym!("fmi2Terminate", Plain),
            set_real: sym!("fmi2SetReal", SetReal),
            get_real: sym!("fmi2GetReal", GetReal),
            do_step: sym!("fmi2DoStep", DoStep),
        })
    }
}

/// `dlopen` the library at `library` with every function a host calls.
fn open_library(library: &Path) -> Result<(*mut c_void, Functions), HostError> {
    let lib_err = |why: String| HostError::Library {
        path: library.to_path_buf(),
        why,
    };
    let path = cstring(&library.display().to_string());
    // SAFETY: a NUL-terminated path; the library's initialisers run (it is the FMU's).
    let handle = unsafe { libc::dlopen(path.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
    if handle.is_null() {
        return Err(lib_err(dl_error()));
    }
    match Functions::of(handle) {
        Ok(f) => Ok((handle, f)),
        Err(name) => {
            // SAFETY: opened above, nothing of it in use.
            unsafe { libc::dlclose(handle) };
            Err(lib_err(format!("no function {name}")))
        }
    }
}

impl Instance {
    /// Load `library`, instantiate the co-simulation model `guid` with `resources`, and run
    /// it through initialisation (start time 0).
    pub fn new(
        library: &Path,
        guid: &str,
        resources: &Path,
        name: &str,
    ) -> Result<Self, HostError> {
        let (handle, f) = open_library(library)?;
        let log = Box::<Log>::default();
        let mut inst = Self {
            handle,
            comp: std::ptr::null_mut(),
            free_instance: f.free_instance,
            terminate: f.terminate,
            set_real: f.set_real,
            get_real: f.get_real,
            do_step: f.do_step,
            stepping: false,
            callbacks: Box::new(CallbackFunctions {
                logger: Some(ddev_fmi2_logger),
                allocate_memory: allocate as *const c_void,
                free_memory: free_memory as *const c_void,
                step_finished: std::ptr::null(),
                // the boxed log's address: it stays put when the box moves into `inst`
                component_environment: (&*log as *const Log).cast_mut().cast(),
            }),
            log,
        };
        inst.instantiate(f.instantiate, name, guid, resources)?;
        inst.initialise(&f)?;
        Ok(inst)
    }

    /// fmi2Instantiate: a co-simulation instance named `name` of the model `guid`, its
    /// resources at `resources`, the log and the memory callbacks ours.
    fn instantiate(
        &mut self,
        instantiate: Instantiate,
        name: &str,
        guid: &str,
        resources: &Path,
    ) -> Result<(), HostError> {
        let uri = cstring(&format!("file://{}", resources.display()));
        let (name, guid) = (cstring(name), cstring(guid));
        // SAFETY: FMI 2.0: NUL-terminated strings, callbacks valid while the instance lives.
        self.comp = unsafe {
            instantiate(
                name.as_ptr(),
                1,
                guid.as_ptr(),
                uri.as_ptr(),
                &*self.callbacks,
                0,
                0,
            )
        };
        if self.comp.is_null() {
            return Err(self.refused("fmi2Instantiate", None));
        }
        Ok(())
    }

    /// Set up the experiment (start time 0, no stop time) and pass initialisation mode.
    fn initialise(&mut self, f: &Functions) -> Result<(), HostError> {
        // SAFETY: `comp` is a live instance; FMI 2.0 call order.
        self.check("fmi2SetupExperiment", unsafe {
            (f.setup)(self.comp, 0, 0.0, 0.0, 0, 0.0)
        })?;
        // SAFETY: as above.
        self.check("fmi2EnterInitializationMode", unsafe {
            (f.enter)(self.comp)
        })?;
        // SAFETY: as above.
        self.check("fmi2ExitInitializationMode", unsafe { (f.exit)(self.comp) })?;
        self.stepping = true;
        Ok(())
    }

    fn refused(&self, call: &'static str, status: Option<c_int>) -> HostError {
        HostError::Call {
            call,
            status: status.map_or("no instance".to_string(), |s| {
                ["ok", "warning", "discard", "error", "fatal", "pending"]
                    .get(s as usize)
                    .map_or(format!("status {s}"), |n| format!("fmi2{}", capitalise(n)))
            }),
            log: self.log.tail(),
        }
    }

    /// fmi2OK and fmi2Warning pass; anything else is refused with the FMU's log.
    fn check(&self, call: &'static str, status: c_int) -> Result<(), HostError> {
        match status {
            0 | 1 => Ok(()),
            s => Err(self.refused(call, Some(s))),
        }
    }

    pub fn set_real(&mut self, vr: &[u32], values: &[f64]) -> Result<(), HostError> {
        let n = vr.len().min(values.len());
        // SAFETY: `comp` is live; both arrays hold `n` elements.
        let s = unsafe { (self.set_real)(self.comp, vr.as_ptr(), n, values.as_ptr()) };
        self.check("fmi2SetReal", s)
    }

    pub fn get_real(&mut self, vr: &[u32], values: &mut [f64]) -> Result<(), HostError> {
        let n = vr.len().min(values.len());
        // SAFETY: `comp` is live; both arrays hold `n` elements.
        let s = unsafe { (self.get_real)(self.comp, vr.as_ptr(), n, values.as_mut_ptr()) };
        self.check("fmi2GetReal", s)
    }

    pub fn do_step(&mut self, t_s: f64, h_s: f64) -> Result<(), HostError> {
        // SAFETY: `comp` is live and initialised.
        let s = unsafe { (self.do_step)(self.comp, t_s, h_s, 1) };
        self.check("fmi2DoStep", s)
    }
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: FMI 2.0 end of life: terminate a stepping instance, free it, then close the
        // library (nothing of it is used after).
        unsafe {
            if !self.comp.is_null() {
                if self.stepping {
                    (self.terminate)(self.comp);
                }
                (self.free_instance)(self.comp);
            }
            libc::dlclose(self.handle);
        }
    }
}
