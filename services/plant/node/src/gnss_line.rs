//! The HIL emulator's GNSS receiver (the sensors on the vehicle's lines): each tick's NMEA
//! sentences ([`write_tick`]) on a pseudo-terminal linked at `[gnss] device`, where the
//! stack's `gnss` node reads them. In lockstep a tick with a fix is marked, and the plant
//! waits for the node's acknowledgement of it before it sends the tick's CAN frames; the
//! run's last tick is marked in either clock (the node ends with it). In realtime the
//! sentences carry real UTC, as a receiver's do: the simulated time plus the wall clock's
//! offset at the first tick sent (to the ms), so the stack dates the fixes as on a car.

use std::path::Path;

use ddev_gnss::{Burst, LocalFrame, write_tick};
use ddev_runtime::clock::utc_since_s;
use ddev_runtime::serial::PtyOut;
use ddev_runtime::{IoxNode, LOCKSTEP_TIMEOUT, RuntimeError, Sub};
use ddev_stack::RunSpec;
use ddev_types::{GNSS_READ, Header};
use ddev_vehicle::GnssReading;

pub struct GnssOut {
    tty: PtyOut,
    burst: Burst,
    frame: LocalFrame,
    /// Lockstep: the ingest's acknowledgements.
    read: Option<Sub<Header>>,
    /// UTC − simulated time, s (0 in lockstep; realtime: set at the first tick sent).
    utc_offset_s: Option<f64>,
}

fn line_error(e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Node {
        name: "plant".into(),
        reason: format!("GNSS line: {e}"),
    }
}

impl GnssOut {
    pub fn open(node: &IoxNode, spec: &RunSpec) -> Result<Self, RuntimeError> {
        let cfg = &spec.topology.gnss;
        let tty = PtyOut::open(Path::new(&cfg.device))
            .map_err(|e| line_error(format!("{}: {e}", cfg.device)))?;
        let read = match spec.lockstep() {
            true => Some(Sub::open(node, &GNSS_READ)?),
            false => None,
        };
        Ok(Self {
            tty,
            burst: Burst::default(),
            frame: cfg.frame(),
            utc_offset_s: spec.lockstep().then_some(0.0),
            read,
        })
    }

    /// The receiver's bytes of the tick of `header` (the fix delivered at it, if any).
    pub fn send(
        &mut self,
        fix: Option<&GnssReading>,
        header: Header,
        last: bool,
    ) -> Result<(), RuntimeError> {
        let mark = last || (self.read.is_some() && fix.is_some());
        let (seq, ns) = (header.seq, header.sim_time_ns);
        let offset = *self.utc_offset_s.get_or_insert_with(|| {
            let wall_s = utc_since_s(ddev_vehicle::SIM_EPOCH_UNIX_S).max(0.0);
            ((wall_s - ns as f64 * 1e-9) * 1000.0).round() / 1000.0
        });
        write_tick(&mut self.burst, &self.frame, fix, offset, (seq, ns), mark)
            .map_err(line_error)?;
        if self.burst.as_bytes().is_empty() {
            return Ok(());
        }
        self.tty.write(self.burst.as_bytes()).map_err(line_error)?;
        if let (true, Some(read)) = (mark, &self.read) {
            read.wait_for(LOCKSTEP_TIMEOUT, |h| h.seq == seq)?;
        }
        Ok(())
    }

    /// Bytes the ingest did not take in time (the terminal's buffer full).
    pub fn dropped_bytes(&self) -> u64 {
        self.tty.dropped_bytes
    }
}
