//! `ddev explain ampc`: one AMPC step laid open — the state, the linearisation, the QP as
//! handed to clarabel, its solution, the predicted outputs and the reference.

use std::path::PathBuf;

use anyhow::Context;
use ddev_ampc::MpcQp;
use ddev_sim::{SimRow, Simulation};
use serde::Serialize;

#[derive(Clone)]
pub struct ExplainOptions {
    /// Which controller to explain (only `ampc` is explainable: the MPC layer).
    pub what: String,
    /// Scenario of the closed-loop run that leads to the explained state (default: the
    /// embedded 72 km/h double lane change).
    pub scenario: Option<PathBuf>,
    pub variant: ddev_variant::Variant,
    /// When: a time in s (`2.5`), or an arc length along the path (`s=45`).
    pub at: String,
    /// Write the whole problem as JSON (fields documented in docs/explain-json.md).
    pub json: Option<PathBuf>,
}

/// `--at`: a time or an arc length.
#[derive(Debug, Clone, Copy, PartialEq)]
enum At {
    Time(f64),
    ArcLength(f64),
}

fn parse_at(text: &str) -> anyhow::Result<At> {
    let (kind, v) = match text.strip_prefix("s=") {
        Some(v) => ("s", v),
        None => ("t", text.strip_prefix("t=").unwrap_or(text)),
    };
    let v: f64 = v
        .trim()
        .parse()
        .with_context(|| format!("--at {text}: expected seconds (2.5) or s=METRES"))?;
    anyhow::ensure!(
        v.is_finite() && v >= 0.0,
        "--at {text}: must be finite and >= 0"
    );
    Ok(if kind == "s" {
        At::ArcLength(v)
    } else {
        At::Time(v)
    })
}

/// Dense row-major matrix for the JSON.
fn dense(rows: usize, cols: usize, at: impl Fn(usize, usize) -> f64) -> Vec<Vec<f64>> {
    (0..rows)
        .map(|i| (0..cols).map(|j| at(i, j)).collect())
        .collect()
}

#[derive(Serialize)]
struct Explained {
    scenario: String,
    controller: String,
    tick: u64,
    t_s: f64,
    /// Plant state at the tick (map frame).
    state: State,
    frame: Frame,
    params: Params,
    linearisation: Linearisation,
    qp: Qp,
    solution: Solution,
    /// Per prediction step i = 1..Np: [θ, Y] in the QP frame.
    predicted_outputs: Vec<[f64; 2]>,
    reference_outputs: Vec<[f64; 2]>,
    free_response: Vec<[f64; 2]>,
}

#[derive(Serialize)]
struct State {
    x_m: f64,
    y_m: f64,
    yaw_rad: f64,
    vx_mps: f64,
    vy_mps: f64,
    yaw_rate_radps: f64,
    beta_rad: f64,
    mu: f64,
    delta_prev_rad: f64,
}

#[derive(Serialize)]
struct Frame {
    kind: String,
    origin_x_m: f64,
    origin_y_m: f64,
    rotation_rad: f64,
    /// The state vector of eq. 8 in the frame: [vy, vx, φ, φ̇, Y, X, β].
    state_in_frame: Vec<f64>,
}

#[derive(Serialize)]
struct Params {
    np: usize,
    nc: usize,
    sample_time_s: f64,
    q_theta: f64,
    q_y: f64,
    r_delta: f64,
    rho: f64,
    delta_max_rad: f64,
    delta_increment_max_rad: f64,
    beta_max_rad: f64,
    yaw_rate_max_radps: f64,
    cornering_stiffness_front_n_per_rad: f64,
    cornering_stiffness_rear_n_per_rad: f64,
}

#[derive(Serialize)]
struct Linearisation {
    /// A(k) = I + T A(t), B(k) = T B(t), affine term d = T (f₀ − A x₀ − B u₀) (eq. 11).
    a_d: Vec<Vec<f64>>,
    b_d: Vec<f64>,
    d: Vec<f64>,
    /// Ã, B̃ of eq. 13 (C̃ picks θ = φ + β and Y).
    a_aug: Vec<Vec<f64>>,
    b_aug: Vec<f64>,
    /// Θ of eq. 14, (2 Np) × Nc, rows θ₁, Y₁, θ₂, Y₂, …
    theta: Vec<Vec<f64>>,
}

#[derive(Serialize)]
struct Qp {
    /// Unscaled: J = ΔUᵀ H ΔU + 2 fᵀ ΔU + ρ ε² (+ const), H = ΘᵀQΘ + R, f = ΘᵀQ(η_free − η_ref).
    h: Vec<Vec<f64>>,
    f: Vec<f64>,
    /// clarabel's form: min ½ zᵀ P z + qᵀ z s.t. A z + s = b, s ≥ 0, z = [ΔU, ε];
    /// P = 2 H·scale, q = 2 f·scale (rows of A: Δu ≤, −Δu ≤, ΣΔu ≤, −ΣΔu ≤, soft stability ±, −ε ≤ 0).
    cost_scale: f64,
    p: Vec<Vec<f64>>,
    q: Vec<f64>,
    a: Vec<Vec<f64>>,
    b: Vec<f64>,
    /// Horizon steps that carry the soft φ̇ and β rows.
    stability_steps: Vec<usize>,
}

#[derive(Serialize)]
struct Solution {
    status: String,
    iterations: u32,
    delta_u_rad: Vec<f64>,
    slack: f64,
    delta_cmd_rad: f64,
    fallback: String,
}

fn explained(sim: &Simulation, row: &SimRow, label: &str) -> Explained {
    let ws = sim.ampc().workspace();
    let (np, nc) = (ws.np, sim.ampc().config().nc);
    let pairs = |v: &[f64]| {
        v[..2 * np]
            .chunks_exact(2)
            .map(|c| [c[0], c[1]])
            .collect::<Vec<_>>()
    };
    let mu = sim
        .setup()
        .scenario
        .friction
        .nominal_mu(row.plant.state.distance_m);
    Explained {
        scenario: sim.setup().scenario.name.clone(),
        controller: label.to_string(),
        tick: row.tick,
        t_s: row.plant.state.t_s,
        state: state_of(row, mu, ws),
        frame: Frame {
            kind: format!("{:?}", sim.ampc().config().frame),
            origin_x_m: ws.frame[0],
            origin_y_m: ws.frame[1],
            rotation_rad: ws.frame[2],
            state_in_frame: ws.state.iter().copied().collect(),
        },
        params: params_of(sim.ampc(), row, mu),
        linearisation: Linearisation {
            a_d: dense(7, 7, |i, j| ws.a_d[(i, j)]),
            b_d: ws.b_d.iter().copied().collect(),
            d: ws.d.iter().copied().collect(),
            a_aug: dense(8, 8, |i, j| ws.a_aug[(i, j)]),
            b_aug: ws.b_aug.iter().copied().collect(),
            theta: dense(2 * np, nc, |i, j| ws.theta[i * nc + j]),
        },
        qp: qp_of(sim.ampc()),
        solution: Solution {
            status: row.ampc.status.name().into(),
            iterations: row.ampc.iterations,
            delta_u_rad: ws.delta_u.clone(),
            slack: row.ampc.slack,
            delta_cmd_rad: row.ampc.delta_rad,
            fallback: row.ampc.fallback.name().into(),
        },
        predicted_outputs: pairs(&ws.eta_pred),
        reference_outputs: pairs(&ws.eta_ref),
        free_response: pairs(&ws.eta_free),
    }
}

fn state_of(row: &SimRow, mu: f64, ws: &ddev_ampc::Workspace) -> State {
    let s = &row.plant.state;
    State {
        x_m: s.x_m,
        y_m: s.y_m,
        yaw_rad: s.yaw_rad,
        vx_mps: s.vx_mps,
        vy_mps: s.vy_mps,
        yaw_rate_radps: s.yaw_rate_radps,
        beta_rad: s.beta_rad,
        mu,
        delta_prev_rad: ws.qp.u_prev,
    }
}

fn params_of(ampc: &ddev_ampc::Ampc, row: &SimRow, mu: f64) -> Params {
    let (cfg, ws) = (ampc.config(), ampc.workspace());
    Params {
        np: ws.np,
        nc: cfg.nc,
        sample_time_s: cfg.sample_time_s,
        q_theta: cfg.q_theta,
        q_y: row.ampc.params.q_y,
        r_delta: row.ampc.params.r_delta,
        rho: cfg.rho,
        delta_max_rad: cfg.delta_max_rad,
        delta_increment_max_rad: cfg.delta_increment_max_rad,
        beta_max_rad: cfg.beta_max_rad,
        yaw_rate_max_radps: cfg.yaw_rate_limit_factor * mu * ddev_vehicle::GRAVITY_MPS2
            / row.plant.state.vx_mps,
        cornering_stiffness_front_n_per_rad: ws.cornering_stiffness[0],
        cornering_stiffness_rear_n_per_rad: ws.cornering_stiffness[1],
    }
}

/// The QP as the paper writes it (H, f unscaled) and as clarabel gets it (P, q, A, b).
fn qp_of(ampc: &ddev_ampc::Ampc) -> Qp {
    let ws = ampc.workspace();
    let nc = ampc.config().nc;
    let asm = MpcQp::assemble(&ampc.shape(), &ws.qp);
    let unscale = 1.0 / (2.0 * ws.cost_scale);
    Qp {
        h: dense(nc, nc, |i, j| ws.qp.h[i * nc + j] * unscale),
        f: ws.qp.g.iter().map(|g| g * unscale).collect(),
        cost_scale: ws.cost_scale,
        p: dense_csc(&asm.p, true),
        q: asm.q.clone(),
        a: dense_csc(&asm.a, false),
        b: asm.b.clone(),
        stability_steps: ws.stability_steps.clone(),
    }
}

/// A CSC matrix as rows (the upper triangle mirrored when `symmetric`).
fn dense_csc(m: &clarabel::algebra::CscMatrix<f64>, symmetric: bool) -> Vec<Vec<f64>> {
    let mut d = vec![vec![0.0; m.n]; m.m];
    for j in 0..m.n {
        for k in m.colptr[j]..m.colptr[j + 1] {
            d[m.rowval[k]][j] = m.nzval[k];
            if symmetric {
                d[j][m.rowval[k]] = m.nzval[k];
            }
        }
    }
    d
}

fn join(v: &[f64], f: impl Fn(&f64) -> String, sep: &str) -> String {
    v.iter().map(f).collect::<Vec<_>>().join(sep)
}

pub fn run(args: &ExplainOptions) -> anyhow::Result<()> {
    let at = parse_at(&args.at)?;
    let setup = args.variant.setup(args.scenario.as_ref())?;
    let label = args.variant.label();
    let mut sim = Simulation::new(setup)?;
    let mut found = None;
    for _ in 0..sim.ticks() {
        let row = sim.step();
        let reached = match at {
            At::Time(t) => row.plant.state.t_s >= t - 1e-9,
            At::ArcLength(s) => row.ampc.s_m >= s,
        };
        if reached {
            found = Some(row);
            break;
        }
    }
    let row = found.with_context(|| format!("--at {}: the run ends before that point", args.at))?;
    let e = explained(&sim, &row, &label);
    print_explained(&e, &row);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&e)?;
        std::fs::write(path, text).with_context(|| format!("{}: cannot write", path.display()))?;
        ddev_runtime::outln!("  json {}", path.display());
    }
    Ok(())
}

fn print_explained(e: &Explained, row: &SimRow) {
    ddev_runtime::outln!(
        "ddev explain ampc: {} ({}), tick {} at t = {:.2} s, s = {:.2} m",
        e.scenario,
        e.controller,
        e.tick,
        e.t_s,
        row.ampc.s_m
    );
    let s = &e.state;
    ddev_runtime::outln!(
        "  state      X {:.3} m  Y {:.3} m  yaw {:.4} rad  vx {:.3} m/s  vy {:.4} m/s  yaw rate {:.4} rad/s  beta {:.4} rad  mu {}  delta(k-1) {:.5} rad",
        s.x_m,
        s.y_m,
        s.yaw_rad,
        s.vx_mps,
        s.vy_mps,
        s.yaw_rate_radps,
        s.beta_rad,
        s.mu,
        s.delta_prev_rad
    );
    let p = &e.params;
    ddev_runtime::outln!(
        "  params     Np {}  Nc {}  T {} s  Q_theta {}  Q_y {:.3}  R {:.1}  rho {}  C_f {:.0}  C_r {:.0} N/rad (brush-corrected)",
        p.np,
        p.nc,
        p.sample_time_s,
        p.q_theta,
        p.q_y,
        p.r_delta,
        p.rho,
        p.cornering_stiffness_front_n_per_rad,
        p.cornering_stiffness_rear_n_per_rad
    );
    ddev_runtime::outln!(
        "  lateral error {:.4} m, heading error {:.4} rad; frame {} at ({:.2}, {:.2}) rotated {:.4} rad",
        row.ampc.lateral_error_m,
        row.ampc.heading_error_rad,
        e.frame.kind,
        e.frame.origin_x_m,
        e.frame.origin_y_m,
        e.frame.rotation_rad
    );
    ddev_runtime::outln!("  A(k) (eq. 11), rows vy vx phi r Y X beta:");
    for r in &e.linearisation.a_d {
        ddev_runtime::outln!("    [{}]", join(r, |v| format!("{v:>10.5}"), " "));
    }
    let b = join(&e.linearisation.b_d, |v| format!("{v:.5}"), ", ");
    ddev_runtime::outln!("  B(k): [{b}]");
    ddev_runtime::outln!(
        "  QP: {} variables, {} rows; status {} in {} iterations; slack {:.3e}",
        e.qp.p.len(),
        e.qp.b.len(),
        e.solution.status,
        e.solution.iterations,
        e.solution.slack
    );
    let du = join(&e.solution.delta_u_rad, |v| format!("{v:.5}"), ", ");
    ddev_runtime::outln!("  dU (rad per T): [{du}]");
    ddev_runtime::outln!(
        "  delta command {:.5} rad (fallback {})",
        e.solution.delta_cmd_rad,
        e.solution.fallback
    );
    ddev_runtime::outln!("  step    theta_pred  theta_ref    Y_pred     Y_ref   (QP frame)");
    let n = e.predicted_outputs.len();
    for i in (0..n).step_by((n / 8).max(1)).chain(std::iter::once(n - 1)) {
        let (pr, rf) = (e.predicted_outputs[i], e.reference_outputs[i]);
        ddev_runtime::outln!(
            "  {:>4}  {:>10.5}  {:>10.5}  {:>8.4}  {:>8.4}",
            i + 1,
            pr[0],
            rf[0],
            pr[1],
            rf[1]
        );
    }
}
