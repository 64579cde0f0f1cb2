//! What `ddev run` adds to its MCAP recording once the nodes have stopped: the deadline
//! misses (from the run's JSON-lines log, on `ddev/deadline_misses`), the run spec and the
//! config files it names as attachments, and the run's identity as `ddev.run` metadata.

use std::path::Path;

use ddev_runtime::RunSpec;
use ddev_runtime::monitor::DeadlineMiss;

use crate::mcap_out::{McapOut, schema_json};

/// The channel of the deadline misses (one message per miss, at its tick's time).
pub const DEADLINE_MISSES: &str = "ddev/deadline_misses";
pub const DEADLINE_MISS_TYPE: &str = "ddev.DeadlineMiss";

pub fn finish(out: &mut McapOut, spec: &RunSpec, spec_path: &Path, label: &str) {
    add_deadline_misses(out, spec);
    for (name, bytes) in config_files(spec, spec_path, "ddev run") {
        out.attach(&name, "application/toml", &bytes);
    }
    let identity = [
        ("prefix", spec.prefix.clone()),
        ("clock", format!("{:?}", spec.topology.clock).to_lowercase()),
        ("events", spec.topology.events.name().to_string()),
        ("period_ms", spec.period_ms.to_string()),
        ("variant", label.to_string()),
        ("scenario", spec.scenario.display().to_string()),
        ("ddev_version", env!("CARGO_PKG_VERSION").to_string()),
    ];
    out.identity(&identity);
    out.finish();
}

/// The run spec and every config file it names, (path, bytes), as a recording attaches
/// them; a file that cannot be read is named on stderr (`who: …`) and left out.
pub fn config_files(spec: &RunSpec, spec_path: &Path, who: &str) -> Vec<(String, Vec<u8>)> {
    let mut files = vec![spec_path.to_path_buf()];
    files.extend(
        [
            &spec.scenario,
            &spec.mpc,
            &spec.dyc,
            &spec.allocator,
            &spec.bridge,
        ]
        .into_iter()
        .chain(spec.vehicle.as_ref())
        .chain(spec.estimator.as_ref())
        .cloned(),
    );
    files
        .into_iter()
        .filter_map(|f| {
            match ddev_vehicle::config::bounded::read(&f, ddev_vehicle::config::MAX_CONFIG_BYTES) {
                Ok(bytes) => Some((f.display().to_string(), bytes)),
                Err(e) => {
                    ddev_runtime::errln!("{who}: {e} (not attached to the recording)");
                    None
                }
            }
        })
        .collect()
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
