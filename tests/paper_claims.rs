//! The directions of the paper's claims on our plant: every experiment of
//! configs/experiments/tab*.toml run in lockstep, RMS compared as the paper does.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use std::collections::HashMap;

use ddev_sim::{Simulation, Summary, SummaryBuilder};

/// Run (scenario, [(label, mpc file, dyc)]) and return the summaries by label.
fn run(scenario: &str, variants: &[(&str, &str, bool)]) -> HashMap<String, Summary> {
    variants
        .iter()
        .map(|(label, mpc, dyc)| {
            let setup = support::setup(scenario, mpc, *dyc);
            let s = Simulation::new(setup).unwrap().run(|_| {});
            (label.to_string(), s)
        })
        .collect()
}

#[test]
fn tab2_ampc_tracks_better_than_ltv_mpc_at_18_kmh() {
    let r = run(
        "dlc_18kmh.toml",
        &[
            ("ltv", "ltv_mpc_40kmh.toml", false),
            ("ampc", "ampc.toml", false),
        ],
    );
    assert!(
        r["ampc"].rms_lateral_error_m < r["ltv"].rms_lateral_error_m,
        "{r:?}"
    );
}

#[test]
fn tab3_ampc_beats_ltv_mpc_in_lateral_yaw_rate_and_sideslip_at_62_kmh() {
    let r = run(
        "dlc_62kmh.toml",
        &[
            ("ltv", "ltv_mpc_40kmh.toml", false),
            ("ampc", "ampc.toml", false),
        ],
    );
    let (a, l) = (&r["ampc"], &r["ltv"]);
    assert!(a.rms_lateral_error_m < l.rms_lateral_error_m, "{r:?}");
    assert!(a.rms_yaw_rate_degps < l.rms_yaw_rate_degps, "{r:?}");
    assert!(a.rms_beta_deg < l.rms_beta_deg, "{r:?}");
}

#[test]
fn tab4_dyc_lowers_yaw_rate_error_and_ampc_dyc_is_best() {
    let r = run(
        "dlc_5_65kmh.toml",
        &[
            ("ltv", "ltv_mpc_35kmh.toml", false),
            ("ltv_dyc", "ltv_mpc_35kmh.toml", true),
            ("ampc", "ampc.toml", false),
            ("ampc_dyc", "ampc.toml", true),
        ],
    );
    let e = |k: &str| r[k].rms_yaw_rate_error_degps;
    assert!(
        e("ltv_dyc") < e("ltv") && e("ampc_dyc") < e("ampc"),
        "DYC lowers the yaw-rate error: {r:?}"
    );
    for k in ["ltv", "ltv_dyc", "ampc"] {
        assert!(
            e("ampc_dyc") < e(k),
            "AMPC+DYC lowest yaw-rate error (vs {k})"
        );
    }
    assert!(
        r["ampc_dyc"].rms_lateral_error_m < r["ampc"].rms_lateral_error_m,
        "{r:?}"
    );
}

#[test]
fn tab5_ampc_dyc_keeps_lateral_accuracy_and_cuts_the_yaw_rate_error_of_ampc() {
    let r = run(
        "dlc_72kmh.toml",
        &[
            ("ltv_dyc", "ltv_mpc_60kmh.toml", true),
            ("ampc", "ampc.toml", false),
            ("ampc_dyc", "ampc.toml", true),
        ],
    );
    let (ad, a) = (&r["ampc_dyc"], &r["ampc"]);
    assert!(
        ad.rms_yaw_rate_error_degps < a.rms_yaw_rate_error_degps,
        "{r:?}"
    );
    let lateral_change = (ad.rms_lateral_error_m - a.rms_lateral_error_m) / a.rms_lateral_error_m;
    assert!(
        lateral_change < 0.05,
        "lateral RMS within a few % of AMPC: {lateral_change:+.3}"
    );
    // Not asserted: AMPC+DYC below LTV MPC+DYC in yaw-rate error. On our plant the paper's
    // 72 km/h table point is slower than its 60 km/h one, and LTV MPC+DYC wins by ~5 %
    // (docs/paper-reproduction.md).
}

#[test]
fn a_closed_loop_run_is_deterministic() {
    let a = run("dlc_72kmh.toml", &[("ampc_dyc", "ampc.toml", true)]);
    let b = run("dlc_72kmh.toml", &[("ampc_dyc", "ampc.toml", true)]);
    assert_eq!(a["ampc_dyc"], b["ampc_dyc"]);
}

/// The table `ddev tune-ampc` built (configs/controllers/ampc.toml) is no worse
/// than the paper's own points (ampc_paper.toml) in lateral-error RMS on every Table 2-5
/// manoeuvre, with and without DYC — none of which the tuning drives (it runs fixed points
/// at constant speeds, ramps at 1.5 and 2 m/s² and ISO 3888-1; tab4 accelerates at up to
/// 2.3 m/s² from 5 km/h).
#[test]
fn the_tuned_table_tracks_no_worse_than_the_papers_points_on_tab2_to_tab5() {
    for scenario in [
        "dlc_18kmh.toml",
        "dlc_62kmh.toml",
        "dlc_5_65kmh.toml",
        "dlc_72kmh.toml",
    ] {
        for dyc in [false, true] {
            let r = run(
                scenario,
                &[
                    ("tuned", "ampc.toml", dyc),
                    ("paper", "ampc_paper.toml", dyc),
                ],
            );
            let (t, p) = (&r["tuned"], &r["paper"]);
            assert!(
                t.rms_lateral_error_m <= p.rms_lateral_error_m,
                "{scenario}, DYC {dyc}: tuned {} m, the paper's points {} m",
                t.rms_lateral_error_m,
                p.rms_lateral_error_m
            );
        }
    }
}

/// What lets `ddev tune-ampc` stop a hopeless grid point early: after every tick,
/// `SummaryBuilder::lower_bound` bounds the final summary's tracking RMS and failure count
/// from below, grows, and after the last tick is the final summary.
#[test]
fn the_summary_so_far_bounds_the_final_one_from_below() {
    let setup = support::setup("dlc_72kmh.toml", "ampc.toml", true);
    let whole = Simulation::new(setup.clone()).unwrap().run(|_| {});
    let mut sim = Simulation::new(setup).unwrap();
    let ticks = sim.ticks();
    let mut summary = SummaryBuilder::new(0.01);
    let fields = |s: &Summary| {
        [
            s.rms_lateral_error_m,
            s.rms_yaw_rate_degps,
            s.rms_yaw_rate_error_degps,
            s.rms_beta_deg,
            s.solver_failures as f64,
        ]
    };
    let mut before = [0.0; 5];
    for k in 0..ticks {
        summary.add(&sim.step());
        let now = fields(&summary.lower_bound(ticks));
        for i in 0..5 {
            assert!(now[i] >= before[i], "tick {k}, field {i}: fell");
            assert!(
                now[i] <= fields(&whole)[i],
                "tick {k}, field {i}: above the final"
            );
        }
        if k == ticks / 2 {
            assert!(
                now[0] < whole.rms_lateral_error_m,
                "half way: below the final"
            );
        }
        before = now;
    }
    assert_eq!(summary.lower_bound(ticks), summary.finish());
    assert_eq!(summary.finish(), whole);
}
