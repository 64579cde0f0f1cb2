//! Helpers shared by the benches: per-call latency percentiles measured in the same run as
//! the baseline they are compared with.

use std::time::Instant;

/// Latency distribution of one measured function, ns.
#[derive(Debug, Clone, Copy)]
pub struct Percentiles {
    pub median_ns: f64,
    pub p99_ns: f64,
    pub max_ns: f64,
}

/// Time `n` calls of `f` one by one (after `n / 10` warm-up calls).
pub fn measure(n: usize, mut f: impl FnMut(usize)) -> Percentiles {
    for i in 0..n / 10 {
        f(i);
    }
    let mut t = Vec::with_capacity(n);
    for i in 0..n {
        let start = Instant::now();
        f(i);
        t.push(start.elapsed().as_nanos() as f64);
    }
    t.sort_by(f64::total_cmp);
    let at = |q: f64| t[((t.len() as f64 - 1.0) * q).round() as usize];
    Percentiles {
        median_ns: at(0.5),
        p99_ns: at(0.99),
        max_ns: at(1.0),
    }
}

/// Print one row of a comparison table: candidate against baseline, same run.
pub fn report(name: &str, candidate: Percentiles, baseline_name: &str, baseline: Percentiles) {
    let us = |v: f64| v / 1000.0;
    println!(
        "{name:<34} median {:>8.2} µs  p99 {:>8.2} µs  max {:>8.2} µs | {baseline_name:<30} median {:>8.2} µs  p99 {:>8.2} µs | speed-up median {:>6.1}x  p99 {:>6.1}x",
        us(candidate.median_ns),
        us(candidate.p99_ns),
        us(candidate.max_ns),
        us(baseline.median_ns),
        us(baseline.p99_ns),
        baseline.median_ns / candidate.median_ns,
        baseline.p99_ns / candidate.p99_ns,
    );
}

/// A small deterministic pseudo-random sequence in [0, 1) (no dependency, same every run).
pub struct Lcg(pub u64);

impl Lcg {
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The closed loop the benches replay: `scenario` (a file under configs/scenarios) with the
/// paper's vehicle and the shipped controllers, the DYC on, a 10 ms tick, the plant's state
/// as the controllers' input and the sensors on the bus.
pub fn closed_loop_setup(scenario: &str) -> Result<ddev_sim::SimSetup, Box<dyn std::error::Error>> {
    use ddev_vehicle::config::Load;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    Ok(ddev_sim::SimSetup {
        params: ddev_vehicle::VehicleParams::paper()?,
        scenario: ddev_plant::Scenario::load(&root.join("scenarios").join(scenario))?,
        mpc: ddev_ampc::MpcConfig::load(&root.join("controllers/ampc.toml"))?,
        dyc: ddev_dyc::DycConfig::load(&root.join("controllers/dyc.toml"))?,
        allocator: Default::default(),
        bridge: ddev_vehicle::config::load_toml(&root.join("can/bridge.toml"))?,
        dyc_enabled: true,
        control_period_s: 0.01,
        solver_fault_every: 0,
        state_source: ddev_vehicle::StateSource::Plant,
        sensor_link: ddev_vehicle::SensorLink::Bus,
        estimator: ddev_estimator::EstimatorConfig::load(&root.join("controllers/estimator.toml"))?,
        mismatch: ddev_sim::Mismatch::default(),
    })
}
