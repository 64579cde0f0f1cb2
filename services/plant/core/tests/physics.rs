//! Physics checks of the two-track plant against the linear single-track model and first
//! principles: what the plant must satisfy before any controller is tuned on it.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use std::f64::consts::PI;

use ddev_plant::{Commands, Friction, Plant, PlantOutputs};
use ddev_vehicle::State;
use ddev_vehicle::two_dof::TwoDof;
use ddev_vehicle::{GRAVITY_MPS2, VehicleParams};

fn params() -> VehicleParams {
    VehicleParams::paper().unwrap()
}

fn plant(mu: f64, vx: f64) -> Plant {
    let init = State {
        vx_mps: vx,
        ..Default::default()
    };
    Plant::new(&params(), Friction::Uniform { mu }, &init, 0.001)
}

/// Per-wheel drive torque that balances drag and rolling resistance at `vx`.
fn cruise_torque(p: &Plant, vx: f64) -> f64 {
    p.model().resistance_n(vx) * params().tire.wheel_radius_m / 4.0
}

/// Run for `t_end` with the steering a function of time, recording every ms.
fn run(p: &mut Plant, t_end: f64, torque: f64, steer: impl Fn(f64) -> f64) -> Vec<PlantOutputs> {
    let mut out = Vec::new();
    while p.time_s() < t_end - 1e-9 {
        let u = Commands {
            torque_nm: [torque; 4],
            delta_rad: steer(p.time_s()),
        };
        out.push(p.outputs(&u));
        p.advance(&u, 1);
    }
    out
}

#[test]
fn steady_yaw_rate_matches_the_linear_single_track_model() {
    let vx0 = 20.0;
    let mut p = plant(0.9, vx0);
    let t = cruise_torque(&p, vx0);
    let log = run(&mut p, 6.0, t, |t| if t >= 0.5 { 0.01 } else { 0.0 });
    let last = log.last().unwrap();
    let (v, delta) = (last.state.vx_mps, last.state.delta_rad);
    assert!((delta - 0.01).abs() < 1e-6, "actuator settled: {delta}");
    let pr = params();
    let k = pr.stability_factor();
    let want = v * delta / (pr.wheelbase_m() * (1.0 + k * v * v));
    let err = (last.state.yaw_rate_radps - want) / want;
    println!(
        "r = {:.5} rad/s, linear {:.5}, error {:.3} %",
        last.state.yaw_rate_radps,
        want,
        100.0 * err
    );
    assert!(
        err.abs() < 0.02,
        "steady yaw rate within 2 %: {:.3} %",
        100.0 * err
    );
    // the golden r/δ at 20 m/s
    assert!((want / delta - 7.201).abs() < 0.05 * 7.2);
}

/// Fourier coefficient of `x` at `omega` over whole periods: amplitude and phase.
fn harmonic(ts: &[f64], xs: &[f64], omega: f64) -> (f64, f64) {
    let (mut s, mut c) = (0.0, 0.0);
    for (t, x) in ts.iter().zip(xs) {
        s += x * (omega * t).sin();
        c += x * (omega * t).cos();
    }
    let n = ts.len() as f64;
    let (a, b) = (2.0 * s / n, 2.0 * c / n);
    (a.hypot(b), b.atan2(a))
}

#[test]
fn sine_steer_gain_and_phase_match_the_linear_model() {
    for freq in [0.5, 1.0] {
        let vx0 = 20.0;
        let mut p = plant(0.9, vx0);
        let t = cruise_torque(&p, vx0);
        let omega = 2.0 * PI * freq;
        let settle = 4.0;
        let periods = 4.0;
        let log = run(&mut p, settle + periods / freq, t, |t| {
            0.01 * (omega * t).sin()
        });
        let tail: Vec<&PlantOutputs> = log
            .iter()
            .filter(|o| o.state.t_s >= settle - 1e-9)
            .collect();
        let ts: Vec<f64> = tail.iter().map(|o| o.state.t_s).collect();
        let r: Vec<f64> = tail.iter().map(|o| o.state.yaw_rate_radps).collect();
        let d: Vec<f64> = tail.iter().map(|o| o.state.delta_rad).collect();
        let (ar, pr) = harmonic(&ts, &r, omega);
        let (ad, pd) = harmonic(&ts, &d, omega);
        let gain = ar / ad;
        let phase = (pr - pd).to_degrees();
        let v_mean = tail.iter().map(|o| o.state.vx_mps).sum::<f64>() / tail.len() as f64;
        let h = TwoDof::linear(&params(), v_mean).steer_frequency_response(omega)[1];
        let (g_lin, p_lin) = (h.norm(), h.arg().to_degrees());
        println!("{freq} Hz: gain {gain:.4} vs {g_lin:.4}, phase {phase:.2} vs {p_lin:.2} deg");
        assert!(
            ((gain - g_lin) / g_lin).abs() < 0.05,
            "{freq} Hz gain within 5 %"
        );
        assert!((phase - p_lin).abs() < 5.0, "{freq} Hz phase within 5 deg");
    }
}

#[test]
fn large_step_steer_on_low_friction_saturates_near_mu_g() {
    let mu = 0.6;
    let mut p = plant(mu, 20.0);
    let t = cruise_torque(&p, 20.0);
    let log = run(&mut p, 4.0, t, |t| if t >= 0.2 { 0.12 } else { 0.0 });
    let peak = log
        .iter()
        .map(|o| o.state.ay_mps2.abs())
        .fold(0.0, f64::max);
    let ratio = peak / (mu * GRAVITY_MPS2);
    println!("peak |ay| = {peak:.3} m/s^2 = {ratio:.3} mu g");
    assert!(
        ratio > 0.9 && ratio < 1.01,
        "peak lateral acceleration {ratio:.3} mu g"
    );
}

#[test]
fn equal_torques_on_all_wheels_give_no_yaw() {
    let mut p = plant(0.9, 10.0);
    let log = run(&mut p, 5.0, 200.0, |_| 0.0);
    let last = log.last().unwrap();
    assert!(
        last.state.vx_mps > 12.0,
        "the car accelerated: {}",
        last.state.vx_mps
    );
    for o in &log {
        assert!(
            o.state.yaw_rate_radps.abs() < 1e-12
                && o.state.y_m.abs() < 1e-12
                && o.state.vy_mps.abs() < 1e-12
        );
    }
}

#[test]
fn coast_down_is_drag_and_rolling_resistance_only() {
    let v0 = 30.0;
    let mut p = plant(0.9, v0);
    let m_eq = p.model().equivalent_mass_kg();
    let log = run(&mut p, 20.0, 0.0, |_| 0.0);
    // independent reference: m_eq dv/dt = -(drag(v) + rolling), fine explicit Euler
    let plant_ref = plant(0.9, v0);
    let (mut v, dt) = (v0, 1e-4);
    let mut t = 0.0;
    let mut checked = 0;
    for o in log.iter().step_by(2000) {
        while t < o.state.t_s - 1e-12 {
            v -= plant_ref.model().resistance_n(v) / m_eq * dt;
            t += dt;
        }
        let err = (o.state.vx_mps - v).abs() / v;
        assert!(
            err < 0.002,
            "t = {:.1}: {} vs {v}",
            o.state.t_s,
            o.state.vx_mps
        );
        checked += 1;
    }
    assert!(checked >= 10);
    let last = log.last().unwrap();
    assert!(
        last.state.vx_mps < 26.0,
        "it slowed down: {}",
        last.state.vx_mps
    );
}

#[test]
fn load_transfer_shifts_load_outward_and_rearward() {
    let mut p = plant(0.9, 20.0);
    let t = cruise_torque(&p, 20.0);
    let log = run(&mut p, 3.0, t, |t| if t > 0.1 { 0.03 } else { 0.0 });
    let o = log.last().unwrap();
    assert!(o.state.ay_mps2 > 3.0);
    // left turn: the right wheels carry more
    assert!(
        o.state.wheel_load_n[1] > o.state.wheel_load_n[0]
            && o.state.wheel_load_n[3] > o.state.wheel_load_n[2]
    );
    let total: f64 = o.state.wheel_load_n.iter().sum();
    assert!((total - params().chassis.mass_kg * GRAVITY_MPS2).abs() < 1e-6);
    let mut q = plant(0.9, 5.0);
    let log = run(&mut q, 1.0, 400.0, |_| 0.0);
    let o = log.last().unwrap();
    let s = q.model().static_wheel_loads_n();
    assert!(
        o.state.ax_mps2 > 0.5 && o.state.wheel_load_n[2] > s[2] && o.state.wheel_load_n[0] < s[0]
    );
}

#[test]
fn actuators_respect_their_limits() {
    let mut p = plant(0.9, 10.0);
    let pr = params();
    let log = run(&mut p, 2.0, 5000.0, |_| 1.0);
    let last = log.last().unwrap();
    assert!((last.state.delta_rad - pr.steering.max_angle_rad).abs() < 1e-6);
    assert!(
        last.wheels
            .motor_torque_nm
            .iter()
            .all(|t| (t - pr.motor.peak_torque_nm).abs() < 1e-6)
    );
    for w in log.windows(2) {
        let rate = (w[1].state.delta_rad - w[0].state.delta_rad) / 0.001;
        assert!(rate <= pr.steering.max_rate_radps + 1e-9);
    }
}
