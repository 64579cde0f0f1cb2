//! The plant is a pure function of its inputs: two runs of a scenario are bit-identical
//! (the lockstep multi-process runs rely on it).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_plant::open_loop::Profile;
use ddev_plant::{Commands, Plant, PlantOutputs, Scenario};
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::Load;

fn run(scenario: &Scenario) -> Vec<PlantOutputs> {
    run_with(scenario, Plant::advance)
}

/// The run with `advance` as the integrator call (the CPU's best build, or the baseline).
fn run_with(scenario: &Scenario, advance: fn(&mut Plant, &Commands, usize)) -> Vec<PlantOutputs> {
    let params = VehicleParams::paper().unwrap();
    let mut plant = Plant::for_scenario(&params, scenario);
    let steer = Profile::parse("sine:0.04:0.7@0.5").unwrap();
    let mut out = Vec::new();
    for _ in 0..400 {
        let t = plant.time_s();
        let u = Commands {
            torque_nm: [60.0, 40.0, 55.0, 35.0],
            delta_rad: steer.at(t)[0],
        };
        out.push(plant.outputs(&u));
        advance(&mut plant, &u, 10);
    }
    out
}

/// Every scenario under `configs/scenarios/` (at least five), with its file's name.
fn every_scenario() -> Vec<(String, Scenario)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/scenarios");
    let mut all = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            all.push((path.display().to_string(), Scenario::load(&path).unwrap()));
        }
    }
    assert!(all.len() >= 5);
    all
}

#[test]
fn two_runs_of_every_scenario_are_bit_identical() {
    for (name, s) in every_scenario() {
        let (a, b) = (run(&s), run(&s));
        assert_eq!(a, b, "{name}");
        assert!(
            a.iter()
                .all(|o| o.state.x_m.is_finite() && o.state.yaw_rate_radps.is_finite())
        );
    }
}

/// The plant's AVX2 build (taken on a CPU that has AVX2, as this machine's) and its baseline
/// build give the same trajectory bit for bit on every scenario: neither fuses a multiply
/// into an add, so the wider instructions may not change a single rounding.
#[test]
fn the_avx2_and_baseline_builds_of_the_plant_agree_bit_for_bit() {
    for (name, s) in every_scenario() {
        let best = run(&s);
        let baseline = run_with(&s, Plant::advance_on_baseline);
        for (k, (a, b)) in best.iter().zip(&baseline).enumerate() {
            assert_eq!(a, b, "{name}: tick {k}");
        }
    }
    #[cfg(target_arch = "x86_64")]
    eprintln!(
        "this CPU has AVX2: {}",
        std::arch::is_x86_feature_detected!("avx2")
    );
}
