//! SIGINT/SIGTERM for a supervisor (`ddev run`, before its first child starts) and for a
//! stage blocked on a semaphore event: a handler of our own that only sets a flag (installed
//! without SA_RESTART, so a blocked `sem_wait` returns at once). A signal at any moment is then a clean stop,
//! never the default action that would leave children and files behind, and it cannot be
//! lost: iceoryx2's own handler reports a signal once, to whichever of its calls asks first
//! (a `Node::wait` inside a port's set-up, say), while this flag stays set.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    REQUESTED.store(true, Ordering::SeqCst); // async-signal-safe: one atomic store
}

/// Install the handler for SIGINT and SIGTERM (after iceoryx2's, which is set up on its first
/// use here, so that this one is the one in force).
pub fn install() {
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    // SAFETY: a zeroed sigaction with a handler that only stores to an atomic.
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_signal as *const () as libc::sighandler_t;
        libc::sigemptyset(&mut sa.sa_mask);
        for sig in [libc::SIGINT, libc::SIGTERM] {
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

/// Whether SIGINT or SIGTERM has arrived since [`install`].
pub fn termination_requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
