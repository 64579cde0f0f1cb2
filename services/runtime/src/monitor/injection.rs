//! Fault injection of a node (`--inject-crash node@tick`, `--inject-delay node=ms@every N`):
//! deterministic, by tick.

use std::time::Duration;

use crate::Frame;

/// What the run spec injects into this node.
pub(super) struct Injection {
    name: &'static str,
    crash_tick: Option<u64>,
    delay: Option<(Duration, u64)>,
}

impl Injection {
    pub(super) fn of(name: &'static str, frame: &Frame) -> Self {
        Self {
            name,
            crash_tick: frame.crash_tick,
            delay: frame.delay,
        }
    }

    /// Exit as a crash would at the crash tick (first run only: a restart's spec has none).
    pub(super) fn maybe_crash(&self, k: u64) {
        if self.crash_tick == Some(k) {
            crate::errln!(
                "{}: crashing at tick {k} on purpose (--inject-crash)",
                self.name
            );
            std::process::exit(3);
        }
    }

    /// The work of ticks N, 2N, … takes longer.
    pub(super) fn maybe_delay(&self, k: u64) {
        if let Some((d, _)) = self
            .delay
            .filter(|(_, every)| k > 0 && k.is_multiple_of(*every))
        {
            std::thread::sleep(d);
        }
    }
}
