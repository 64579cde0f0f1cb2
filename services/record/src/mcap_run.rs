//! What `ddev run` adds to its MCAP recording once the nodes have stopped: the deadline
//! misses (from the run's JSON-lines log, on `ddev/deadline_misses`), the run spec and the
//! config files it names as attachments, and the run's identity as `ddev.run` metadata.

use std::path::Path;

use ddev_runtime::monitor::DeadlineMiss;
use ddev_stack::RunSpec;

use crate::mcap_out::{McapOut, schema_json};

/// The channel of the deadline misses (one message per miss, at its tick's time).
pub const DEADLINE_MISSES: &str = "ddev/deadline_misses";
pub const DEADLINE_MISS_TYPE: &str = "ddev.DeadlineMiss";

/// What `ddev run` writes last, once the nodes have stopped: the deadline misses; then the
/// summary and index.
pub fn finish(out: &mut McapOut, spec: &RunSpec) {
    add_deadline_misses(out, spec);
    out.finish();
}

/// The run's identity (the `ddev.run` metadata record at the start of its recording).
pub fn identity(spec: &RunSpec, label: &str) -> Vec<(&'static str, String)> {
    vec![
        ("prefix", spec.prefix.clone()),
        ("clock", format!("{:?}", spec.topology.clock).to_lowercase()),
        ("events", spec.topology.events.name().to_string()),
        ("period_ms", spec.period_ms.to_string()),
        ("variant", label.to_string()),
        ("scenario", spec.scenario.display().to_string()),
        ("ddev_version", env!("CARGO_PKG_VERSION").to_string()),
    ]
}

/// The run spec and every config file it names, as a recording attaches them: named by
/// their role (`run.toml`, `scenario.toml`, `mpc.toml`, …), never by a path of this machine.
/// A file that cannot be read is named on stderr (`who: …`) and left out.
pub fn config_files(spec: &RunSpec, spec_path: &Path, who: &str) -> Vec<(String, Vec<u8>)> {
    let roles = [
        ("run", Some(spec_path)),
        ("scenario", Some(spec.scenario.as_path())),
        ("mpc", Some(spec.mpc.as_path())),
        ("dyc", Some(spec.dyc.as_path())),
        ("allocator", Some(spec.allocator.as_path())),
        ("bridge", Some(spec.bridge.as_path())),
        ("vehicle", spec.vehicle.as_deref()),
        ("estimator", spec.estimator.as_deref()),
    ];
    roles
        .into_iter()
        .filter_map(|(role, f)| Some((role, f?)))
        .filter_map(|(role, f)| {
            match ddev_vehicle::config::bounded::read(f, ddev_vehicle::config::MAX_CONFIG_BYTES) {
                Ok(bytes) => Some((format!("{role}.toml"), bytes)),
                Err(e) => {
                    ddev_runtime::errln!("{who}: {e} (not attached to the recording)");
                    None
                }
            }
        })
        .collect()
}

/// The media type of an attachment by its name.
pub fn media_type(name: &str) -> &'static str {
    match name.rsplit('.').next() {
        Some("toml") => "application/toml",
        Some("dbc") => "text/plain",
        _ => "application/octet-stream",
    }
}

/// Every line of the run's deadline log that parses, at its tick's time (read line by line
/// within its bounds; a log that cannot be read is named on stderr).
fn add_deadline_misses(out: &mut McapOut, spec: &RunSpec) {
    if !spec.deadline_log.exists() {
        return;
    }
    let period_ns = u64::from(spec.period_ms) * 1_000_000;
    let read = ddev_runtime::monitor::read_log(&spec.deadline_log, |miss: DeadlineMiss| {
        if let Some(ch) = out.channel_named(
            DEADLINE_MISSES,
            DEADLINE_MISS_TYPE,
            schema_json::<DeadlineMiss>,
        ) {
            out.write_json(ch, miss.tick, miss.tick.saturating_mul(period_ns), &miss);
        }
    });
    if let Err(e) = read {
        ddev_runtime::errln!("ddev run: {e} (no deadline misses in the recording)");
    }
}
