//! LTV MPC / AMPC: prediction matrices, behaviour, constraints, solver reuse, bad input.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_ampc::qp::MpcQp;
use ddev_ampc::{Ampc, AmpcTable, Fallback, Frame, MpcConfig, QpSolver, Schedule};
use ddev_vehicle::config::Load;
use ddev_vehicle::config::parse_toml;
use ddev_vehicle::{Path, PathSpec, SolverStatus, State, VehicleParams};
use nalgebra::SVector;

fn config_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../configs/controllers")
}

/// A config of configs/controllers without its wall-clock limit on the solver, as `ddev sim`
/// runs it: a core's test is deterministic (with the limit, a loaded machine made clarabel
/// stop at MaxTime in CI).
fn cfg(name: &str) -> MpcConfig {
    let mut c = MpcConfig::load(&config_dir().join(name)).unwrap();
    c.time_limit_fraction = 0.0;
    c
}

fn straight() -> Path {
    Path::from_spec(&PathSpec::Straight {
        y_m: 0.0,
        length_m: 300.0,
    })
}

fn state(y: f64, vx: f64) -> State {
    State {
        x_m: 20.0,
        y_m: y,
        yaw_rad: 0.0,
        vx_mps: vx,
        vy_mps: 0.0,
        yaw_rate_radps: 0.0,
        mu: 0.8,
        ..State::default()
    }
}

fn ampc(c: MpcConfig, path: Path) -> Ampc {
    Ampc::new(&VehicleParams::paper().unwrap(), c, path, 0.01).unwrap()
}

#[test]
fn prediction_matrices_equal_the_hand_expansion_of_eq_14() {
    let mut c = cfg("ampc.toml");
    c.nc = 2;
    c.stability_points = 2;
    c.schedule = Schedule::Fixed {
        np: 3,
        q_y: 10.0,
        r_delta: 100.0,
    };
    let mut m = ampc(c, straight());
    let inp = State {
        x_m: 20.0,
        y_m: -0.4,
        yaw_rad: 0.05,
        vx_mps: 15.0,
        vy_mps: 0.2,
        yaw_rate_radps: 0.03,
        mu: 0.8,
        ..State::default()
    };
    m.step(&inp);
    let ws = m.workspace().clone();
    let (a, b) = (ws.a_aug, ws.b_aug);
    let (_, _, c_aug) = ddev_vehicle::single_track::augment(&ws.a_d, &ws.b_d);
    let mut d = SVector::<f64, 8>::zeros();
    d.fixed_rows_mut::<7>(0).copy_from(&ws.d);
    let mut x0 = SVector::<f64, 8>::zeros();
    x0.fixed_rows_mut::<7>(0).copy_from(&ws.state);
    // u(k−1) is the command before this step: 0
    // Θ = [[CB, 0], [CAB, CB], [CA²B, CAB]]
    let blocks = [
        [c_aug * b, SVector::<f64, 2>::zeros()],
        [c_aug * a * b, c_aug * b],
        [c_aug * a * a * b, c_aug * a * b],
    ];
    // free response: C(Aⁱ x̃₀ + Σ_{l<i} Aˡ d̃)
    let free = [
        c_aug * (a * x0 + d),
        c_aug * (a * a * x0 + a * d + d),
        c_aug * (a * a * a * x0 + a * a * d + a * d + d),
    ];
    for i in 0..3 {
        for k in 0..2 {
            for j in 0..2 {
                let got = ws.theta[(2 * i + k) * 2 + j];
                let want = blocks[i][j][k];
                assert!(
                    (got - want).abs() <= 1e-12 * want.abs().max(1e-9),
                    "Θ[{i},{k},{j}] {got} vs {want}"
                );
            }
            let (got, want) = (ws.eta_free[2 * i + k], free[i][k]);
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1e-9),
                "free[{i},{k}]"
            );
        }
    }
}

#[test]
fn on_a_straight_path_with_no_error_the_command_is_zero() {
    for name in ["ampc.toml", "ltv_mpc_40kmh.toml", "ltv_mpc_60kmh.toml"] {
        let mut m = ampc(cfg(name), straight());
        for vx in [5.0, 17.2, 20.0] {
            let out = m.step(&state(0.0, vx));
            assert!(out.status.is_usable(), "{name}: {:?}", out.status);
            assert!(
                out.delta_rad.abs() < 1e-6,
                "{name} at {vx}: {}",
                out.delta_rad
            );
        }
    }
}

#[test]
fn a_lateral_offset_steers_toward_the_path_and_the_predicted_error_shrinks() {
    let mut m = ampc(cfg("ampc.toml"), straight());
    // vehicle 1 m right of the path (Y = −1): steer left (δ > 0)
    let out = m.step(&state(-1.0, 10.0));
    assert!(out.status.is_usable());
    assert!(out.delta_rad > 1e-4, "{}", out.delta_rad);
    assert!((out.lateral_error_m + 1.0).abs() < 1e-9);
    let pred: Vec<[f64; 2]> = m.predicted_outputs().collect();
    let last = pred.last().unwrap()[1];
    assert!(
        last.abs() < 1.0 && last > -1.0,
        "predicted Y at the horizon end: {last}"
    );
    let mut m = ampc(cfg("ampc.toml"), straight());
    assert!(
        m.step(&state(1.0, 10.0)).delta_rad < -1e-4,
        "and right when left of it"
    );
}

#[test]
fn every_solution_respects_the_increment_and_angle_bounds() {
    let c = cfg("ampc.toml");
    let (du_max, u_max) = (c.delta_increment_max_rad, c.delta_max_rad);
    // the first move is applied over one control period (10 ms) of the sample T
    let frac = 0.01 / c.sample_time_s;
    let path = Path::from_spec(&PathSpec::DoubleLaneChange { length_m: 250.0 });
    let mut m = ampc(c, path);
    let mut seed = 1u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut last = 0.0;
    for k in 0..200 {
        let inp = State {
            x_m: 100.0 * rnd(),
            y_m: 6.0 * rnd() - 2.0,
            yaw_rad: 0.6 * rnd() - 0.3,
            vx_mps: 3.0 + 20.0 * rnd(),
            vy_mps: 1.0 * rnd() - 0.5,
            yaw_rate_radps: 0.6 * rnd() - 0.3,
            mu: 0.6,
            ..State::default()
        };
        let out = m.step(&inp);
        assert!(out.delta_rad.abs() <= u_max + 1e-12);
        assert!(
            (out.delta_rad - last).abs() <= du_max * frac + 1e-9,
            "tick {k}: rate"
        );
        if out.fallback == Fallback::None {
            for du in &m.workspace().delta_u {
                assert!(du.abs() <= du_max * (1.0 + 1e-6), "tick {k}: |Δu| = {du}");
            }
            assert!(out.slack >= 0.0);
        }
        last = out.delta_rad;
    }
}

#[test]
fn update_and_resolve_equals_a_fresh_solver() {
    let path = Path::from_spec(&PathSpec::DoubleLaneChange { length_m: 250.0 });
    // clarabel's own test pattern uses its default tolerance; so do we here
    let mut c = cfg("ampc.toml");
    c.solver_tolerance = 1e-9;
    c.qp_solver = QpSolver::Clarabel;
    let mut m = ampc(c, path);
    let shape = m.shape();
    // states a closed loop visits: near the path, small errors (interior solutions)
    for (k, (x, dy, vx)) in [
        (0.0, 0.05, 5.0),
        (30.0, -0.1, 12.0),
        (45.0, 0.15, 17.2),
        (60.0, -0.2, 20.0),
    ]
    .into_iter()
    .enumerate()
    {
        let p = m.path().at(x);
        let out = m.step(&State {
            x_m: p.x,
            y_m: p.y + dy,
            yaw_rad: p.heading + 0.01,
            vx_mps: vx,
            vy_mps: 0.0,
            yaw_rate_radps: p.curvature * vx,
            mu: 0.6,
            ..State::default()
        });
        assert_eq!(out.status, SolverStatus::Solved, "step {k}");
        let ws = m.workspace();
        let mut fresh = MpcQp::new(shape, &ws.qp).unwrap();
        let res = fresh.solve(&ws.qp);
        assert!(res.status == clarabel::solver::SolverStatus::Solved);
        let updated: Vec<f64> = ws.delta_u.clone();
        let dist: f64 = updated
            .iter()
            .zip(fresh.solution())
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(dist <= 1e-7, "step {k}: |x_update − x_fresh| = {dist}");
    }
}

#[test]
fn the_table_returns_the_papers_points_and_clamps_outside() {
    let c = cfg("ampc_paper.toml");
    let Schedule::Adaptive { points, .. } = &c.schedule else {
        panic!("adaptive")
    };
    let table = AmpcTable {
        points: points.clone(),
    };
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/paper_results.toml"
    ))
    .unwrap();
    let paper: toml::Table = toml::from_str(&text).unwrap();
    let pts = paper["ampc"]["points"].as_array().unwrap();
    assert_eq!(pts.len(), 6);
    for p in pts {
        let p: Vec<f64> = p
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_float().or(v.as_integer().map(|i| i as f64)).unwrap())
            .collect();
        let got = table.lookup(p[0] / 3.6);
        assert_eq!(got.np as f64, p[1], "Np at {} km/h", p[0]);
        assert!(
            (got.q_y - p[2]).abs() < 1e-9 && (got.r_delta - p[3]).abs() < 1e-9,
            "at {} km/h",
            p[0]
        );
    }
    assert_eq!(
        table.lookup(0.0),
        table.lookup(5.0 / 3.6),
        "held below 5 km/h"
    );
    assert_eq!(
        table.lookup(200.0 / 3.6),
        table.lookup(72.0 / 3.6),
        "held above the last point"
    );
    let mid = table.lookup(50.0 / 3.6);
    assert_eq!(mid.np, 34);
    assert!((mid.q_y - 302.0).abs() < 1e-9 && (mid.r_delta - 2050.0).abs() < 1e-9);
    assert!(table.lookup(300.0).np <= 75 && table.lookup(300.0).q_y >= 2.0);
}

#[test]
fn fixed_baselines_equal_the_table_and_share_the_common_settings() {
    let a = cfg("ampc_paper.toml");
    for (name, kmh) in [
        ("ltv_mpc_40kmh.toml", 40.0),
        ("ltv_mpc_35kmh.toml", 35.0),
        ("ltv_mpc_60kmh.toml", 60.0),
    ] {
        let f = cfg(name);
        assert_eq!(
            f.schedule.params(0.0, 0.6),
            a.schedule.params(kmh / 3.6, 0.6),
            "{name}"
        );
        let common = |c: &MpcConfig| {
            (
                c.sample_time_s,
                c.nc,
                c.q_theta,
                c.rho,
                c.delta_max_rad,
                c.delta_increment_max_rad,
                c.beta_max_rad,
                c.stability_points,
            )
        };
        assert_eq!(common(&f), common(&a), "{name}: common settings agree");
    }
    let tuned = cfg("ampc.toml");
    let common = |c: &MpcConfig| {
        (
            c.sample_time_s,
            c.nc,
            c.q_theta,
            c.rho,
            c.delta_max_rad,
            c.delta_increment_max_rad,
            c.beta_max_rad,
            c.stability_points,
        )
    };
    assert_eq!(
        common(&tuned),
        common(&a),
        "the tuned table shares them too"
    );
}

#[test]
fn bad_input_gives_a_status_and_never_a_nan_command() {
    let mut m = ampc(cfg("ampc.toml"), straight());
    let first = m.step(&state(-0.5, 10.0)).delta_rad;
    for bad in [
        State {
            y_m: f64::NAN,
            ..state(0.0, 10.0)
        },
        State {
            yaw_rate_radps: f64::INFINITY,
            ..state(0.0, 10.0)
        },
        State {
            mu: 0.0,
            ..state(0.0, 10.0)
        },
    ] {
        let out = m.step(&bad);
        assert_eq!(out.status, SolverStatus::InvalidInput);
        assert_eq!(out.fallback, Fallback::Hold);
        assert_eq!(out.delta_rad, first, "held");
    }
    for vx in [0.5, 0.1, -3.0] {
        let out = m.step(&state(0.0, vx));
        assert_eq!(out.status, SolverStatus::LowSpeed);
        assert!(out.delta_rad.is_finite());
    }
    // near the end of a short path the horizon runs past it: flagged, command finite
    let short = Path::from_spec(&PathSpec::Straight {
        y_m: 0.0,
        length_m: 30.0,
    });
    let mut m = ampc(cfg("ampc.toml"), short);
    let out = m.step(&State {
        x_m: 25.0,
        ..state(0.3, 20.0)
    });
    assert!(out.path_end && out.delta_rad.is_finite() && out.status.is_usable());
    // a path too short for any controller is refused at build time
    let tiny = Path::from_spec(&PathSpec::Points {
        points: vec![[0.0, 0.0], [5.0, 0.0]],
    });
    assert!(
        Ampc::new(
            &VehicleParams::paper().unwrap(),
            cfg("ampc.toml"),
            tiny,
            0.01
        )
        .is_err()
    );
}

#[test]
fn a_table_whose_speeds_do_not_increase_is_a_config_error() {
    let text = std::fs::read_to_string(config_dir().join("ampc_paper.toml")).unwrap();
    let bad = text.replace("[40.0, 23, 600.0, 1600.0]", "[30.0, 23, 600.0, 1600.0]");
    let e = parse_toml::<MpcConfig>(&bad, std::path::Path::new("ampc.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("schedule.points[3]") && e.contains("strictly increasing"),
        "{e}"
    );
    let bad = text.replace("[72.0, 63, 3.8, 3700.0]", "[72.0, 80, 3.8, 3700.0]");
    let e = parse_toml::<MpcConfig>(&bad, std::path::Path::new("ampc.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("Np allowed"), "{e}");
    let bad = text.replace("[72.0, 63, 3.8, 3700.0]", "[72.0, 63, 1.0, 3700.0]");
    assert!(
        parse_toml::<MpcConfig>(&bad, std::path::Path::new("ampc.toml")).is_err(),
        "Qy < 2"
    );
}

/// The speed × μ table of the friction-aware AMPC: each road's rows at its μ, interpolated between two roads,
/// held beyond the lowest and highest; refused with a repeated μ, a bad row or too many roads.
#[test]
fn the_speed_by_mu_table_interpolates_between_roads_and_holds_beyond_them() {
    let text = std::fs::read_to_string(config_dir().join("ampc.toml")).unwrap();
    let with_roads =
        format!("{text}\n[[schedule.roads]]\nmu = 0.3\npoints = [[5.0, 40, 2.0, 3000.0]]\n");
    let c = parse_toml::<MpcConfig>(&with_roads, std::path::Path::new("ampc.toml")).unwrap();
    let own = cfg("ampc.toml");
    let v = 62.0 / 3.6;
    // the file's own table (μ 0.6 by default) at 0.6 and above, the road's at 0.3 and below
    assert_eq!(c.schedule.params(v, 0.6), own.schedule.params(v, 0.6));
    assert_eq!(c.schedule.params(v, 0.9), own.schedule.params(v, 0.6));
    let low = c.schedule.params(v, 0.3);
    assert_eq!((low.np, low.q_y, low.r_delta), (40, 2.0, 3000.0));
    assert_eq!(c.schedule.params(v, 0.1), low);
    // half way: the mean of the two, N_p rounded
    let (a, m) = (own.schedule.params(v, 0.6), c.schedule.params(v, 0.45));
    assert_eq!(m.np, ((a.np + 40) as f64 / 2.0).round() as usize);
    assert!((m.q_y - (a.q_y + 2.0) / 2.0).abs() < 1e-9);
    assert!((m.r_delta - (a.r_delta + 3000.0) / 2.0).abs() < 1e-9);
    assert_eq!(c.schedule.np_max(), 40.max(own.schedule.np_max()));
    // a μ that is not a number: the file's own road
    assert_eq!(c.schedule.params(v, f64::NAN), a);
    let err = |t: &str| {
        parse_toml::<MpcConfig>(t, std::path::Path::new("ampc.toml"))
            .unwrap_err()
            .to_string()
    };
    let twice = with_roads.replace("mu = 0.3", "mu = 0.6");
    assert!(
        err(&twice).contains("schedule.roads[0].mu"),
        "{}",
        err(&twice)
    );
    let bad_row = with_roads.replace("[[5.0, 40, 2.0, 3000.0]]", "[[5.0, 40, 1.0, 3000.0]]");
    assert!(
        err(&bad_row).contains("schedule.roads[0]"),
        "{}",
        err(&bad_row)
    );
    let short = with_roads.replace("[[5.0, 40, 2.0, 3000.0]]", "[[5.0, 5, 2.0, 3000.0]]");
    assert!(err(&short).contains("Np < nc"), "{}", err(&short));
    let many: String = (0..17)
        .map(|i| {
            format!(
                "\n[[schedule.roads]]\nmu = {}\npoints = [[5.0, 40, 2.0, 3000.0]]\n",
                0.1 + 0.01 * f64::from(i)
            )
        })
        .collect();
    assert!(err(&format!("{text}{many}")).contains("at most 16"));
}

fn dlc_points() -> Vec<[f64; 2]> {
    (0..=400)
        .map(|i| {
            let x = f64::from(i) * 0.5;
            [x, ddev_vehicle::path::double_lane_change(x).0]
        })
        .collect()
}

#[test]
fn the_path_frame_makes_the_command_independent_of_where_the_map_is() {
    // the same double lane change, moved by a rigid transform: the same command
    let (ang, tx, ty) = (0.7_f64, 120.0, -35.0);
    let (s, c) = ang.sin_cos();
    let moved: Vec<[f64; 2]> = dlc_points()
        .iter()
        .map(|p| [c * p[0] - s * p[1] + tx, s * p[0] + c * p[1] + ty])
        .collect();
    let mut a = ampc(cfg("ampc.toml"), Path::from_points(&dlc_points()));
    let mut b = ampc(cfg("ampc.toml"), Path::from_points(&moved));
    for (x, y, yaw) in [(20.0, 0.2, 0.02), (40.0, 1.9, 0.15), (55.0, 3.2, 0.0)] {
        let inp = State {
            x_m: x,
            y_m: y,
            yaw_rad: yaw,
            vx_mps: 17.2,
            vy_mps: 0.1,
            yaw_rate_radps: 0.05,
            mu: 0.6,
            ..State::default()
        };
        let moved_inp = State {
            x_m: c * x - s * y + tx,
            y_m: s * x + c * y + ty,
            yaw_rad: yaw + ang,
            ..inp
        };
        let (da, db) = (a.step(&inp).delta_rad, b.step(&moved_inp).delta_rad);
        assert!((da - db).abs() < 1e-6, "at X = {x}: {da} vs {db}");
    }
}

#[test]
fn on_the_double_lane_change_the_path_frame_equals_the_global_y_form_where_the_path_is_level() {
    // where the tangent is level (heading 0) the path frame is a shift of the map frame
    let mut g = cfg("ampc.toml");
    g.frame = Frame::Global;
    let path = Path::from_spec(&PathSpec::DoubleLaneChange { length_m: 250.0 });
    let mut a = ampc(cfg("ampc.toml"), path.clone());
    let mut b = ampc(g, path);
    for x in [0.0, 5.0, 120.0] {
        let y = ddev_vehicle::path::double_lane_change(x).0;
        let inp = State {
            x_m: x,
            y_m: y - 0.3,
            yaw_rad: 0.0,
            vx_mps: 17.2,
            vy_mps: 0.0,
            yaw_rate_radps: 0.0,
            mu: 0.6,
            ..State::default()
        };
        let (da, db) = (a.step(&inp).delta_rad, b.step(&inp).delta_rad);
        assert!(
            (da - db).abs() < 2e-4 * da.abs().max(1e-3),
            "at X = {x}: {da} vs {db}"
        );
    }
}

#[test]
fn the_active_set_solver_matches_clarabel() {
    use ddev_ampc::DenseQpData;
    use ddev_ampc::active_set::ActiveSet;
    let mut c = cfg("ampc.toml");
    c.solver_tolerance = 1e-10;
    let path = Path::from_spec(&PathSpec::DoubleLaneChange { length_m: 250.0 });
    let mut m = ampc(c, path);
    let shape = m.shape();
    let (n, rows) = (shape.nc + 1, MpcQp::n_rows(&shape));
    let mut solver = ActiveSet::new(n, rows);
    let mut dense = DenseQpData::new(&shape);
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut compared = 0;
    let mut giveups = 0;
    for _ in 0..150 {
        let x = 120.0 * rnd();
        let p = m.path().at(x);
        let vx = 2.0 + 20.0 * rnd();
        let inp = State {
            x_m: p.x,
            y_m: p.y + 1.0 * rnd() - 0.5,
            yaw_rad: p.heading + 0.2 * rnd() - 0.1,
            vx_mps: vx,
            vy_mps: 0.6 * rnd() - 0.3,
            yaw_rate_radps: p.curvature * vx + 0.2 * rnd() - 0.1,
            mu: 0.6,
            ..State::default()
        };
        let Some(data) = m.prepare_qp(&inp) else {
            continue;
        };
        let data = data.clone();
        let mut fresh = MpcQp::new(shape, &data).unwrap();
        let res = fresh.solve(&data);
        if res.status != clarabel::solver::SolverStatus::Solved {
            continue; // the reference could not solve it to 1e-10: nothing to compare with
        }
        dense.update(&shape, &data);
        let (h, g) = (&dense.h, &dense.g);
        let mut z = vec![0.0; n];
        z[n - 1] = data
            .stab_free
            .iter()
            .map(|f| f.abs() - 1.0)
            .fold(0.0, f64::max)
            + 1e-9;
        if solver.solve(&dense.qp(), &mut z).is_err() {
            giveups += 1; // at run time clarabel takes over; counted below
            continue;
        }
        let obj = |z: &[f64]| -> f64 {
            let mut v = 0.0;
            for i in 0..n {
                v += g[i] * z[i];
                for j in 0..n {
                    v += 0.5 * z[i] * h[i * n + j] * z[j];
                }
            }
            v
        };
        let (za, zc) = (&z, fresh.solution());
        // the same optimum: objectives agree (the active set is never worse)
        let (oa, oc) = (obj(za), obj(zc));
        assert!(
            oa <= oc + 1e-9 * oc.abs().max(1e-6),
            "active set not worse: {oa} vs {oc}"
        );
        assert!(
            (oa - oc).abs() <= 1e-6 * oc.abs() + 1e-10,
            "objectives agree: {oa} vs {oc}"
        );
        // and the active set's point is the minimiser: for a convex QP whose minimiser is z*,
        // ½ (z − z*)ᵀ H (z − z*) ≤ f(z) − f(z*) for every feasible z (first-order optimality),
        // so clarabel's point may differ from it only along directions H barely weighs (on
        // ill-conditioned low-speed steps even the first move, up to its rate bound)
        let d: Vec<f64> = zc.iter().zip(za.iter()).map(|(c, a)| c - a).collect();
        let mut dhd = 0.0;
        for i in 0..n {
            for j in 0..n {
                dhd += d[i] * h[i * n + j] * d[j];
            }
        }
        assert!(
            0.5 * dhd <= (oc - oa) + 1e-9 * oc.abs().max(1e-6),
            "½ dᵀHd = {} above the objective gap {} (moves {} vs {})",
            0.5 * dhd,
            oc - oa,
            za[0],
            zc[0]
        );
        compared += 1;
    }
    assert!(compared > 100, "{compared} compared");
    assert!(
        giveups * 20 <= compared,
        "the active set gave up on {giveups} of {compared}"
    );
}

#[test]
fn a_failed_solve_reports_its_status_and_falls_back() {
    // clarabel capped at 5 iterations cannot finish: every step reports MaxIterations and,
    // with no good plan yet, holds δ
    let mut c = cfg("ampc.toml");
    c.qp_solver = QpSolver::Clarabel;
    c.max_iter = 5;
    let mut m = ampc(c, straight());
    for _ in 0..3 {
        let out = m.step(&state(-1.0, 15.0));
        assert_eq!(out.status, SolverStatus::MaxIterations);
        assert_eq!(out.fallback, Fallback::Hold);
        assert_eq!(out.delta_rad, 0.0);
    }
    // rejected input never reaches the solver: status InvalidInput, δ held
    let mut good = cfg("ampc.toml");
    good.qp_solver = QpSolver::Clarabel;
    let mut m = ampc(good, straight());
    let first = m.step(&state(-1.0, 15.0));
    assert_eq!(first.fallback, Fallback::None);
    let bad = m.step(&State {
        mu: f64::NAN,
        ..state(-1.0, 15.0)
    });
    assert_eq!(
        (bad.status, bad.fallback),
        (SolverStatus::InvalidInput, Fallback::Hold)
    );
}
