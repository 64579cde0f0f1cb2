//! The stack's side of the line: bytes in, checked fixes out. Lines are assembled in a fixed
//! buffer (a line over [`MAX_LINE`] bytes is dropped whole), each checked against its
//! checksum and parsed with the `nmea` crate; the GGA, RMC and HDT of one epoch make one fix,
//! converted to the local frame. Every refusal is counted by class; a lost fix is counted,
//! never guessed.
//!
//! A fix is refused when its receiver reports no solution (GGA quality 0, 6–8, or RMC status
//! `V`), when it is stale (older than `max_age_s` behind the newest time known: in realtime
//! the wall clock's UTC ([`GnssIngest::set_wall_clock`]), in lockstep the marker's tick, else
//! the newest time on the line; or not newer than the last fix), when it is ahead of the wall
//! clock by more than `max_age_s` (the computer's clock is not synchronised to the
//! receiver's), and when its epoch is incomplete (a sentence of the next epoch came first).

use chrono::{NaiveTime, Timelike};
use ddev_vehicle::GnssReading;
use ddev_vehicle::config::{FieldError, Validate, show};
use nmea::ParseResult;
use serde::{Deserialize, Serialize};

use crate::encode::{MPS_PER_KNOT, MS_PER_DAY, checksum, epoch_date};
use crate::geo::{LocalFrame, psi_rad};

/// The longest line taken, bytes (NMEA 0183 allows 82 with `$` and CRLF; margin for
/// receivers that exceed it).
pub const MAX_LINE: usize = 128;
/// The longest `max_age_s` a configuration may set, s.
pub const MAX_AGE_LIMIT_S: f64 = 10.0;

/// `[gnss]` of a topology: the receiver's serial line, the local frame and the age a fix may
/// have.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnssConfig {
    /// The receiver's serial device (a pseudo-terminal's link on a HIL bench; a relative
    /// path is in `ddev run`'s output folder).
    pub device: String,
    /// The line's speed, baud (ignored by a pseudo-terminal).
    pub baud: u32,
    pub origin_lat_deg: f64,
    pub origin_lon_deg: f64,
    /// A fix older than this behind the newest time known is stale, s.
    pub max_age_s: f64,
}

impl Default for GnssConfig {
    fn default() -> Self {
        let frame = LocalFrame::default();
        Self {
            device: "gnss.tty".into(),
            baud: 115_200,
            origin_lat_deg: frame.origin_lat_deg,
            origin_lon_deg: frame.origin_lon_deg,
            max_age_s: 0.2,
        }
    }
}

/// The line speeds a configuration may set, baud.
pub const BAUD_RATES: [u32; 9] = [
    4800, 9600, 19_200, 38_400, 57_600, 115_200, 230_400, 460_800, 921_600,
];

impl GnssConfig {
    pub fn frame(&self) -> LocalFrame {
        LocalFrame {
            origin_lat_deg: self.origin_lat_deg,
            origin_lon_deg: self.origin_lon_deg,
        }
    }
}

impl Validate for GnssConfig {
    /// Every field in its range, named as in the topology (`gnss.<field>`).
    fn validate(&self) -> Result<(), FieldError> {
        for (field, v, lo, hi) in [
            ("gnss.origin_lat_deg", self.origin_lat_deg, -89.0, 89.0),
            ("gnss.origin_lon_deg", self.origin_lon_deg, -180.0, 180.0),
            (
                "gnss.max_age_s",
                self.max_age_s,
                f64::MIN_POSITIVE,
                MAX_AGE_LIMIT_S,
            ),
        ] {
            if !(lo..=hi).contains(&v) {
                let allowed = match field {
                    "gnss.max_age_s" => format!("allowed: (0, {hi}] (s)"),
                    _ => format!("allowed: [{lo}, {hi}] (degrees)"),
                };
                return Err(FieldError::new(field, show(v), allowed));
            }
        }
        let d = &self.device;
        if d.is_empty() || d.len() > 200 || d.contains('\0') {
            return Err(FieldError::new(
                "gnss.device",
                format!("{d:?}"),
                "allowed: a path of 1 to 200 bytes (relative: in `ddev run`'s output folder)",
            ));
        }
        if !BAUD_RATES.contains(&self.baud) {
            return Err(FieldError::new(
                "gnss.baud",
                self.baud,
                format!("allowed: one of {BAUD_RATES:?}"),
            ));
        }
        Ok(())
    }
}

/// What the ingest read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A checked fix.
    Fix(GnssReading),
    /// The lockstep marker: what came before it belongs to tick `seq`.
    Tick { seq: u64, sim_time_ns: u64 },
}

/// Lines and fixes refused, by class, and fixes accepted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GnssCounters {
    pub accepted: u64,
    pub checksum_errors: u64,
    /// Not a sentence, or one that does not parse (a field out of its format).
    pub unparsed: u64,
    /// Lines over [`MAX_LINE`] bytes.
    pub too_long: u64,
    pub no_fix: u64,
    pub stale: u64,
    /// Realtime: fixes dated more than `max_age_s` after the wall clock.
    pub ahead_of_clock: u64,
    pub incomplete: u64,
}

impl GnssCounters {
    /// Every counter by name (the node's exit report).
    pub fn named(&self) -> [(&'static str, u64); 8] {
        [
            ("gnss_fixes_accepted", self.accepted),
            ("gnss_checksum_errors", self.checksum_errors),
            ("gnss_unparsed", self.unparsed),
            ("gnss_too_long", self.too_long),
            ("gnss_no_fix", self.no_fix),
            ("gnss_stale", self.stale),
            ("gnss_ahead_of_clock", self.ahead_of_clock),
            ("gnss_incomplete", self.incomplete),
        ]
    }
}

/// The sentences of one epoch read so far.
#[derive(Debug, Clone, Copy, Default)]
struct Epoch {
    /// Time of day, ms (from the GGA or the RMC).
    tod_ms: Option<i64>,
    /// Position (local frame), `None`: no solution.
    position: Option<Option<(f64, f64)>>,
    /// Days since the epoch date and the speed, `None`: status V.
    rmc: Option<(i64, Option<f64>)>,
    heading: Option<Option<f64>>,
}

/// The ingest: line assembly, checks, counters.
#[derive(Debug)]
pub struct GnssIngest {
    frame: LocalFrame,
    max_age_s: f64,
    line: [u8; MAX_LINE],
    len: usize,
    overlong: bool,
    epoch: Epoch,
    last_fix_s: Option<f64>,
    /// The newest time known, s (the marker's tick or the line's newest epoch).
    now_s: Option<f64>,
    /// Realtime: the wall clock's UTC, s since the epoch date.
    wall_s: Option<f64>,
    counters: GnssCounters,
}

impl GnssIngest {
    pub fn new(cfg: &GnssConfig) -> Self {
        Self {
            frame: cfg.frame(),
            max_age_s: cfg.max_age_s,
            line: [0; MAX_LINE],
            len: 0,
            overlong: false,
            epoch: Epoch::default(),
            last_fix_s: None,
            now_s: None,
            wall_s: None,
            counters: GnssCounters::default(),
        }
    }

    pub fn counters(&self) -> &GnssCounters {
        &self.counters
    }

    /// Realtime: the wall clock (CLOCK_REALTIME) as UTC seconds since the epoch date, read
    /// when the bytes about to be pushed arrived; a fix's age is counted from it.
    pub fn set_wall_clock(&mut self, utc_s: f64) {
        self.wall_s = Some(utc_s);
    }

    /// Feed the bytes read; `out` gets every fix completed and every marker, in order.
    pub fn push(&mut self, bytes: &[u8], out: &mut impl FnMut(Event)) {
        for &b in bytes {
            match b {
                b'\n' | b'\r' => {
                    if self.overlong {
                        self.counters.too_long += 1;
                    } else if self.len > 0 {
                        let line = self.line;
                        self.take_line(&line[..self.len], out);
                    }
                    self.len = 0;
                    self.overlong = false;
                }
                _ if self.len < MAX_LINE => {
                    self.line[self.len] = b;
                    self.len += 1;
                }
                _ => self.overlong = true,
            }
        }
    }

    fn take_line(&mut self, line: &[u8], out: &mut impl FnMut(Event)) {
        let Some(text) = std::str::from_utf8(line)
            .ok()
            .filter(|t| t.starts_with('$'))
        else {
            self.counters.unparsed += 1;
            return;
        };
        if !checksum_holds(text) {
            self.counters.checksum_errors += 1;
            return;
        }
        if let Some(body) = text.strip_prefix("$PDDEV,TICK,") {
            return match parse_tick(body) {
                Some((seq, ns)) => {
                    self.now_s = Some(ns as f64 * 1e-9);
                    out(Event::Tick {
                        seq,
                        sim_time_ns: ns,
                    })
                }
                None => self.counters.unparsed += 1,
            };
        }
        match nmea::parse_str(text) {
            Ok(ParseResult::GGA(g)) => {
                let valid = g.fix_type.is_some_and(|f| f.is_valid());
                let pos = match (valid, g.latitude, g.longitude) {
                    (true, Some(lat), Some(lon)) => Some(self.frame.to_local(lat, lon)),
                    _ => None,
                };
                if self.begin(g.fix_time) {
                    self.epoch.position = Some(pos);
                }
            }
            Ok(ParseResult::RMC(r)) => {
                let valid = r.status_of_fix != nmea::sentences::rmc::RmcStatusOfFix::Invalid;
                let days = r
                    .fix_date
                    .map(|d| d.signed_duration_since(epoch_date()).num_days());
                let speed = r.speed_over_ground.map(|kn| f64::from(kn) * MPS_PER_KNOT);
                if let Some(days) = days
                    && self.begin(r.fix_time)
                {
                    self.epoch.rmc = Some((days, speed.filter(|_| valid)));
                } else if days.is_none() {
                    self.counters.unparsed += 1;
                }
            }
            Ok(ParseResult::HDT(h)) => {
                if self.epoch.tod_ms.is_some() {
                    self.epoch.heading = Some(h.heading.map(|d| psi_rad(f64::from(d))));
                }
            }
            Ok(_) | Err(_) => self.counters.unparsed += 1,
        }
        self.complete(out);
    }

    /// A GGA or RMC of time `t`: joins the epoch being read or begins the next (the one
    /// being read was incomplete). `false`: no time, not taken.
    fn begin(&mut self, t: Option<NaiveTime>) -> bool {
        let Some(t) = t else {
            self.counters.unparsed += 1;
            return false;
        };
        let tod =
            i64::from(t.num_seconds_from_midnight()) * 1000 + i64::from(t.nanosecond() / 1_000_000);
        if self.epoch.tod_ms.is_some_and(|e| e != tod) {
            self.counters.incomplete += 1;
            self.epoch = Epoch::default();
        }
        self.epoch.tod_ms = Some(tod);
        true
    }

    /// When the epoch has its three sentences: check it and give out its fix.
    fn complete(&mut self, out: &mut impl FnMut(Event)) {
        let e = self.epoch;
        let (Some(tod), Some(pos), Some((days, speed)), Some(heading)) =
            (e.tod_ms, e.position, e.rmc, e.heading)
        else {
            return;
        };
        self.epoch = Epoch::default();
        let measured_s = (days * MS_PER_DAY + tod) as f64 / 1000.0;
        let newest = self.now_s.map_or(measured_s, |n| n.max(measured_s));
        self.now_s = Some(newest);
        let (Some((x_m, y_m)), Some(speed_mps), Some(heading_rad)) = (pos, speed, heading) else {
            self.counters.no_fix += 1;
            return;
        };
        let age_s = self.wall_s.map_or(newest, |w| w) - measured_s;
        if age_s < -self.max_age_s {
            self.counters.ahead_of_clock += 1;
            return;
        }
        if age_s > self.max_age_s || self.last_fix_s.is_some_and(|l| measured_s <= l) {
            self.counters.stale += 1;
            return;
        }
        self.last_fix_s = Some(measured_s);
        self.counters.accepted += 1;
        out(Event::Fix(GnssReading {
            measured_s,
            x_m,
            y_m,
            heading_rad,
            speed_mps,
        }));
    }
}

/// `$body*hh` with hh the checksum of body.
fn checksum_holds(text: &str) -> bool {
    let Some((body, sum)) = text[1..].rsplit_once('*') else {
        return false;
    };
    u8::from_str_radix(sum, 16).is_ok_and(|s| sum.len() == 2 && s == checksum(body.as_bytes()))
}

/// `<seq>,<ns>*hh` of the lockstep marker.
fn parse_tick(body: &str) -> Option<(u64, u64)> {
    let (fields, _) = body.split_once('*')?;
    let (seq, ns) = fields.split_once(',')?;
    Some((seq.parse().ok()?, ns.parse().ok()?))
}
