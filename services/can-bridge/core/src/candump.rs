//! candump log files as can-utils write them (`candump -L -x`: read by canplayer, log2asc and
//! python-can): `(1767225600.010000) vcan0 100#0102030405060708 T` — the time in seconds
//! since the Unix epoch, the interface, the frame, and its direction (`T` sent by the bridge,
//! `R` received by it).
//!
//! A realtime run stamps each frame with CLOCK_REALTIME when the bridge sent or received it;
//! a lockstep run, which has no wall clock, with [`LOCKSTEP_EPOCH_S`] plus the tick's
//! simulated time (deterministic: the same log on every run).

use crate::codec::Frame;

/// The epoch of a lockstep run's log: the simulated time's zero
/// ([`ddev_vehicle::SIM_EPOCH_UNIX_S`]).
pub const LOCKSTEP_EPOCH_S: u64 = ddev_vehicle::SIM_EPOCH_UNIX_S;

/// Which way a logged frame went, seen from the bridge.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Sent by the bridge (`T`).
    Sent,
    /// Received by the bridge (`R`).
    Received,
}

impl Direction {
    fn mark(self) -> &'static str {
        match self {
            Direction::Sent => "T",
            Direction::Received => "R",
        }
    }
}

/// One line of a candump log; `epoch_ns` since the Unix epoch.
pub fn format_line(epoch_ns: u64, iface: &str, f: &Frame, dir: Direction) -> String {
    let id = if f.extended {
        format!("{:08X}", f.id)
    } else {
        format!("{:03X}", f.id)
    };
    let data: String = f.data.iter().map(|b| format!("{b:02X}")).collect();
    let (s, us) = (epoch_ns / 1_000_000_000, epoch_ns % 1_000_000_000 / 1000);
    format!("({s}.{us:06}) {iface} {id}#{data} {}", dir.mark())
}

/// One frame of a log: its time (s since the epoch), interface, frame, and direction (None:
/// a log without it, as plain `candump -L` writes).
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    pub t_s: f64,
    /// The same time, exact: ns since the epoch (the log's µs).
    pub t_ns: u64,
    pub iface: String,
    pub frame: Frame,
    pub direction: Option<Direction>,
}

/// Why a line is not a candump frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("candump line {line}: {reason}")]
pub struct ParseError {
    pub line: usize,
    pub reason: &'static str,
}

/// `SECONDS.FRACTION` (at most nine fraction digits) → ns, exactly.
fn parse_time_ns(t: &str) -> Option<u64> {
    let (s, frac) = t.split_once('.').unwrap_or((t, ""));
    let digits = |x: &str| !x.is_empty() && x.bytes().all(|b| b.is_ascii_digit());
    if !digits(s) || !(frac.is_empty() || digits(frac)) || frac.len() > 9 {
        return None;
    }
    let frac_ns = match frac.is_empty() {
        true => 0,
        false => frac.parse::<u64>().ok()? * 10u64.pow(9 - frac.len() as u32),
    };
    s.parse::<u64>()
        .ok()?
        .checked_mul(1_000_000_000)?
        .checked_add(frac_ns)
}

/// Parse one line: (time, interface, frame). Only classic 8-byte frames.
pub fn parse_line(text: &str, line: usize) -> Result<(f64, String, Frame), ParseError> {
    parse_entry(text, line).map(|e| (e.t_s, e.iface, e.frame))
}

/// Parse one line with its direction, if it has one.
pub fn parse_entry(text: &str, line: usize) -> Result<Entry, ParseError> {
    let err = |reason| ParseError { line, reason };
    let mut parts = text.split_whitespace();
    let t = parts.next().ok_or(err("empty"))?;
    let t = t
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or(err("no (timestamp)"))?;
    let t_ns = parse_time_ns(t).ok_or(err("bad timestamp"))?;
    let iface = parts.next().ok_or(err("no interface"))?.to_string();
    let (id, data) = parts
        .next()
        .ok_or(err("no frame"))?
        .split_once('#')
        .ok_or(err("no #"))?;
    let extended = id.len() > 3;
    let id = u32::from_str_radix(id, 16).map_err(|_| err("bad id"))?;
    if data.len() != 16 {
        return Err(err("only 8-byte frames are supported"));
    }
    let mut bytes = [0u8; 8];
    for (i, b) in bytes.iter_mut().enumerate() {
        *b = u8::from_str_radix(&data[2 * i..2 * i + 2], 16).map_err(|_| err("bad data"))?;
    }
    let direction = match parts.next() {
        None => None,
        Some("T") => Some(Direction::Sent),
        Some("R") => Some(Direction::Received),
        Some(_) => return Err(err("a direction other than T or R")),
    };
    Ok(Entry {
        t_s: t_ns as f64 * 1e-9,
        t_ns,
        iface,
        frame: Frame {
            id,
            extended,
            data: bytes,
        },
        direction,
    })
}
