//! Read an MCAP recording as `ddev run` and `ddev sim --out` write it: list each channel with
//! its message count and schema, and decode the first `ddev/plant/vehicle_state` message (one
//! JSON `VehicleState` per message). Without an argument it first records one itself: the
//! closed loop on the embedded double lane change, into a temporary folder it removes.
//!
//! Run: `cargo run -p ddev-examples --example read_recording [-- FILE.mcap]`

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;

use ddev_studies::sim::{SimOptions, run};
use ddev_types::{VEHICLE_STATE, VehicleState};

fn main() -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("ddev_example_{}", std::process::id()));
    let file = match std::env::args_os().nth(1) {
        Some(f) => PathBuf::from(f),
        None => record(&dir)?,
    };
    let bytes = std::fs::read(&file).with_context(|| file.display().to_string())?;
    let mut channels: BTreeMap<String, (u64, String)> = BTreeMap::new();
    let mut first = None;
    for message in mcap::MessageStream::new(&bytes)? {
        let message = message?;
        let ch = &message.channel;
        let schema = ch.schema.as_ref().map_or("-", |s| s.name.as_str());
        channels
            .entry(ch.topic.clone())
            .or_insert((0, schema.into()))
            .0 += 1;
        if ch.topic == VEHICLE_STATE.name && first.is_none() {
            first = Some(serde_json::from_slice::<VehicleState>(&message.data)?);
        }
    }
    println!("{}: {} channels", file.display(), channels.len());
    for (topic, (count, schema)) in &channels {
        println!("  {topic:32} {count:5} messages, schema {schema}");
    }
    if let Some(m) = first {
        let (k, t_s) = (m.header.seq, m.header.sim_time_ns as f64 * 1e-9);
        let vx = m.state.vx_mps;
        println!("first vehicle state: tick {k}, t = {t_s:.2} s, v_x = {vx:.2} m/s");
    }
    if dir.exists() {
        std::fs::remove_dir_all(&dir)?;
    }
    Ok(())
}

/// `ddev sim --out DIR`: the run's CSV and, beside it, `<scenario>_<variant>.mcap`.
fn record(dir: &Path) -> anyhow::Result<PathBuf> {
    run(&SimOptions {
        scenario: None,
        variant: ddev_variant::Variant::default(),
        out: Some(dir.to_path_buf()),
        no_mcap: false,
        columns: false,
        json: false,
    })?;
    let mut files = std::fs::read_dir(dir)?.flatten().map(|e| e.path());
    files
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .ok_or_else(|| anyhow::anyhow!("no recording in {}", dir.display()))
}
