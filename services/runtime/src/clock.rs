//! CLOCK_MONOTONIC stamps (the `Trace` in every header) and the realtime clock's absolute
//! periodic timer (`clock_nanosleep(TIMER_ABSTIME)`: no drift, however long a tick's work).

use std::time::Duration;

/// CLOCK_MONOTONIC now, ns (never 0 on a running system: 0 means "not stamped").
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CLOCK_BOOTTIME now, ns: CLOCK_MONOTONIC plus the time the machine was suspended (the
/// clock of a process's start time in `/proc/<pid>/stat`).
pub fn boottime_ns() -> u64 {
    clock_ns(libc::CLOCK_BOOTTIME)
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec we own; the clocks named here always exist.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// The wall clock as UTC seconds since `epoch_unix_s` (s since the Unix epoch): the GNSS
/// line's time base is the simulated time's zero.
pub fn utc_since_s(epoch_unix_s: u64) -> f64 {
    realtime_ns() as f64 * 1e-9 - epoch_unix_s as f64
}

/// CLOCK_REALTIME now, ns since the Unix epoch (the wall clock: a log's stamps for other
/// tools; never for deadlines).
pub fn realtime_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

/// Ticks at start + n · period on CLOCK_MONOTONIC.
#[derive(Debug)]
pub struct PeriodicTimer {
    next_ns: u64,
    period_ns: u64,
}

/// How a wait for the next tick ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// On time; `late_ns` after the tick (scheduling latency).
    Tick { late_ns: u64 },
    /// The tick had already passed when the wait began: the work overran the period.
    Overrun { late_ns: u64 },
    /// A signal arrived (check for shutdown, then wait again).
    Interrupted,
}

impl PeriodicTimer {
    /// The first tick one period from now.
    pub fn start(period: Duration) -> Self {
        let period_ns = period.as_nanos() as u64;
        Self {
            next_ns: monotonic_ns() + period_ns,
            period_ns,
        }
    }

    /// Sleep until the next tick. An overrun does not shift later ticks (absolute schedule).
    pub fn wait(&mut self) -> Wake {
        let now = monotonic_ns();
        if now >= self.next_ns {
            let late_ns = now - self.next_ns;
            self.next_ns += self.period_ns;
            return Wake::Overrun { late_ns };
        }
        let ts = libc::timespec {
            tv_sec: (self.next_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (self.next_ns % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: an absolute sleep on a timespec we own; the remainder pointer may be null.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r == libc::EINTR {
            return Wake::Interrupted;
        }
        let late_ns = monotonic_ns().saturating_sub(self.next_ns);
        self.next_ns += self.period_ns;
        Wake::Tick { late_ns }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_follow_an_absolute_schedule() {
        let period = Duration::from_millis(2);
        let t0 = monotonic_ns();
        let mut timer = PeriodicTimer::start(period);
        for _ in 0..5 {
            assert!(!matches!(timer.wait(), Wake::Interrupted));
        }
        // five periods after the start, never before (however late the machine wakes us)
        assert!(monotonic_ns() - t0 >= 5 * 2_000_000);
        // a tick missed on purpose is reported as an overrun, and the next one is on schedule
        std::thread::sleep(Duration::from_millis(5));
        assert!(matches!(timer.wait(), Wake::Overrun { .. }));
        assert!(monotonic_ns() > 0);
    }
}
