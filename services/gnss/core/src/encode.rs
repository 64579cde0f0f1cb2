//! What the receiver sends each epoch (the HIL emulator's side, and `ddev sim`'s model of the
//! line): `$GNGGA` (time, position, fix quality), `$GNRMC` (date, validity, speed over
//! ground), `$GNHDT` (the dual antenna's true heading), each with its checksum and CRLF; a
//! receiver without a solution sends the same three with empty fields and quality 0. In
//! lockstep the emulator ends each tick's bytes with `$PDDEV,TICK,<seq>,<ns>` (a proprietary
//! sentence, as the candump log's lockstep stamps, so the ingest knows which tick it read).
//!
//! Resolution on the line: time 0.001 s (`hhmmss.sss`, as receivers of 10 Hz and more
//! send), position 1e-7 arc minute (0.19 mm), speed 0.001 kn, heading 0.001°. UTC is
//! [`ddev_vehicle::SIM_EPOCH_UNIX_S`] plus the time given to [`Burst::epoch`]: the
//! simulated time in lockstep and `ddev sim`; a realtime emulator adds its wall clock's
//! offset, so the stack reads real UTC as on a car.

use std::fmt::Write;

use chrono::{Datelike, Days, NaiveDate};
use ddev_vehicle::GnssReading;

use crate::geo::{LocalFrame, true_heading_deg};

/// Bytes of one tick on the line: three sentences of at most 82 characters and a marker.
pub const MAX_BURST: usize = 512;
/// Metres per second in a knot.
pub const MPS_PER_KNOT: f64 = 1852.0 / 3600.0;
/// Milliseconds in a day.
pub(crate) const MS_PER_DAY: i64 = 86_400_000;
/// Units of 1e-7 arc minute in a degree.
const UNITS_PER_DEG: u64 = 600_000_000;

/// The calendar date of the simulated time's zero, [`ddev_vehicle::SIM_EPOCH_UNIX_S`].
pub fn epoch_date() -> NaiveDate {
    NaiveDate::from_ymd_opt(2026, 1, 1).unwrap_or_default()
}

/// One tick's bytes, in a fixed buffer.
#[derive(Debug)]
pub struct Burst {
    buf: [u8; MAX_BURST],
    len: usize,
}

impl Default for Burst {
    fn default() -> Self {
        Self {
            buf: [0; MAX_BURST],
            len: 0,
        }
    }
}

impl Write for Burst {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let end = self.len + s.len();
        let dst = self.buf.get_mut(self.len..end).ok_or(std::fmt::Error)?;
        dst.copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

impl Burst {
    pub fn clear(&mut self) {
        self.len = 0;
    }

    pub fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    /// `$<body>*<checksum>\r\n`: the body written by `body`, its checksum the XOR of its bytes.
    fn sentence(&mut self, body: std::fmt::Arguments) -> std::fmt::Result {
        self.write_char('$')?;
        let start = self.len;
        self.write_fmt(body)?;
        let sum = checksum(&self.buf[start..self.len]);
        write!(self, "*{sum:02X}\r\n")
    }

    /// The three sentences of an epoch measured at `measured_s` (s since the epoch date);
    /// `None` or a reading that is not finite: the receiver has no solution.
    pub fn epoch(
        &mut self,
        frame: &LocalFrame,
        measured_s: f64,
        fix: Option<&GnssReading>,
    ) -> std::fmt::Result {
        let ms = (measured_s.max(0.0) * 1000.0).round() as i64;
        let (day, tod) = (ms / MS_PER_DAY, ms % MS_PER_DAY);
        let time = Hms(tod);
        let date = epoch_date()
            .checked_add_days(Days::new(day.unsigned_abs()))
            .unwrap_or_default();
        let date = Dmy(date);
        let fix = fix.filter(|g| {
            [g.x_m, g.y_m, g.heading_rad, g.speed_mps]
                .iter()
                .all(|v| v.is_finite())
        });
        let Some(g) = fix else {
            self.sentence(format_args!("GNGGA,{time},,,,,0,00,99.99,,M,,M,,"))?;
            self.sentence(format_args!("GNRMC,{time},V,,,,,,,{date},,,N"))?;
            return self.sentence(format_args!("GNHDT,,T"));
        };
        let (lat, lon) = frame.to_geodetic(g.x_m, g.y_m);
        let (lat, lon) = (Angle(lat, 2, ['N', 'S']), Angle(lon, 3, ['E', 'W']));
        let knots = g.speed_mps / MPS_PER_KNOT;
        let heading = true_heading_deg(g.heading_rad);
        self.sentence(format_args!(
            "GNGGA,{time},{lat},{lon},4,12,0.6,0.000,M,0.000,M,,"
        ))?;
        self.sentence(format_args!(
            "GNRMC,{time},A,{lat},{lon},{knots:.3},,{date},,,R"
        ))?;
        self.sentence(format_args!("GNHDT,{heading:.3},T"))
    }

    /// The lockstep marker: the bytes before it belong to tick `seq` (at `sim_time_ns`).
    pub fn tick(&mut self, seq: u64, sim_time_ns: u64) -> std::fmt::Result {
        self.sentence(format_args!("PDDEV,TICK,{seq},{sim_time_ns}"))
    }
}

/// The NMEA checksum: the XOR of the bytes between `$` and `*`.
pub fn checksum(body: &[u8]) -> u8 {
    body.iter().fold(0, |a, b| a ^ b)
}

/// Time of day, `hhmmss.sss`, from milliseconds.
struct Hms(i64);

impl std::fmt::Display for Hms {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let s = self.0 / 1000;
        write!(
            f,
            "{:02}{:02}{:02}.{:03}",
            s / 3600,
            s / 60 % 60,
            s % 60,
            self.0 % 1000
        )
    }
}

/// A date, `ddmmyy`.
struct Dmy(NaiveDate);

impl std::fmt::Display for Dmy {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let d = self.0;
        write!(f, "{:02}{:02}{:02}", d.day(), d.month(), d.year() % 100)
    }
}

/// A latitude (2 degree digits, N/S) or longitude (3, E/W): `dddmm.mmmmmmm,H`.
struct Angle(f64, usize, [char; 2]);

impl std::fmt::Display for Angle {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let Angle(deg, width, [pos, neg]) = *self;
        let units = (deg.abs() * UNITS_PER_DEG as f64).round() as u64;
        let (d, rest) = (units / UNITS_PER_DEG, units % UNITS_PER_DEG);
        let (min, frac) = (rest / 10_000_000, rest % 10_000_000);
        let hemisphere = if deg < 0.0 { neg } else { pos };
        write!(f, "{d:0width$}{min:02}.{frac:07},{hemisphere}")
    }
}
