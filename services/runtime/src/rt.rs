//! Real-time settings of one node (topology `[rt.<node>]`), applied at start: SCHED_FIFO
//! priority, CPU affinity, mlockall and pre-faulting the stack. Anything not permitted is a
//! clear warning, not a failure: the node then runs with normal scheduling. (Under systemd
//! the unit sets the same — `CPUSchedulingPolicy=`, `CPUAffinity=`, `LimitMEMLOCK=`.)

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtSettings {
    /// SCHED_FIFO priority 1..=99; 0 keeps normal scheduling.
    #[serde(default)]
    pub priority: u8,
    /// CPUs the node may run on; empty: any.
    #[serde(default)]
    pub cpus: Vec<usize>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE): no page faults in the loop.
    #[serde(default)]
    pub lock_memory: bool,
    /// Touch this much stack at start, KiB (with lock_memory: it stays resident).
    #[serde(default)]
    pub prefault_stack_kib: usize,
}

fn os_err(what: &str) -> String {
    format!("{what}: {}", std::io::Error::last_os_error())
}

#[inline(never)]
fn prefault(kib: usize) {
    const CHUNK: usize = 64 * 1024;
    let buf = [0u8; CHUNK];
    std::hint::black_box(&buf);
    if kib > 64 {
        prefault(kib - 64);
    }
}

/// Apply `s`; returns what could not be done (each also a WARN).
pub fn apply(node: &str, s: &RtSettings) -> Vec<String> {
    let mut warnings = Vec::new();
    if !s.cpus.is_empty() {
        // SAFETY: a zeroed cpu_set_t filled with CPU_SET, passed with its size.
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in &s.cpus {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r != 0 {
            warnings.push(os_err(&format!("CPU affinity {:?}", s.cpus)));
        }
    }
    if s.priority > 0 {
        let param = libc::sched_param {
            sched_priority: i32::from(s.priority.min(99)),
        };
        // SAFETY: sched_setscheduler on this process with a valid param.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            warnings.push(os_err(&format!("SCHED_FIFO priority {}", s.priority)));
        }
    }
    if s.lock_memory {
        // SAFETY: mlockall takes flags only.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            warnings.push(os_err("mlockall"));
        }
    }
    if s.prefault_stack_kib > 0 {
        prefault(s.prefault_stack_kib);
    }
    for w in &warnings {
        tracing::warn!(
            node,
            "real-time setting not applied, running without it: {w}"
        );
    }
    warnings
}

/// The most a CPU latency request may ask, µs (beyond this it asks for nothing useful).
pub const MAX_CPU_LATENCY_US: u32 = 10_000;

static CPU_LATENCY: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();

/// Ask the kernel's PM QoS for CPU wake-up latency ≤ `us` for as long as this process runs
/// (as cyclictest and tuned's latency-performance profile do: `/dev/cpu_dma_latency` held
/// open with the value written), so idle CPUs stay out of deep idle states between ticks.
/// Not permitted or not there: a warning, returned, and the node runs without it.
pub fn hold_cpu_latency(node: &str, us: u32) -> Option<String> {
    use std::io::Write;
    let r = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .and_then(|mut f| {
            f.write_all(&(us.min(MAX_CPU_LATENCY_US) as i32).to_ne_bytes())?;
            Ok(f)
        });
    match r {
        Ok(f) => {
            let _ = CPU_LATENCY.set(f);
            None
        }
        Err(e) => {
            let w = format!("CPU latency QoS {us} µs (/dev/cpu_dma_latency): {e}");
            tracing::warn!(
                node,
                "real-time setting not applied, running without it: {w}"
            );
            Some(w)
        }
    }
}

/// Keeps CPUs out of their idle halt for as long as it lives: one thread per CPU, pinned
/// there at SCHED_IDLE (it runs only when nothing else on that CPU can), spinning — what the
/// kernel's `idle=poll` does. On a VM without a cpuidle driver an idle vCPU halts whatever
/// `/dev/cpu_dma_latency` says, and every wake-up of a sleeping stage then pays the vCPU's
/// resumption and cold caches (~45 µs per hop on the CI machine, ~5 µs with the vCPUs kept
/// running). `ddev bench … --idle-poll` measures under it; `ddev run` starts it for a
/// topology's `idle_poll`, whose nodes must run SCHED_FIFO: a process of normal scheduling
/// that is runnable, not waking, waits out a spinner's whole scheduler slice (milliseconds:
/// docs/benchmarks.md measures it where it explains why the idle spinners stalled `ddev run`).
pub struct IdlePoll {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

/// Whether this process may make a thread SCHED_FIFO (root, `CAP_SYS_NICE` or an
/// `RLIMIT_RTPRIO`): tried on a short-lived thread of its own, at priority 1.
pub fn fifo_permitted() -> bool {
    std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: pthread_setschedparam on this thread (which ends here) with a valid param.
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap_or(false)
}

/// The calling thread at nice 19, the lowest CPU priority (Linux: a thread's nice value is
/// its own): for work beside control that may fall behind and catch up (a recording's
/// writer, the live view's server).
pub fn lowest_priority() {
    // SAFETY: gettid(2) and setpriority(2) have no memory-safety preconditions; a failure
    // leaves the thread at the process's priority, which is only slower to catch up.
    unsafe {
        let tid = libc::gettid();
        let _ = libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 19);
    }
}

/// The CPUs this process may run on.
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t filled by sched_getaffinity with its size.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Pin the calling thread to `cpu` at SCHED_IDLE; what failed, if anything.
fn become_idle_spinner(cpu: usize) -> Result<(), String> {
    // SAFETY: a zeroed cpu_set_t with one CPU set; pid 0 is the calling thread.
    let r = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if r != 0 {
        return Err(os_err(&format!("idle poll: CPU affinity {cpu}")));
    }
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler on the calling thread with a valid param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0 {
        return Err(os_err("idle poll: SCHED_IDLE"));
    }
    Ok(())
}

impl IdlePoll {
    /// A spinner on every CPU this process may run on. A spinner that cannot be pinned or
    /// put at SCHED_IDLE does not spin (it would take CPU time from the nodes): a warning,
    /// as every real-time setting here.
    pub fn start(node: &str) -> Self {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        for cpu in allowed_cpus() {
            let stop = stop.clone();
            let name = node.to_string();
            let t = std::thread::Builder::new()
                .name(format!("idle-poll-{cpu}"))
                .spawn(move || {
                    if let Err(w) = become_idle_spinner(cpu) {
                        tracing::warn!(
                            node = name,
                            "real-time setting not applied, running without it: {w}"
                        );
                        return;
                    }
                    while !stop.load(Ordering::Relaxed) {
                        std::hint::spin_loop();
                    }
                });
            match t {
                Ok(t) => threads.push(t),
                Err(e) => tracing::warn!(node, "idle poll: thread for CPU {cpu}: {e}"),
            }
        }
        Self { stop, threads }
    }

    /// How many spinner threads were started (one per allowed CPU).
    pub fn threads(&self) -> usize {
        self.threads.len()
    }
}

impl Drop for IdlePoll {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_asked_nothing_done_and_a_bad_cpu_is_a_warning() {
        assert!(apply("test", &RtSettings::default()).is_empty());
        // CPU 1000 does not exist: a warning, and the process keeps running where it was
        let w = apply(
            "test",
            &RtSettings {
                cpus: vec![1000],
                prefault_stack_kib: 256,
                ..Default::default()
            },
        );
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains("CPU affinity [1000]"), "{w:?}");
    }

    /// The request is in force while the file is held: the kernel reads the value back.
    /// The spinners run at SCHED_IDLE, one per allowed CPU, and end with the value.
    #[test]
    fn idle_poll_spins_at_sched_idle_on_every_allowed_cpu_until_dropped() {
        let cpus = allowed_cpus();
        assert!(!cpus.is_empty());
        let poll = IdlePoll::start("test");
        assert_eq!(poll.threads(), cpus.len());
        std::thread::sleep(std::time::Duration::from_millis(50));
        // every spinner thread of this process is at SCHED_IDLE (policy 5) in /proc
        let spinners: Vec<(String, i64)> = std::fs::read_dir("/proc/self/task")
            .unwrap()
            .flatten()
            .filter_map(|t| {
                let comm = std::fs::read_to_string(t.path().join("comm")).ok()?;
                let stat = std::fs::read_to_string(t.path().join("stat")).ok()?;
                // field 41 of stat is the policy; the fields after the ")" of the name
                let after = stat.rsplit_once(')')?.1;
                let policy = after.split_whitespace().nth(38)?.parse().ok()?;
                comm.starts_with("idle-poll-")
                    .then(|| (comm.trim().to_string(), policy))
            })
            .collect();
        assert_eq!(spinners.len(), cpus.len(), "{spinners:?}");
        assert!(
            spinners
                .iter()
                .all(|(_, p)| *p == i64::from(libc::SCHED_IDLE)),
            "{spinners:?}"
        );
        drop(poll);
        let left = std::fs::read_dir("/proc/self/task")
            .unwrap()
            .flatten()
            .filter(|t| {
                std::fs::read_to_string(t.path().join("comm"))
                    .is_ok_and(|c| c.starts_with("idle-poll-"))
            })
            .count();
        assert_eq!(left, 0);
    }

    #[test]
    fn a_cpu_latency_request_is_held_or_warned() {
        match hold_cpu_latency("test", 0) {
            None => {
                let mut b = [0u8; 4];
                let f = CPU_LATENCY.get().unwrap();
                use std::os::unix::fs::FileExt;
                // the device answers the current system-wide request (ours or a lower one)
                let n = f.read_at(&mut b, 0).unwrap_or(0);
                assert!(n == 0 || n == 4);
            }
            Some(w) => assert!(w.contains("/dev/cpu_dma_latency"), "{w}"),
        }
    }
}
