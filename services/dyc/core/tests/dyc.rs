//! DYC controller: config, schedule, reference, bad input.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_dyc::lqr::LqrGains;
use ddev_dyc::{Dyc, DycConfig, DycInput, DycStatus, PathErrors};
use ddev_vehicle::config::Load;
use ddev_vehicle::two_dof::TwoDof;
use ddev_vehicle::{GRAVITY_MPS2, VehicleParams};
use nalgebra::Matrix2;

fn cfg() -> DycConfig {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../configs/controllers/dyc.toml"
    );
    DycConfig::load(std::path::Path::new(p)).unwrap()
}

fn dyc() -> Dyc {
    Dyc::new(&VehicleParams::paper().unwrap(), cfg(), 0.01).unwrap()
}

fn input(vx: f64, r: f64, delta: f64) -> DycInput {
    DycInput {
        vx_mps: vx,
        yaw_rate_radps: r,
        beta_rad: 0.0,
        beta_rate_radps: 0.0,
        delta_rad: delta,
        mu: 0.6,
        target_speed_mps: vx,
        target_accel_mps2: 0.0,
        coasting: false,
        yaw_control_enabled: true,
        lateral_state_ok: true,
        steering_failed: false,
        path: PathErrors {
            lateral_error_m: 0.0,
            course_error_rad: 0.0,
        },
    }
}

#[test]
fn interpolated_gains_are_close_to_exact() {
    let d = dyc();
    let c = cfg();
    let params = VehicleParams::paper().unwrap();
    let q = Matrix2::new(c.lqr.q_beta, 0.0, 0.0, c.lqr.q_yaw_rate);
    for vx in [3.25, 10.25, 17.75, 20.0, 33.3] {
        let m = TwoDof::linear(&params, vx);
        let (exact, _) = LqrGains::design(&m.a, &m.b, &m.e, &q, c.lqr.r_mz).unwrap();
        let got = d.gains_at(vx);
        for (g, e) in [
            (got.k[0], exact.k[0]),
            (got.k[1], exact.k[1]),
            (got.g_ref[1], exact.g_ref[1]),
            (got.g_delta, exact.g_delta),
        ] {
            assert!((g - e).abs() <= 5e-3 * e.abs(), "vx {vx}: {g} vs {e}");
        }
    }
    let g20 = d.gains_at(20.0);
    println!("gains at 20 m/s: {g20:?}");
    assert!(
        g20.k[1] > 5e3 && g20.k[1] < 5e4,
        "yaw-rate gain in the designed range"
    );
}

#[test]
fn reference_is_the_2dof_steady_state_limited_by_friction() {
    let mut d = dyc();
    let out = d.step(&input(20.0, 0.0, 0.01));
    assert!(
        (out.yaw_rate_d_radps - 0.07201).abs() < 1e-4,
        "7.201 1/s x 0.01 rad"
    );
    assert_eq!(out.yaw_rate_ref_radps, out.yaw_rate_d_radps);
    let out = d.step(&input(20.0, 0.0, 0.1));
    let r_max = 0.85 * 0.6 * GRAVITY_MPS2 / 20.0;
    assert!((out.yaw_rate_max_radps - r_max).abs() < 1e-12);
    assert_eq!(out.yaw_rate_ref_radps, r_max);
    let out = d.step(&input(20.0, 0.0, -0.1));
    assert_eq!(out.yaw_rate_ref_radps, -r_max);
}

#[test]
fn a_yaw_rate_excess_gets_a_restoring_moment_that_ramps_in() {
    let mut d = dyc();
    // over-rotating to the left (oversteer): DYC must push the yaw back (M_z < 0)
    let mut last = 0.0;
    for k in 0..15 {
        let out = d.step(&input(20.0, 0.3, 0.02));
        assert!(out.active);
        assert!(
            out.mz_nm <= 0.0 && out.mz_nm <= last + 1e-9,
            "tick {k}: {}",
            out.mz_nm
        );
        last = out.mz_nm;
        if k == 0 {
            assert!(
                (out.mz_nm - 0.1 * out.mz_lqr_nm).abs() < 1e-9,
                "first tick: 10 % of the moment"
            );
        }
    }
    assert!(last < -1000.0);
    // calm again: after the minimum on-time, it releases and ramps out
    let mut ticks = 0;
    while d.step(&input(20.0, 0.144, 0.02)).mz_nm.abs() > 0.0 {
        ticks += 1;
        assert!(ticks < 100);
    }
    assert!(ticks >= 10, "ramped out, not stepped: {ticks}");
}

#[test]
fn inactive_or_disabled_yaw_control_gives_no_moment_but_speed_control() {
    let mut d = dyc();
    let mut inp = input(20.0, 0.072, 0.01);
    inp.target_speed_mps = 21.0;
    let out = d.step(&inp);
    assert!(!out.active && out.mz_nm == 0.0);
    assert!(out.fx_n > 0.0, "accelerates toward 21 m/s");
    inp.yaw_control_enabled = false;
    inp.yaw_rate_radps = 0.5;
    let out = d.step(&inp);
    assert!(!out.active && out.mz_nm == 0.0 && out.status == DycStatus::Ok);
}

#[test]
fn bad_input_gives_an_explicit_status_and_zero_output() {
    let mut d = dyc();
    let ok = input(20.0, 0.1, 0.02);
    for bad in [
        DycInput {
            vx_mps: f64::NAN,
            ..ok
        },
        DycInput {
            yaw_rate_radps: f64::INFINITY,
            ..ok
        },
        DycInput {
            beta_rad: f64::NAN,
            ..ok
        },
        DycInput {
            delta_rad: f64::NEG_INFINITY,
            ..ok
        },
        DycInput { mu: 0.0, ..ok },
        DycInput { mu: -0.3, ..ok },
        DycInput {
            target_speed_mps: f64::NAN,
            ..ok
        },
    ] {
        let out = d.step(&bad);
        assert_eq!(out.status, DycStatus::InvalidInput);
        assert_eq!((out.fx_n, out.mz_nm, out.active), (0.0, 0.0, false));
    }
    let slow = d.step(&DycInput { vx_mps: 0.4, ..ok });
    assert_eq!(slow.status, DycStatus::LowSpeed);
    assert_eq!(slow.mz_nm, 0.0);
    assert!(slow.fx_n.is_finite());
}

#[test]
fn bad_config_is_refused() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../configs/controllers/dyc.toml"
    ))
    .unwrap();
    let bad = text.replace("r_mz = 1.0e-6", "r_mz = 0.0");
    let e = ddev_vehicle::config::parse_toml::<DycConfig>(&bad, std::path::Path::new("dyc.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("lqr.r_mz") && e.contains("allowed"), "{e}");
}

/// ISO 3888-2's coasting: with the accelerator released the speed loop gives no force, even
/// 2 m/s below target (held, it drives); the yaw moment still acts; once the steering
/// fallback is engaged it brakes toward its safe speed, coasting or not.
#[test]
fn coasting_releases_the_drive_force_but_not_the_yaw_moment_or_the_fallback() {
    let held = dyc().step(&DycInput {
        target_speed_mps: 18.0,
        ..input(16.0, 0.3, 0.02)
    });
    assert!(
        held.fx_n > 100.0,
        "held: drives toward the target, {}",
        held.fx_n
    );
    let coasting = dyc().step(&DycInput {
        target_speed_mps: 18.0,
        coasting: true,
        ..input(16.0, 0.3, 0.02)
    });
    assert_eq!(coasting.fx_n, 0.0);
    assert_eq!(coasting.mz_nm, held.mz_nm, "the yaw moment is the same");
    assert!(coasting.mz_nm != 0.0);
    let mut d = dyc();
    let failed = DycInput {
        coasting: true,
        steering_failed: true,
        ..input(20.0, 0.0, 0.0)
    };
    let mut fx = 0.0;
    for _ in 0..50 {
        fx = d.step(&failed).fx_n;
    }
    assert!(fx < -100.0, "the fallback brakes while coasting: {fx}");
}
