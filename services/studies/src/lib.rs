//! The studies of the closed loop in one process, each a plain options struct and a `run`:
//! `ddev sim` ([`sim`]), the open-loop plant ([`open_loop`]), one AMPC step laid open
//! ([`explain`]), the paper's experiments ([`compare`]), the ISO 3888 entry-speed limits
//! ([`limits`]), the AMPC speed table's tuning ([`tune`]), the shards of a study split over
//! machines ([`shard`], [`merge`]), and the FMU export ([`export_fmu`]).

pub mod compare;
pub mod explain;
pub mod export_fmu;
mod fmu_library;
pub mod limits;
pub mod open_loop;
pub mod shard;
pub mod sim;
mod sim_mcap;
pub mod tune;

use std::path::PathBuf;

/// `ddev merge FILES [--out DIR]`: the shard files of one study into its tables and
/// figures, the same as one unsharded run writes.
pub fn merge(files: &[PathBuf], out: Option<PathBuf>) -> anyhow::Result<()> {
    match shard::command_of(files)?.as_str() {
        compare::COMMAND => compare::merge(files, out),
        limits::COMMAND => limits::merge(files, out),
        tune::COMMAND => tune::merge(files, out),
        other => anyhow::bail!(
            "{}: shards of `ddev {other}`, which has no merge",
            files
                .first()
                .map_or(String::new(), |f| f.display().to_string())
        ),
    }
}
