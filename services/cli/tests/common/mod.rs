//! What the tests that start one node by hand share: a realtime run spec with the repo's
//! configs, written to `out/run.toml`.

#![allow(clippy::unwrap_used, dead_code)]

use std::path::{Path, PathBuf};

use ddev_runtime::{RunSpec, Topology};
use ddev_vehicle::config::load_toml;

pub fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// A realtime spec (configs/deploy/realtime.toml) of `ticks` ticks, outputs under `out`.
pub fn realtime_spec(tag: &str, out: &Path, ticks: u64) -> RunSpec {
    let c = root().join("configs");
    RunSpec {
        prefix: format!("ddevtest_{tag}_{}_", std::process::id()),
        ticks,
        period_ms: 10,
        topology: load_toml::<Topology>(&c.join("deploy/realtime.toml")).unwrap(),
        vehicle: None,
        scenario: c.join("scenarios/dlc_72kmh.toml"),
        mpc: c.join("controllers/ampc.toml"),
        dyc: c.join("controllers/dyc.toml"),
        allocator: c.join("controllers/allocator.toml"),
        bridge: c.join("can/bridge.toml"),
        dyc_enabled: true,
        plant_csv: out.join("plant.csv"),
        can_log: out.join("can.log"),
        deadline_log: out.join("deadline_misses.jsonl"),
        latency_json: out.join("latency.json"),
        cycles_dir: out.to_path_buf(),
        recorder: false,
        crash: None,
        delay: None,
        solver_fault_every: 0,
    }
}

/// Write `spec` to `out/run.toml` (what `--spec` reads).
pub fn write_spec(spec: &RunSpec, out: &Path) -> PathBuf {
    let path = out.join("run.toml");
    std::fs::write(&path, toml::to_string(spec).unwrap()).unwrap();
    path
}
