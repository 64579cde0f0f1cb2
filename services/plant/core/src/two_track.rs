//! The nonlinear two-track plant that stands in for the paper's CarSim.
//!
//! States: pose (X, Y, ψ), body velocities (v_x, v_y, r), four wheel spin rates, four
//! hub-motor torques (first-order lags), the road-wheel angle (lag with rate limit) and the
//! travelled distance. Per wheel: kinematic slip ratio and slip angle; vertical load from the
//! static split plus quasi-static longitudinal and lateral load transfer; brush lateral force
//! (eq. 3) and linear longitudinal force (eq. 6) combined on the friction ellipse μ·F_z.
//! Drag and rolling resistance act on the body. Integrated by classic RK4.
//!
//! Load transfer uses the accelerations of the start of the step (a 1 ms lag that avoids an
//! algebraic loop). Neither roll nor pitch dynamics are modelled.
//!
//! Written for speed (issue 20, docs/benchmarks.md): the four wheels side by side in lanes
//! without jumps, the per-step constants in a [`StepFrame`], sin/cos by series from anchors
//! ([`SinCos`]), and the travel (X, Y, distance) of the four RK4 stages after the stages.
//! `tests/plant_trajectory.rs` holds the motion to the trajectories stored before.

use nalgebra::SVector;

use ddev_vehicle::params::LoadTransfer;
use ddev_vehicle::tire::{BrushTires, four, friction_ellipse, inside_friction_ellipse};
use ddev_vehicle::{GRAVITY_MPS2, State, Validity, VehicleParams};

/// Integration state.
pub type PlantVector = SVector<f64, 17>;

/// Length of [`TwoTrack::snapshot`].
pub const SNAPSHOT_LEN: usize = 19;

/// Indices into [`PlantVector`].
mod ix {
    pub const X: usize = 0;
    pub const Y: usize = 1;
    pub const YAW: usize = 2;
    pub const VX: usize = 3;
    pub const VY: usize = 4;
    pub const R: usize = 5;
    pub const OMEGA: usize = 6; // ..10
    pub const TORQUE: usize = 10; // ..14
    pub const DELTA: usize = 14;
    pub const DIST: usize = 15;
    pub const TIME: usize = 16;
}

/// Actuator commands held over a step: hub-motor torques and the road-wheel angle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Commands {
    pub torque_nm: [f64; 4],
    pub delta_rad: f64,
}

/// Everything a user or a controller reads off the plant at one instant: the vehicle's
/// [`State`] (every part valid, μ the mean of the wheels') and what each wheel does.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlantOutputs {
    pub state: State,
    pub wheels: WheelOutputs,
}

impl PlantOutputs {
    /// The plant's state as the controllers read it, with the road's μ as the state source
    /// knows it: every part valid, no uncertainty.
    pub fn ground_truth(&self, mu: f64) -> State {
        State { mu, ..self.state }
    }
}

/// What each wheel does (FL, FR, RL, RR), beyond the state's speeds and loads.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WheelOutputs {
    pub motor_torque_nm: [f64; 4],
    pub slip_ratio: [f64; 4],
    /// Slip angle in the paper's sign (α = atan(v_lat / v_long) of the wheel).
    pub slip_angle_rad: [f64; 4],
    /// Tire forces in the wheel frame.
    pub fx_n: [f64; 4],
    pub fy_n: [f64; 4],
    pub mu: [f64; 4],
}

/// Constants of the model, derived once from [`VehicleParams`].
#[derive(Debug, Clone, Copy)]
struct Model {
    m: f64,
    /// Wheel positions from the CG (x forward, y left), FL FR RL RR.
    wx: [f64; 4],
    wy: [f64; 4],
    loads: LoadTransfer,
    ca: [f64; 4],
    cx: f64,
    r_w: f64,
    j_w: f64,
    inv_j_w: f64,
    slip_floor: f64,
    inv_slip_floor: f64,
    t_max: f64,
    inv_tau_m: f64,
    delta_max: f64,
    rate_max: f64,
    inv_tau_s: f64,
    inv_m: f64,
    inv_iz: f64,
    drag: f64,
    c_rr: f64,
}

/// Lower bound on the wheel's longitudinal speed when forming tan α, m/s.
const SLIP_ANGLE_SPEED_FLOOR: f64 = 0.5;

impl Model {
    fn new(p: &VehicleParams) -> Self {
        let c = &p.chassis;
        let (a, b, t) = (c.cg_to_front_axle_m, c.cg_to_rear_axle_m, c.track_width_m);
        let m = c.mass_kg;
        let caf = p.tire.cornering_stiffness_front_n_per_rad.abs();
        let car = p.tire.cornering_stiffness_rear_n_per_rad.abs();
        Self {
            m,
            wx: [a, a, -b, -b],
            wy: [t / 2.0, -t / 2.0, t / 2.0, -t / 2.0],
            loads: LoadTransfer::new(p),
            ca: [caf, caf, car, car],
            cx: p.tire.longitudinal_stiffness_n,
            r_w: p.tire.wheel_radius_m,
            j_w: p.tire.wheel_inertia_kg_m2,
            inv_j_w: 1.0 / p.tire.wheel_inertia_kg_m2,
            slip_floor: p.tire.slip_speed_floor_mps.max(SLIP_ANGLE_SPEED_FLOOR),
            inv_slip_floor: 1.0 / p.tire.slip_speed_floor_mps.max(SLIP_ANGLE_SPEED_FLOOR),
            t_max: p.motor.peak_torque_nm,
            inv_tau_m: 1.0 / p.motor.time_constant_s,
            delta_max: p.steering.max_angle_rad,
            rate_max: p.steering.max_rate_radps,
            inv_tau_s: 1.0 / p.steering.time_constant_s,
            inv_m: 1.0 / m,
            inv_iz: 1.0 / c.yaw_inertia_kg_m2,
            drag: 0.5 * p.resistance.air_density_kg_m3 * p.resistance.drag_area_m2,
            c_rr: p.resistance.rolling_resistance_coeff,
        }
    }

    /// Vertical loads from the accelerations (quasi-static transfer), never negative.
    fn wheel_loads(&self, ax: f64, ay: f64) -> [f64; 4] {
        self.loads.loads_n(ax, ay, 0.0)
    }
}

/// Forces and kinematics of one evaluation, kept for outputs.
#[derive(Debug, Clone, Copy, Default)]
struct Eval {
    ax: f64,
    ay: f64,
    fz: [f64; 4],
    slip: [f64; 4],
    tan_alpha: [f64; 4],
    fx: [f64; 4],
    fy: [f64; 4],
}

/// Spacing of the angles at which [`SinCos`] calls libm, rad (a power of two, so that its
/// multiples are exact).
const ANCHOR_STEP_RAD: f64 = 1.0 / 64.0;

/// Largest increment for which [`SinCos::near`] uses its series instead of libm: an anchor
/// step plus a stage's motion. The first terms the series drops, ε⁹/9! and ε¹⁰/10!,
/// stay below 6e-18 there, far under an ulp of the result.
const SERIES_MAX_RAD: f64 = 0.05;

/// sin and cos at an anchor angle, and of angles near it without a libm call. Anchors sit
/// on multiples of [`ANCHOR_STEP_RAD`], so the sin/cos of any angle is a function of that
/// angle alone (a restored plant computes the same), while libm is called only when the yaw
/// or the road-wheel angle crosses to the next anchor.
#[derive(Debug, Clone, Copy)]
struct SinCos {
    at: f64,
    sin: f64,
    cos: f64,
}

impl Default for SinCos {
    fn default() -> Self {
        Self::of(0.0)
    }
}

impl SinCos {
    fn of(at: f64) -> Self {
        let (sin, cos) = at.sin_cos();
        Self { at, sin, cos }
    }

    /// The anchor of `a`, the multiple of [`ANCHOR_STEP_RAD`] next to it toward zero (so
    /// |a − anchor| < one step): this one when it is, else libm at the new one.
    #[inline(always)]
    fn anchor_for(self, a: f64) -> Self {
        // truncation toward zero (a plain conversion, no libm round); NaN and the
        // unreachable |a| > 1e17 land on some anchor, from which `near` gives NaN or libm
        let at = ((a * (1.0 / ANCHOR_STEP_RAD)) as i64) as f64 * ANCHOR_STEP_RAD;
        if at == self.at { self } else { Self::of(at) }
    }

    /// (sin a, cos a) by the addition theorem with the Taylor series of ε = a − at (to ε⁸);
    /// libm's sin_cos when |ε| > [`SERIES_MAX_RAD`].
    #[inline(always)]
    fn near(&self, a: f64) -> (f64, f64) {
        let e = a - self.at;
        if e.abs() > SERIES_MAX_RAD {
            return a.sin_cos();
        }
        self.series(e)
    }

    /// [`SinCos::near`] of four angles, side by side when all are within reach.
    #[inline(always)]
    fn near4(&self, a: [f64; 4]) -> ([f64; 4], [f64; 4]) {
        let e = four(|i| a[i] - self.at);
        let sc = if e.iter().all(|e| e.abs() <= SERIES_MAX_RAD) {
            four(|i| self.series(e[i]))
        } else {
            four(|i| self.near(a[i]))
        };
        (four(|i| sc[i].0), four(|i| sc[i].1))
    }

    #[inline(always)]
    fn series(&self, e: f64) -> (f64, f64) {
        let e2 = e * e;
        // sin ε = ε − ε³/3! + ε⁵/5! − ε⁷/7!;  1 − cos ε = ε²/2! − ε⁴/4! + ε⁶/6! − ε⁸/8!
        let sin_e =
            e - e * e2 * (1.0 / 6.0) * (1.0 - e2 * (1.0 / 20.0) * (1.0 - e2 * (1.0 / 42.0)));
        let one_minus_cos_e = e2
            * 0.5
            * (1.0 - e2 * (1.0 / 12.0) * (1.0 - e2 * (1.0 / 30.0) * (1.0 - e2 * (1.0 / 56.0))));
        (
            self.sin + (self.cos * sin_e - self.sin * one_minus_cos_e),
            self.cos - (self.sin * sin_e + self.cos * one_minus_cos_e),
        )
    }
}

/// What holds over one RK4 step: the loads and the tires on the road (μ and F_z), the
/// clamped commands, and the anchors of the yaw and road-wheel angles.
#[derive(Debug, Clone, Copy)]
struct StepFrame {
    fz: [f64; 4],
    tires: BrushTires,
    /// c_rr · ΣF_z, the rolling resistance at full speed.
    rolling_n: f64,
    /// The commands held, clamped to the actuators' ranges.
    torque_cmd: [f64; 4],
    delta_cmd: f64,
    yaw: SinCos,
    delta: SinCos,
}

/// a + b + c + d as two pairs (a shorter chain of additions than one by one).
#[inline(always)]
fn sum4(v: [f64; 4]) -> f64 {
    (v[0] + v[1]) + (v[2] + v[3])
}

impl Model {
    /// The frame of a step with wheel friction `mu`, loads `fz` and the angles' anchors.
    #[inline(always)]
    fn frame(
        &self,
        u: &Commands,
        mu: &[f64; 4],
        fz: [f64; 4],
        [yaw, delta]: [SinCos; 2],
    ) -> StepFrame {
        StepFrame {
            torque_cmd: four(|i| u.torque_nm[i].clamp(-self.t_max, self.t_max)),
            delta_cmd: u.delta_rad.clamp(-self.delta_max, self.delta_max),
            fz,
            tires: BrushTires::new(&self.ca, mu, &fz),
            rolling_n: self.c_rr * fz.iter().sum::<f64>(),
            yaw,
            delta,
        }
    }

    /// d δ/dt of the steering actuator at angle `delta`: a lag toward the clamped command,
    /// rate-limited. It depends on δ alone, so a step knows its four stage angles up front.
    #[inline(always)]
    fn steer_rate(&self, f: &StepFrame, delta: f64) -> f64 {
        ((f.delta_cmd - delta) * self.inv_tau_s).clamp(-self.rate_max, self.rate_max)
    }

    /// ẋ at `x` in the step's frame `f` (which holds the commands), but for the travel
    /// (X, Y, distance), which [`TwoTrack::step`] adds: nothing here depends on it; (sin δ, cos δ) of `x`'s δ are
    /// passed in (they are known before the stage, off its chain of dependent operations).
    #[inline(always)]
    fn derivative(
        &self,
        x: &PlantVector,
        f: &StepFrame,
        (sd, cd): (f64, f64),
    ) -> (PlantVector, Eval) {
        let (vx, vy, r) = (x[ix::VX], x[ix::VY], x[ix::R]);
        // The four wheels side by side, lane by lane (the compiler pairs the lanes).
        // Wheel-centre velocity in the body frame, then in the wheel frame (the front
        // wheels turned by δ, the rear ones straight):
        let vxi = four(|i| vx - r * self.wy[i]);
        let vyi = four(|i| vy + r * self.wx[i]);
        let to_wheel = |i: usize| {
            if i < 2 {
                (vxi[i] * cd + vyi[i] * sd, -vxi[i] * sd + vyi[i] * cd)
            } else {
                (vxi[i], vyi[i])
            }
        };
        let v_long = four(|i| to_wheel(i).0);
        let v_lat = four(|i| to_wheel(i).1);
        let v_abs = four(|i| v_long[i].abs());
        let inv = four(|i| 1.0 / v_abs[i].max(SLIP_ANGLE_SPEED_FLOOR));
        // above the slip floor both ratios share the denominator
        let slip = four(|i| {
            let inv_slip = if v_abs[i] >= self.slip_floor {
                inv[i]
            } else {
                self.inv_slip_floor
            };
            (x[ix::OMEGA + i] * self.r_w - v_long[i]) * inv_slip
        });
        let tan_alpha = four(|i| v_lat[i] * inv[i]);
        let fx0 = four(|i| self.cx * slip[i]);
        let fy0 = f.tires.force_tan(&tan_alpha);
        let f_max = f.tires.f_max();
        // off the friction ellipse is rare: scale only then
        let (fx, fy) = if (0..4).all(|i| inside_friction_ellipse(fx0[i], fy0[i], f_max[i])) {
            (fx0, fy0)
        } else {
            let scaled = four(|i| friction_ellipse(fx0[i], fy0[i], f_max[i]));
            (four(|i| scaled[i].0), four(|i| scaled[i].1))
        };
        let to_body = |i: usize| {
            if i < 2 {
                (fx[i] * cd - fy[i] * sd, fx[i] * sd + fy[i] * cd)
            } else {
                (fx[i], fy[i])
            }
        };
        let fxb = four(|i| to_body(i).0);
        let fyb = four(|i| to_body(i).1);
        let moment = four(|i| self.wx[i] * fyb[i] - self.wy[i] * fxb[i]);
        let (fx_body, fy_body, mz) = (sum4(fxb), sum4(fyb), sum4(moment));
        let mut dx = PlantVector::zeros();
        for i in 0..4 {
            let torque = x[ix::TORQUE + i];
            dx[ix::OMEGA + i] = (torque - fx[i] * self.r_w) * self.inv_j_w;
            dx[ix::TORQUE + i] = (f.torque_cmd[i] - torque) * self.inv_tau_m;
        }
        let mut ev = Eval {
            ax: 0.0,
            ay: 0.0,
            fz: f.fz,
            slip,
            tan_alpha,
            fx,
            fy,
        };
        let resist = self.drag * vx * vx.abs() + f.rolling_n * (vx * 2.0).clamp(-1.0, 1.0);
        ev.ax = (fx_body - resist) * self.inv_m;
        ev.ay = fy_body * self.inv_m;
        dx[ix::YAW] = r;
        dx[ix::VX] = ev.ax + vy * r;
        dx[ix::VY] = ev.ay - vx * r;
        dx[ix::R] = mz * self.inv_iz;
        dx[ix::DELTA] = self.steer_rate(f, x[ix::DELTA]);
        dx[ix::TIME] = 1.0;
        (dx, ev)
    }
}

/// The two-track plant: call [`TwoTrack::step`] with the held commands.
#[derive(Debug, Clone)]
pub struct TwoTrack {
    model: Model,
    x: PlantVector,
    /// Accelerations of the start of the last step (for load transfer).
    ax: f64,
    ay: f64,
    /// The anchors of the yaw and road-wheel angles last used (a cache: see [`SinCos`]).
    anchors: [SinCos; 2],
}

impl TwoTrack {
    /// A plant at `init`, wheels rolling without slip, actuators at rest.
    pub fn new(params: &VehicleParams, init: &State) -> Self {
        let model = Model::new(params);
        let mut x = PlantVector::zeros();
        x[ix::X] = init.x_m;
        x[ix::Y] = init.y_m;
        x[ix::YAW] = init.yaw_rad;
        x[ix::VX] = init.vx_mps;
        x[ix::VY] = init.vy_mps;
        x[ix::R] = init.yaw_rate_radps;
        for i in 0..4 {
            let v_wheel = init.vx_mps - init.yaw_rate_radps * model.wy[i];
            x[ix::OMEGA + i] = v_wheel / model.r_w;
        }
        Self {
            model,
            x,
            ax: 0.0,
            ay: 0.0,
            anchors: [SinCos::default(); 2],
        }
    }

    /// The anchors of the current yaw and road-wheel angles.
    #[inline(always)]
    fn anchors(&self) -> [SinCos; 2] {
        let [yaw, delta] = self.anchors;
        [
            yaw.anchor_for(self.x[ix::YAW]),
            delta.anchor_for(self.x[ix::DELTA]),
        ]
    }

    /// The frame of a step from the current state with wheel friction `mu`.
    #[inline(always)]
    fn frame(&self, u: &Commands, mu: &[f64; 4]) -> StepFrame {
        let fz = self.model.wheel_loads(self.ax, self.ay);
        self.model.frame(u, mu, fz, self.anchors())
    }

    /// Advance by `dt` seconds with one RK4 step; `mu` per wheel is held over the step.
    #[inline(always)]
    pub fn step(&mut self, u: &Commands, mu: &[f64; 4], dt: f64) {
        self.anchors = self.anchors();
        let m = &self.model;
        let f = self.frame(u, mu);
        // the road-wheel angle of each stage, as the stages below form it, and its sin/cos
        let d1 = self.x[ix::DELTA];
        let d2 = d1 + m.steer_rate(&f, d1) * (dt / 2.0);
        let d3 = d1 + m.steer_rate(&f, d2) * (dt / 2.0);
        let d4 = d1 + m.steer_rate(&f, d3) * dt;
        let d = [d1, d2, d3, d4];
        let steer = four(|s| f.delta.near(d[s]));
        let mut k1 = m.derivative(&self.x, &f, steer[0]);
        let x2 = self.x + k1.0 * (dt / 2.0);
        let mut k2 = m.derivative(&x2, &f, steer[1]);
        let x3 = self.x + k2.0 * (dt / 2.0);
        let mut k3 = m.derivative(&x3, &f, steer[2]);
        let x4 = self.x + k3.0 * dt;
        let mut k4 = m.derivative(&x4, &f, steer[3]);
        // the travel (X, Y, distance) of the four stages, side by side: nothing depends on it
        let stages = [&self.x, &x2, &x3, &x4];
        let vx = four(|s| stages[s][ix::VX]);
        let vy = four(|s| stages[s][ix::VY]);
        let (sy, cy) = f.yaw.near4(four(|s| stages[s][ix::YAW]));
        for (s, k) in [&mut k1, &mut k2, &mut k3, &mut k4].into_iter().enumerate() {
            let k = &mut k.0;
            k[ix::X] = vx[s] * cy[s] - vy[s] * sy[s];
            k[ix::Y] = vx[s] * sy[s] + vy[s] * cy[s];
            k[ix::DIST] = (vx[s] * vx[s] + vy[s] * vy[s]).sqrt();
        }
        let ((k1, e1), (k2, _), (k3, _), (k4, _)) = (k1, k2, k3, k4);
        self.x += (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0);
        self.ax = e1.ax;
        self.ay = e1.ay;
    }

    /// The whole integrator state: the 17 states, then the accelerations of the last step.
    pub fn snapshot(&self) -> [f64; SNAPSHOT_LEN] {
        let mut s = [0.0; SNAPSHOT_LEN];
        s[..17].copy_from_slice(self.x.as_slice());
        s[17] = self.ax;
        s[18] = self.ay;
        s
    }

    /// Continue from a [`TwoTrack::snapshot`] (a restarted plant process resumes there).
    pub fn restore(&mut self, s: &[f64; SNAPSHOT_LEN]) {
        self.x.as_mut_slice().copy_from_slice(&s[..17]);
        self.ax = s[17];
        self.ay = s[18];
    }

    /// Travelled distance, m.
    pub fn distance_m(&self) -> f64 {
        self.x[ix::DIST]
    }

    /// Simulated time since the start, s.
    pub fn time_s(&self) -> f64 {
        self.x[ix::TIME]
    }

    /// All outputs at the current state, evaluated with the commands `u` and friction `mu`
    /// that act on the next step (they set the actuator rates and tire forces reported).
    pub fn outputs(&self, u: &Commands, mu: &[f64; 4]) -> PlantOutputs {
        let f = self.frame(u, mu);
        let (dx, ev) = self
            .model
            .derivative(&self.x, &f, f.delta.near(self.x[ix::DELTA]));
        let x = &self.x;
        let (vx, vy) = (x[ix::VX], x[ix::VY]);
        let v2 = (vx * vx + vy * vy).max(1e-6);
        let pick = |start: usize| [x[start], x[start + 1], x[start + 2], x[start + 3]];
        let state = State {
            t_s: x[ix::TIME],
            beta_rad: vy.atan2(vx.abs().max(1e-3)),
            beta_rate_radps: (vx * dx[ix::VY] - vy * dx[ix::VX]) / v2,
            ax_mps2: ev.ax,
            ay_mps2: ev.ay,
            delta_rad: x[ix::DELTA],
            distance_m: x[ix::DIST],
            wheel_speed_radps: pick(ix::OMEGA),
            wheel_load_n: ev.fz,
            mu: mu.iter().sum::<f64>() / 4.0,
            validity: Validity::ALL,
            ..State::at(x[ix::X], x[ix::Y], x[ix::YAW], vx, vy, x[ix::R])
        };
        let wheels = WheelOutputs {
            motor_torque_nm: pick(ix::TORQUE),
            slip_ratio: ev.slip,
            slip_angle_rad: ev.tan_alpha.map(f64::atan),
            fx_n: ev.fx,
            fy_n: ev.fy,
            mu: *mu,
        };
        PlantOutputs { state, wheels }
    }

    /// Static loads, m·g split by axle (for tests and summaries).
    /// Where free-castoring front wheels point (a steering actuator without torque): the
    /// angle at which the front axle's slip angle, and with it its aligning moment, vanishes,
    /// δ = atan((v_y + a φ̇) / v_x), within the rack's travel. The actuator's lag toward it
    /// stands for the castor's own settling.
    pub fn castor_angle_rad(&self) -> f64 {
        let (vx, vy, r) = (self.x[ix::VX], self.x[ix::VY], self.x[ix::R]);
        let m = &self.model;
        ((vy + m.wx[0] * r) / vx.abs().max(m.slip_floor))
            .atan()
            .clamp(-m.delta_max, m.delta_max)
    }

    pub fn static_wheel_loads_n(&self) -> [f64; 4] {
        self.model.loads.static_loads_n()
    }

    /// Mass of the vehicle plus the rotational inertia of its wheels as seen at the road.
    pub fn equivalent_mass_kg(&self) -> f64 {
        self.model.m + 4.0 * self.model.j_w / (self.model.r_w * self.model.r_w)
    }

    /// Total driving resistance at `vx` on level ground, N (drag + rolling).
    pub fn resistance_n(&self, vx: f64) -> f64 {
        self.model.drag * vx * vx + self.model.c_rr * self.model.m * GRAVITY_MPS2
    }
}
