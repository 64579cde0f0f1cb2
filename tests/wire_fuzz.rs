//! Every wire message's `validate()` under random input (seeded, bounded, in `cargo test`):
//! any bit pattern — NaN, ±Inf, subnormals, huge values, garbage status codes — never panics,
//! and a message with a non-finite value in any field is always rejected, so a subscriber
//! never acts on it.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_types::{ChassisDemand, Health, SteeringCmd, VehicleState, WheelTorqueCmd};
use ddev_vehicle::State;
use proptest::prelude::*;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 500,
        rng_seed: proptest::test_runner::RngSeed::Fixed(5),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Any f64 at all, NaN and the infinities often.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => any::<u64>().prop_map(f64::from_bits),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        2 => -100.0..100.0f64,
    ]
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn vehicle_state(v in prop::collection::vec(wild(), 23)) {
        let state = State {
            x_m: v[0], y_m: v[1], yaw_rad: v[2], vx_mps: v[3], vy_mps: v[4],
            yaw_rate_radps: v[5], beta_rad: v[6], beta_rate_radps: v[7], ax_mps2: v[8],
            ay_mps2: v[9], delta_rad: v[10],
            wheel_speed_radps: [v[11], v[12], v[13], v[14]],
            wheel_load_n: [v[15], v[16], v[17], v[18]],
            mu: v[19], distance_m: v[20], t_s: v[21],
            ..Default::default()
        };
        let s = VehicleState::new(Default::default(), state);
        let ok = s.validate().is_ok();
        prop_assert!(!ok || v[..22].iter().all(|x| x.is_finite()));
    }

    #[test]
    fn commands(v in prop::collection::vec(wild(), 12), codes in prop::array::uniform4(any::<u8>())) {
        let c = SteeringCmd {
            delta_rad: v[0], q_y: v[1], r_delta: v[2], slack: v[3], s_m: v[4],
            lateral_error_m: v[5], heading_error_rad: v[6], status: codes[0], fallback: codes[1],
            ..Default::default()
        };
        prop_assert!(c.validate().is_err() || v[..7].iter().all(|x| x.is_finite()));
        let d = ChassisDemand {
            fx_n: v[7], mz_nm: v[8], delta_rad: v[9], yaw_rate_ref_radps: v[10],
            ..Default::default()
        };
        prop_assert!(d.validate().is_err() || v[7..11].iter().all(|x| x.is_finite()));
        let t = WheelTorqueCmd {
            torque_nm: [v[0], v[1], v[2], v[3]], delta_rad: v[11], status: codes[2],
            ..Default::default()
        };
        let finite = [v[0], v[1], v[2], v[3], v[11]].iter().all(|x| x.is_finite());
        prop_assert!(t.validate().is_err() || finite);
        let h = Health { state: codes[2], last_status: codes[3], ..Default::default() };
        let _ = h.validate();
    }
}
