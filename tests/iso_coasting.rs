//! ISO 3888-2's coasting: `configs/scenarios/iso3888_2_60kmh.toml` holds 60 km/h
//! through the entry lane and releases the accelerator at its end (12 m): from there the
//! speed loop commands no drive force and the vehicle slows, while the yaw moment still acts.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use ddev_vehicle::SpeedProfile;

#[test]
fn the_iso_3888_2_run_coasts_from_the_end_of_the_entry_lane() {
    let setup = support::setup("iso3888_2_60kmh.toml", "ampc.toml", true);
    let SpeedProfile::CoastFrom { speed_kmh, from_m } = setup.scenario.speed else {
        panic!("the ISO 3888-2 scenario coasts: {:?}", setup.scenario.speed);
    };
    let (_, rows) = support::run(setup);
    let at = |r: &ddev_sim::SimRow| r.plant.state.distance_m;
    // held before: within 1 % of the entry speed, driving
    let before: Vec<_> = rows.iter().filter(|r| at(r) < from_m).collect();
    assert!(
        before.len() > 50,
        "{} ticks in the entry lane",
        before.len()
    );
    for r in &before {
        assert!((r.plant.state.vx_mps * 3.6 - speed_kmh).abs() < 0.01 * speed_kmh);
    }
    // released after: no drive force, the speed falls all the way, the yaw moment acts
    let after: Vec<_> = rows.iter().filter(|r| at(r) >= from_m).collect();
    assert!(
        after.iter().all(|r| r.dyc.fx_n == 0.0),
        "no drive force once released"
    );
    assert!(
        after
            .windows(2)
            .all(|w| w[1].plant.state.vx_mps <= w[0].plant.state.vx_mps + 1e-9)
    );
    let end = after.last().unwrap().plant.state.vx_mps * 3.6;
    assert!(end < 0.9 * speed_kmh, "coasted down to {end} km/h");
    assert!(
        after.iter().any(|r| r.dyc.mz_nm.abs() > 100.0),
        "the DYC still acts"
    );
}
