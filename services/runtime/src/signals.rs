//! SIGINT/SIGTERM for a supervisor: iceoryx2's handler, installed before the first child
//! starts (a signal at any moment is a clean stop, never the default action that would leave
//! children and files behind), and remembered: iceoryx2 reports a signal once, to whichever
//! caller asks first, and a supervisor asks from several places.

use std::sync::atomic::{AtomicBool, Ordering};

use iceoryx2_bb_posix::signal::SignalHandler;

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Install the handler now (first use installs it).
pub fn install() {
    let _ = termination_requested();
}

/// Whether SIGINT or SIGTERM has arrived (sticky).
pub fn termination_requested() -> bool {
    if REQUESTED.load(Ordering::Relaxed) {
        return true;
    }
    let now = SignalHandler::termination_requested();
    if now {
        REQUESTED.store(true, Ordering::Relaxed);
    }
    now
}
