//! Set-ups shared by the system tests: the closed loop on the files under `configs/`.

#![allow(dead_code, clippy::unwrap_used)] // each test uses some of it; a panic is a failure

use ddev_vehicle::config::Load;
use std::path::{Path, PathBuf};

use ddev_allocator::AllocatorConfig;
use ddev_ampc::MpcConfig;
use ddev_dyc::DycConfig;
use ddev_plant::Scenario;
use ddev_sim::{SimRow, SimSetup, Simulation, Summary};
use ddev_vehicle::VehicleParams;

pub fn configs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")
}

/// The closed loop of `configs/scenarios/<scenario>` with `configs/controllers/<mpc>`, the
/// default DYC, allocator and bridge, at 10 ms.
pub fn setup(scenario: &str, mpc: &str, dyc: bool) -> SimSetup {
    let c = configs();
    SimSetup {
        params: VehicleParams::paper().unwrap(),
        scenario: Scenario::load(&c.join("scenarios").join(scenario)).unwrap(),
        mpc: MpcConfig::load(&c.join("controllers").join(mpc)).unwrap(),
        dyc: DycConfig::load(&c.join("controllers/dyc.toml")).unwrap(),
        allocator: AllocatorConfig::load(&c.join("controllers/allocator.toml")).unwrap(),
        bridge: ddev_vehicle::config::load_toml(&c.join("can/bridge.toml")).unwrap(),
        dyc_enabled: dyc,
        control_period_s: 0.01,
        solver_fault_every: 0,
        state_source: ddev_vehicle::StateSource::Plant,
        sensor_link: ddev_vehicle::SensorLink::Bus,
        estimator: ddev_estimator::EstimatorConfig::load(&c.join("controllers/estimator.toml"))
            .unwrap(),
        mismatch: ddev_sim::Mismatch::default(),
    }
}

/// Run a set-up to its end: the summary and every row.
pub fn run(setup: SimSetup) -> (Summary, Vec<SimRow>) {
    let mut rows = Vec::new();
    let s = Simulation::new(setup).unwrap().run(|r| rows.push(*r));
    (s, rows)
}

/// The largest |f(row)| over the rows.
pub fn max_abs(rows: &[SimRow], f: impl Fn(&SimRow) -> f64) -> f64 {
    rows.iter().map(|r| f(r).abs()).fold(0.0, f64::max)
}
