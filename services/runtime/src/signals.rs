//! SIGINT/SIGTERM, one sticky flag for every process of the stack: installed when a process
//! makes its iceoryx2 node ([`crate::create_node_with`]) and by `ddev run` before its first
//! child starts, so a signal at any moment — while a node waits for its subscribers, blocks
//! on a semaphore, or runs — is a clean stop, never the default action that would leave
//! children and files behind.
//!
//! The handler sets the flag, then calls the handler it replaced (iceoryx2's, which records
//! the signal for its own `Node::wait` and WaitSet). It is installed without SA_RESTART, so
//! a blocked `sem_wait` returns at once. The flag stays set: iceoryx2 reports a signal once,
//! to whichever of its calls asks first; every wait of ours asks [`termination_requested`].

use std::sync::Once;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
/// The one-argument handler this one replaced (0: none to call).
static PREVIOUS: AtomicUsize = AtomicUsize::new(0);
static INSTALL: Once = Once::new();

extern "C" fn on_signal(sig: libc::c_int) {
    REQUESTED.store(true, Ordering::SeqCst);
    let previous = PREVIOUS.load(Ordering::SeqCst);
    if previous != 0 {
        // SAFETY: `previous` is a one-argument signal handler (not SIG_DFL/SIG_IGN, not an
        // SA_SIGINFO one) that `install` read from sigaction(2): iceoryx2's, which only
        // stores the signal number to an atomic (async-signal-safe).
        let f: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(previous) };
        f(sig);
    }
}

/// Install the handler for SIGINT and SIGTERM, once per process (after iceoryx2's, which is
/// set up on its first use here, so that this one is the one in force).
pub fn install() {
    INSTALL.call_once(|| {
        // a signal iceoryx2 already caught is not lost by asking for it here
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            REQUESTED.store(true, Ordering::SeqCst);
        }
        // SAFETY: a zeroed sigaction with a handler that stores to atomics and calls the
        // previous plain handler; the previous action is read into a zeroed struct.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut sa.sa_mask);
            for sig in [libc::SIGINT, libc::SIGTERM] {
                let mut old: libc::sigaction = std::mem::zeroed();
                if libc::sigaction(sig, &sa, &mut old) != 0 {
                    continue;
                }
                let plain = old.sa_flags & libc::SA_SIGINFO == 0;
                let callable = old.sa_sigaction != libc::SIG_DFL
                    && old.sa_sigaction != libc::SIG_IGN
                    && old.sa_sigaction != on_signal as *const () as libc::sighandler_t;
                if plain && callable {
                    // iceoryx2 registers one handler for both signals
                    PREVIOUS.store(old.sa_sigaction, Ordering::SeqCst);
                }
            }
        }
    });
}

/// Whether SIGINT or SIGTERM has arrived since [`install`].
pub fn termination_requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
