//! The plant is a pure function of its inputs: two runs of a scenario are bit-identical
//! (the lockstep multi-process runs of later issues rely on it).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_plant::open_loop::Profile;
use ddev_plant::{Commands, Plant, PlantOutputs, Scenario};
use ddev_vehicle::VehicleParams;
use ddev_vehicle::config::Load;

fn run(scenario: &Scenario) -> Vec<PlantOutputs> {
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
        plant.advance(&u, 10);
    }
    out
}

#[test]
fn two_runs_of_every_scenario_are_bit_identical() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/scenarios");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let s = Scenario::load(&path).unwrap();
        let (a, b) = (run(&s), run(&s));
        assert_eq!(a, b, "{}", path.display());
        assert!(
            a.iter()
                .all(|o| o.state.x_m.is_finite() && o.state.yaw_rate_radps.is_finite())
        );
        n += 1;
    }
    assert!(n >= 5);
}
