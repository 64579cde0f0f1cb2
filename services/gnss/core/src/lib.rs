//! GNSS over a serial line (NMEA 0183): the sentences a dual-antenna RTK receiver sends
//! ([`encode`]: the HIL emulator's side), the stack's ingest that checks them and converts
//! them to the local frame ([`ingest`]), a realtime fix placed on the stack's time
//! ([`stack_time`]), and both ends in one process for `ddev sim` ([`line`]). Pure: no
//! clock, no I/O, no allocation.

pub mod encode;
pub mod geo;
pub mod ingest;
pub mod line;
pub mod stack_time;

pub use encode::Burst;
pub use geo::LocalFrame;
pub use ingest::{Event, GnssConfig, GnssCounters, GnssIngest};
pub use line::{GnssLine, write_tick};
pub use stack_time::StackClock;
