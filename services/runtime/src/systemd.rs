//! systemd's notify protocol for a node run as a `Type=notify` unit: READY=1 once the ports
//! are up, STATUS= with the node's state, STOPPING=1 on shutdown, and WATCHDOG=1 from a
//! supervisor thread — only while the control loop's heartbeat advances, so a stuck loop is
//! killed and restarted by systemd. Never from the control loop itself (each notify opens a
//! socket and allocates). Without NOTIFY_SOCKET every call is a no-op.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use sd_notify::NotifyState;

/// What the control loop shares with the watchdog thread: two counters, no locks.
#[derive(Debug, Default)]
pub struct Heartbeat {
    /// Loop iterations (a tick, or a deadline wake-up while waiting for input).
    pub beats: AtomicU64,
    pub deadline_misses: AtomicU64,
    pub stop: AtomicBool,
}

/// READY=1 with a status line (the ports are up).
pub fn notify_ready(name: &str) {
    let status = format!("{name}: ports up, waiting for the first tick");
    let _ = sd_notify::notify(&[NotifyState::Ready, NotifyState::Status(&status)]);
}

/// STOPPING=1 with the final status.
pub fn notify_stopping(name: &str, ticks: u64) {
    let status = format!("{name}: stopping after {ticks} ticks");
    let _ = sd_notify::notify(&[NotifyState::Stopping, NotifyState::Status(&status)]);
}

/// Start the watchdog thread if systemd asked for one (WATCHDOG_USEC): it pings at half the
/// watchdog interval whenever `beat` advanced since the last ping, and reports a stall in
/// STATUS= otherwise.
pub fn start_watchdog(name: &'static str, beat: Arc<Heartbeat>) {
    let Some(interval) = sd_notify::watchdog_enabled() else {
        return;
    };
    let period = (interval / 2).max(Duration::from_millis(1));
    std::thread::spawn(move || {
        let mut last = beat.beats.load(Ordering::Relaxed);
        loop {
            std::thread::sleep(period);
            if beat.stop.load(Ordering::Relaxed) {
                break; // STOPPING=1 was sent: nothing after it
            }
            let now = beat.beats.load(Ordering::Relaxed);
            let misses = beat.deadline_misses.load(Ordering::Relaxed);
            if now != last {
                let status =
                    format!("{name}: running, {now} loop cycles, {misses} deadline misses");
                let _ = sd_notify::notify(&[NotifyState::Watchdog, NotifyState::Status(&status)]);
            } else {
                let status = format!("{name}: control loop stalled at cycle {now}");
                let _ = sd_notify::notify(&[NotifyState::Status(&status)]);
            }
            last = now;
        }
    });
}
