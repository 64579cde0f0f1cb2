//! SIGINT/SIGTERM, one sticky flag for every process of the stack: installed when a process
//! makes its iceoryx2 node ([`crate::create_node_with`]) and by `ddev run` before its first
//! child starts, so a signal at any moment — while a node waits for its subscribers, blocks
//! on a semaphore, or runs — is a clean stop, never the default action that would leave
//! children and files behind.
//!
//! signal-hook sets the flag; its registry keeps the handler it replaced (iceoryx2's, which
//! records the signal for its own `Node::wait` and WaitSet) and calls it first. The registry
//! installs its handler with SA_RESTART, which would make the kernel resume a blocked
//! `sem_wait` or futex wait after the handler ran, so a node blocked on a semaphore event
//! would not see the signal until its next wake-up; the flag is cleared here, and a blocked
//! wait returns EINTR at once. The flag stays set: iceoryx2 reports a signal once, to
//! whichever of its calls asks first; every wait of ours asks [`termination_requested`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock, Once};

static REQUESTED: LazyLock<Arc<AtomicBool>> = LazyLock::new(|| Arc::new(AtomicBool::new(false)));
static INSTALL: Once = Once::new();

/// Install the handler for SIGINT and SIGTERM, once per process (after iceoryx2's, which is
/// set up on its first use here, so that this one is the one in force).
pub fn install() {
    INSTALL.call_once(|| {
        // a signal iceoryx2 already caught is not lost by asking for it here
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            REQUESTED.store(true, Ordering::SeqCst);
        }
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            if signal_hook::flag::register(sig, Arc::clone(&REQUESTED)).is_ok() {
                interrupt_blocked_calls(sig);
            }
        }
    });
}

/// Clear SA_RESTART from `sig`'s action in force, keeping its handler, mask and other flags.
fn interrupt_blocked_calls(sig: libc::c_int) {
    // SAFETY: sigaction(2) reads the action in force into a zeroed struct and sets it back
    // with one flag cleared; the handler and its data are signal-hook's, unchanged.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        if libc::sigaction(sig, std::ptr::null(), &mut action) == 0 {
            action.sa_flags &= !libc::SA_RESTART;
            libc::sigaction(sig, &action, std::ptr::null_mut());
        }
    }
}

/// Whether SIGINT or SIGTERM has arrived since [`install`].
pub fn termination_requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}
