//! The serial line end to end: what the receiver (the HIL emulator) writes of one tick and
//! what the ingest reads of it. `ddev sim` runs both in one process, so that its numbers
//! carry the line's quantisation exactly as the multi-process run does across the
//! pseudo-terminal.

use ddev_vehicle::GnssReading;

use crate::encode::Burst;
use crate::geo::LocalFrame;
use crate::ingest::{Event, GnssConfig, GnssIngest};

/// The receiver's bytes of one tick: the epoch of the fix delivered at it (if any), its time
/// `utc_offset_s` after the simulated one (0 in lockstep; a realtime emulator's wall-clock
/// offset), then, with `mark` (lockstep, and every run's last tick), the marker of the tick.
pub fn write_tick(
    burst: &mut Burst,
    frame: &LocalFrame,
    fix: Option<&GnssReading>,
    utc_offset_s: f64,
    tick: (u64, u64),
    mark: bool,
) -> std::fmt::Result {
    burst.clear();
    if let Some(g) = fix {
        burst.epoch(frame, g.measured_s + utc_offset_s, Some(g))?;
    }
    let (seq, sim_time_ns) = tick;
    match mark {
        true => burst.tick(seq, sim_time_ns),
        false => Ok(()),
    }
}

/// The line in one process (`ddev sim`): receiver and ingest.
#[derive(Debug)]
pub struct GnssLine {
    frame: LocalFrame,
    burst: Burst,
    ingest: GnssIngest,
}

impl GnssLine {
    pub fn new(cfg: &GnssConfig) -> Self {
        Self {
            frame: cfg.frame(),
            burst: Burst::default(),
            ingest: GnssIngest::new(cfg),
        }
    }

    /// The fix delivered at tick `seq` as the stack reads it off the line (lockstep).
    pub fn carry(
        &mut self,
        fix: Option<&GnssReading>,
        seq: u64,
        sim_time_ns: u64,
    ) -> Option<GnssReading> {
        write_tick(
            &mut self.burst,
            &self.frame,
            fix,
            0.0,
            (seq, sim_time_ns),
            fix.is_some(),
        )
        .ok()?;
        let mut read = None;
        self.ingest.push(self.burst.as_bytes(), &mut |e| {
            if let Event::Fix(g) = e {
                read = Some(g);
            }
        });
        read
    }

    pub fn ingest(&self) -> &GnssIngest {
        &self.ingest
    }
}
