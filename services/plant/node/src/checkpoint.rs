//! The plant's checkpoint file (`ddev run` writes the last one before restarting a killed
//! plant): one line, `seq sim_time_ns` then the 19 state values, 4 torques and the steering
//! angle; Rust prints an f64 so that it parses back to the same bits.

use ddev_types::{Header, PlantCheckpoint};
use std::path::Path;

pub fn write(path: &Path, c: &PlantCheckpoint) -> std::io::Result<()> {
    let mut line = format!("{} {}", c.header.seq, c.header.sim_time_ns);
    for v in c.state.iter().chain(&c.torque_nm).chain([&c.delta_rad]) {
        line.push_str(&format!(" {v}"));
    }
    let tmp = path.with_extension("tmp");
    ddev_vehicle::config::output::write(&tmp, line + "\n")?;
    std::fs::rename(tmp, path)
}

/// Why a checkpoint file could not be read back.
#[derive(Debug, thiserror::Error)]
#[error("checkpoint {path}: {reason}")]
pub struct CheckpointError {
    pub path: std::path::PathBuf,
    pub reason: String,
}

pub fn read(path: &Path) -> Result<PlantCheckpoint, CheckpointError> {
    let fail = |reason: String| CheckpointError {
        path: path.to_path_buf(),
        reason,
    };
    // a checkpoint is one line of numbers
    let text = ddev_vehicle::config::bounded::read_text(path, 64 * 1024)
        .map_err(|e| fail(e.to_string()))?;
    let mut it = text.split_whitespace();
    let mut next = || it.next().ok_or_else(|| fail("too short".into()));
    let seq: u64 = next()?.parse().map_err(|e| fail(format!("seq: {e}")))?;
    let t_ns: u64 = next()?.parse().map_err(|e| fail(format!("time: {e}")))?;
    let mut v = [0.0; 24];
    for x in &mut v {
        *x = next()?.parse().map_err(|e| fail(format!("value: {e}")))?;
    }
    let mut c = PlantCheckpoint {
        header: Header::new(seq, t_ns),
        ..PlantCheckpoint::default()
    };
    c.state.copy_from_slice(&v[..19]);
    c.torque_nm.copy_from_slice(&v[19..23]);
    c.delta_rad = v[23];
    c.validate().map_err(|e| fail(e.to_string()))?;
    Ok(c)
}
