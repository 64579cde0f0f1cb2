//! A bus log read back tick by tick: each tick is the frames the bridge received up to the
//! IMU's (the vehicle sends it last), then the frames the bridge sent (its commands).

use std::io::{BufRead, Read};

use anyhow::Context;
use ddev_can::candump::{Direction, parse_entry};
use ddev_can::{Frame, VehicleCodec};

/// The longest log line read (a classic frame's line is under 60 characters).
const MAX_LINE: usize = 256;
/// Frames of one tick the replay takes (seven received and five sent a tick; more only
/// from a log that is not ours).
pub const MAX_TICK_FRAMES: usize = 64;

/// One tick of the log.
#[derive(Debug, Default)]
pub struct LogTick {
    /// The IMU frame's time, ns since the epoch.
    pub t_ns: u64,
    pub received: Vec<Frame>,
    pub sent: Vec<Frame>,
    /// Frames beyond [`MAX_TICK_FRAMES`], not used.
    pub dropped: u64,
}

/// Reads a log into ticks.
pub struct LogTicks<R> {
    lines: R,
    line_no: usize,
    codec: VehicleCodec,
    /// The IMU frame's id (it ends a tick's received frames).
    imu_id: u32,
    next: LogTick,
    imu_seen: bool,
    buf: String,
}

impl<R: BufRead> LogTicks<R> {
    pub fn new(lines: R, codec: VehicleCodec, imu_id: u32) -> Self {
        Self {
            lines,
            line_no: 0,
            codec,
            imu_id,
            next: LogTick::default(),
            imu_seen: false,
            buf: String::with_capacity(MAX_LINE),
        }
    }

    /// Lines read so far.
    pub fn lines_read(&self) -> usize {
        self.line_no
    }

    /// The next whole tick (None at the end of the log; a last tick without its IMU frame is
    /// not one). A line that is not a candump frame is an error naming it.
    pub fn next_tick(&mut self) -> anyhow::Result<Option<LogTick>> {
        loop {
            self.buf.clear();
            let n = std::io::Read::by_ref(&mut self.lines)
                .take(MAX_LINE as u64 + 1)
                .read_line(&mut self.buf)
                .with_context(|| format!("line {}", self.line_no + 1))?;
            if n == 0 {
                let last = std::mem::take(&mut self.imu_seen);
                return Ok(last.then(|| std::mem::take(&mut self.next)));
            }
            self.line_no += 1;
            anyhow::ensure!(
                self.buf.len() <= MAX_LINE,
                "line {}: longer than {MAX_LINE} characters: not a candump log",
                self.line_no
            );
            if self.buf.trim().is_empty() {
                continue;
            }
            let e = parse_entry(&self.buf, self.line_no)?;
            // a log without directions (plain `candump -L`): the bridge's own ids are sent
            let sent = match e.direction {
                Some(d) => d == Direction::Sent,
                None => self.codec.command_kind(e.frame.id).is_some(),
            };
            if !sent && self.imu_seen {
                let done = std::mem::take(&mut self.next);
                self.imu_seen = false;
                self.push(e.frame, false);
                self.note_imu(&e.frame, e.t_ns);
                return Ok(Some(done));
            }
            self.push(e.frame, sent);
            if !sent {
                self.note_imu(&e.frame, e.t_ns);
            }
        }
    }

    fn push(&mut self, f: Frame, sent: bool) {
        let t = &mut self.next;
        let to = if sent { &mut t.sent } else { &mut t.received };
        match to.len() < MAX_TICK_FRAMES {
            true => to.push(f),
            false => t.dropped += 1,
        }
    }

    fn note_imu(&mut self, f: &Frame, t_ns: u64) {
        if f.id == self.imu_id {
            self.imu_seen = true;
            self.next.t_ns = t_ns;
        }
    }
}
