//! Realtime: a fix placed on the stack's time. The stack's time is the IMU's tick time as
//! the estimator steps on it (on a car the bridge's gateway counts it from the bus; on a HIL
//! bench it is the emulator's simulated time), not UTC. The ingest sees each IMU sample
//! arrive on this computer's monotonic clock, so it knows where the stack's time stands on
//! that clock: the offset `arrival − t` is the IMU's delay plus a constant, its smallest
//! value over the last [`WINDOW`] samples the best estimate (a late wake-up only makes a
//! sample's offset larger). A fix measured `age` before it was read is then placed at
//! `read − age − offset`. No clock is read here: the node gives every instant.

/// IMU samples the offset is the minimum over (0.5 s at 100 Hz: an IMU that stops, whose
/// tick time then falls behind, is followed within it).
pub const WINDOW: usize = 50;

/// The recent IMU samples' offsets, s.
#[derive(Debug, Clone)]
pub struct StackClock {
    offsets: [f64; WINDOW],
    len: usize,
    next: usize,
}

impl Default for StackClock {
    fn default() -> Self {
        Self {
            offsets: [0.0; WINDOW],
            len: 0,
            next: 0,
        }
    }
}

impl StackClock {
    /// An IMU sample of stack time `t_s` seen at `arrived_s` (monotonic clock, s).
    pub fn sample(&mut self, t_s: f64, arrived_s: f64) {
        if !(t_s.is_finite() && arrived_s.is_finite()) {
            return;
        }
        self.offsets[self.next] = arrived_s - t_s;
        self.next = (self.next + 1) % WINDOW;
        self.len = (self.len + 1).min(WINDOW);
    }

    /// The monotonic instant `mono_s` in stack time; `None` before the first IMU sample.
    pub fn place(&self, mono_s: f64) -> Option<f64> {
        let offset = self.offsets[..self.len].iter().copied().reduce(f64::min)?;
        Some(mono_s - offset)
    }

    /// A fix of UTC `measured_utc_s` read at `read_at` = (monotonic, UTC) s, in stack time:
    /// its age on the wall clock back from the read.
    pub fn place_fix(&self, measured_utc_s: f64, read_at: (f64, f64)) -> Option<f64> {
        let (mono_s, utc_s) = read_at;
        self.place(mono_s - (utc_s - measured_utc_s))
    }
}

#[cfg(test)]
mod tests {
    use super::{StackClock, WINDOW};

    /// Stack time 100 s behind the monotonic clock, each IMU sample seen 0.2–3 ms late: a
    /// fix is placed with the smallest delay seen (the IMU's own), not a late wake-up's.
    #[test]
    fn a_fix_is_placed_with_the_smallest_delay_seen() {
        let mut c = StackClock::default();
        assert_eq!(c.place(5.0), None, "no IMU yet: no stack time");
        for k in 0..20 {
            let t = k as f64 * 0.01;
            let late = [0.003, 0.0002, 0.0015][k % 3];
            c.sample(t, 100.0 + t + late);
        }
        let placed = c.place(100.5).unwrap();
        assert!((placed - (0.5 - 0.0002)).abs() < 1e-9, "{placed}");
        // a fix 40 ms old when read at monotonic 100.5 s (UTC 7000.0 s)
        let fix = c.place_fix(7000.0 - 0.040, (100.5, 7000.0)).unwrap();
        assert!((fix - (0.46 - 0.0002)).abs() < 1e-9, "{fix}");
    }

    /// The offset follows a stack time that falls behind (an IMU that stopped) once the
    /// window has passed, and a sample that is not finite is not taken.
    #[test]
    fn the_offset_follows_the_last_window() {
        let mut c = StackClock::default();
        c.sample(0.0, 10.0);
        c.sample(f64::NAN, 0.0);
        assert_eq!(c.place(10.0), Some(0.0));
        for k in 0..WINDOW {
            c.sample(k as f64 * 0.01, 10.3 + k as f64 * 0.01);
        }
        assert!((c.place(10.3).unwrap() - 0.0).abs() < 1e-9);
    }
}
