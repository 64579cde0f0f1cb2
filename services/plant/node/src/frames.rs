//! The CAN frames of a tick, by clock: lockstep waits for all five, realtime takes what is
//! there; and the realtime tick timer.

use std::time::Duration;

use ddev_can::Frame;
use ddev_can_port::CanRx;
use ddev_runtime::LOCKSTEP_TIMEOUT;
use ddev_runtime::RuntimeError;
use ddev_runtime::clock::{PeriodicTimer, Wake};

/// Frames that may arrive in one tick (five per tick; more only after a late tick).
pub const MAX_FRAMES: usize = 32;

/// Lockstep: wait until all five frames of tick `k` are there (a frame per id).
pub fn lockstep_frames(bus: &CanRx, k: u64, frames: &mut Vec<Frame>) -> Result<bool, RuntimeError> {
    let start = std::time::Instant::now();
    while frames.len() < 5 {
        bus.drain(|seq, f| {
            if seq.is_none_or(|s| s == k) && !frames.iter().any(|g| g.id == f.id) {
                frames.push(f);
            }
        })?;
        if frames.len() < 5 {
            if start.elapsed() >= LOCKSTEP_TIMEOUT {
                return Err(RuntimeError::Topic {
                    topic: ddev_types::CAN_BUS.name,
                    reason: format!(
                        "tick {k}: {} of 5 CAN frames after {LOCKSTEP_TIMEOUT:?}",
                        frames.len()
                    ),
                });
            }
            bus.wait(Duration::from_millis(5))?;
        }
    }
    Ok(true)
}

/// Realtime: whatever arrived by now, oldest first (late frames of earlier ticks included:
/// the ECUs see them as real ones would); `true` when all five of tick `k` are among them.
pub fn realtime_frames(bus: &CanRx, k: u64, frames: &mut Vec<Frame>) -> Result<bool, RuntimeError> {
    let mut of_k = 0;
    bus.drain(|seq, f| {
        if frames.len() < MAX_FRAMES {
            frames.push(f);
            of_k += usize::from(seq.is_none_or(|s| s == k));
        }
    })?;
    Ok(of_k >= 5)
}

/// Sleep until the next tick; `false` on SIGINT/SIGTERM.
pub fn next_tick(timer: &mut PeriodicTimer) -> bool {
    loop {
        match timer.wait() {
            Wake::Interrupted => {
                if ddev_runtime::signals::termination_requested() {
                    return false;
                }
            }
            Wake::Tick { .. } | Wake::Overrun { .. } => return true,
        }
    }
}
