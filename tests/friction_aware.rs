//! The friction-aware AMPC and DYC: the friction filter finds the road's μ once the
//! lane change loads the tires, holds the assumed μ until then, and hands the controllers its
//! estimate only when confident; the speed × μ table and the DYC's B₁, B₂ follow the μ told.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

mod support;

use ddev_plant::Friction;
use ddev_sim::Mismatch;

/// The 62 km/h ISO 3888-1 course on a uniform road of `mu`, the controllers told 0.6 at the
/// start and (with `estimate`) the friction filter's μ once confident.
fn run(mpc: &str, mu: f64, estimate: bool) -> (ddev_sim::Summary, Vec<ddev_sim::SimRow>) {
    let mut setup = support::setup("iso3888_1_62kmh_mu06.toml", mpc, true);
    setup.scenario.friction = Friction::Uniform { mu };
    setup.mismatch = Mismatch {
        assumed_mu: Some(0.6),
        estimate_mu: estimate,
        ..Default::default()
    };
    support::run(setup)
}

#[test]
fn the_filter_finds_a_slipperier_and_a_grippier_road_and_hands_it_over_only_when_confident() {
    for road in [0.45, 0.8] {
        let (s, rows) = run("ampc.toml", road, true);
        let f = s.friction.expect("the filter ran");
        // on the ground-truth state the model is the plant's tire: the estimate ends on the road
        assert!(f.final_estimate_error.abs() < 0.02, "{road}: {f:?}");
        let from = f
            .confident_from_s
            .expect("the lane change excites the tires");
        // before: the assumed μ, told to the controllers as is; after: the estimate
        for r in &rows {
            let e = r.friction.unwrap();
            if r.plant.state.t_s < from {
                assert_eq!((e.confident, r.mu_used), (false, 0.6), "{road}: {e:?}");
            } else if e.confident {
                assert_eq!(r.mu_used, e.mu);
            }
        }
        // the straight entry lane does not excite the tires: nothing learnt there
        let entry = rows.iter().take_while(|r| r.plant.state.x_m < 5.0);
        assert!(entry.clone().count() > 10);
        assert!(entry.clone().all(|r| !r.friction.unwrap().updated));
        // the μ the controllers used is nearer the road's than the fixed 0.6
        assert!(
            s.rms_mu_error < 0.5 * (road - 0.6_f64).abs(),
            "{road}: {s:?}"
        );
    }
}

#[test]
fn without_the_filter_the_controllers_use_the_assumed_mu_throughout() {
    let (s, rows) = run("ampc.toml", 0.45, false);
    assert!(s.friction.is_none());
    assert!(
        rows.iter()
            .all(|r| r.mu_used == 0.6 && r.friction.is_none())
    );
    assert!((s.rms_mu_error - 0.15).abs() < 1e-9, "{}", s.rms_mu_error);
}

#[test]
fn the_estimated_mu_reaches_the_tables_and_the_dyc_boundary() {
    // the speed × μ table: its parameters at the μ the AMPC was told, tick by tick
    let table = support::setup("iso3888_1_62kmh_mu06.toml", "ampc_mu.toml", true).mpc;
    let (_, rows) = run("ampc_mu.toml", 0.45, true);
    let late = rows.last().unwrap();
    assert!((late.mu_used - 0.45).abs() < 0.02);
    for r in rows.iter().step_by(25) {
        let want = table.schedule.params(r.plant.state.vx_mps, r.mu_used);
        assert_eq!(r.ampc.params, want, "t = {}", r.plant.state.t_s);
    }
    // on 0.45 the 0.3 and 0.6 tables differ: what the AMPC ran is neither alone
    let v = late.plant.state.vx_mps;
    assert_ne!(late.ampc.params, table.schedule.params(v, 0.6));
    // the DYC's eq. 19 index on the μ it was told: B₁, B₂ scaled by β_lim(0.6)/β_lim(μ)
    let setup = support::setup("iso3888_1_62kmh_mu06.toml", "ampc.toml", true);
    let p = &setup.params;
    let rear = ddev_vehicle::params::LoadTransfer::new(p).static_loads_n()[2];
    let mut i = ddev_dyc::Intervention::new(setup.dyc.intervention)
        .following_mu(rear, p.tire.cornering_stiffness_rear_n_per_rad);
    let mut scaled = 0;
    for r in &rows {
        let s = &r.plant.state;
        i.set_road(r.mu_used);
        let want = i.phase_plane(s.beta_rad, s.beta_rate_radps);
        assert!(
            (r.dyc.phase_plane - want).abs() <= 1e-12 * want.max(1.0),
            "t = {}",
            s.t_s
        );
        scaled += usize::from(i.boundary_scale(r.mu_used) > 1.2);
    }
    assert!(
        scaled > rows.len() / 2,
        "the 0.45 road's boundary for most of the run"
    );
}
