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

use nalgebra::SVector;

use ddev_vehicle::params::LoadTransfer;
use ddev_vehicle::tire::{BrushTire, friction_ellipse};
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
#[derive(Debug, Clone, Copy, Default, PartialEq)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq)]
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
    iz: f64,
    /// Wheel positions from the CG (x forward, y left), FL FR RL RR.
    wx: [f64; 4],
    wy: [f64; 4],
    loads: LoadTransfer,
    ca: [f64; 4],
    cx: f64,
    r_w: f64,
    j_w: f64,
    slip_floor: f64,
    inv_slip_floor: f64,
    t_max: f64,
    tau_m: f64,
    delta_max: f64,
    rate_max: f64,
    tau_s: f64,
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
            iz: c.yaw_inertia_kg_m2,
            wx: [a, a, -b, -b],
            wy: [t / 2.0, -t / 2.0, t / 2.0, -t / 2.0],
            loads: LoadTransfer::new(p),
            ca: [caf, caf, car, car],
            cx: p.tire.longitudinal_stiffness_n,
            r_w: p.tire.wheel_radius_m,
            j_w: p.tire.wheel_inertia_kg_m2,
            slip_floor: p.tire.slip_speed_floor_mps.max(SLIP_ANGLE_SPEED_FLOOR),
            inv_slip_floor: 1.0 / p.tire.slip_speed_floor_mps.max(SLIP_ANGLE_SPEED_FLOOR),
            t_max: p.motor.peak_torque_nm,
            tau_m: p.motor.time_constant_s,
            delta_max: p.steering.max_angle_rad,
            rate_max: p.steering.max_rate_radps,
            tau_s: p.steering.time_constant_s,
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

impl Model {
    /// The four tires on the road for one step (μ and F_z are held over a step).
    fn tires(&self, mu: &[f64; 4], fz: &[f64; 4]) -> [BrushTire; 4] {
        [0, 1, 2, 3].map(|i| BrushTire::new(self.ca[i], mu[i], fz[i]))
    }

    /// ẋ at `x` with commands `u`, the tires of this step and their loads.
    #[inline(always)]
    fn derivative(
        &self,
        x: &PlantVector,
        u: &Commands,
        tires: &[BrushTire; 4],
        fz: &[f64; 4],
    ) -> (PlantVector, Eval) {
        let (vx, vy, r, yaw, delta) = (x[ix::VX], x[ix::VY], x[ix::R], x[ix::YAW], x[ix::DELTA]);
        let (sd, cd) = delta.sin_cos();
        let mut dx = PlantVector::zeros();
        let mut ev = Eval {
            fz: *fz,
            ..Eval::default()
        };
        let (mut fx_body, mut fy_body, mut mz) = (0.0, 0.0, 0.0);
        for i in 0..4 {
            // wheel-centre velocity in the body frame, then in the wheel frame
            let vxi = vx - r * self.wy[i];
            let vyi = vy + r * self.wx[i];
            let (s, c) = if i < 2 { (sd, cd) } else { (0.0, 1.0) };
            let v_long = vxi * c + vyi * s;
            let v_lat = -vxi * s + vyi * c;
            let omega = x[ix::OMEGA + i];
            // one division for both ratios: above the slip floor they share the denominator
            let v_abs = v_long.abs();
            let inv = 1.0 / v_abs.max(SLIP_ANGLE_SPEED_FLOOR);
            let inv_slip = if v_abs >= self.slip_floor {
                inv
            } else {
                self.inv_slip_floor
            };
            let slip = (omega * self.r_w - v_long) * inv_slip;
            let tan_alpha = v_lat * inv;
            let fmax = tires[i].f_max();
            let fx0 = self.cx * slip;
            let fy0 = tires[i].force_tan(tan_alpha);
            let (fx, fy) = friction_ellipse(fx0, fy0, fmax);
            let fxb = fx * c - fy * s;
            let fyb = fx * s + fy * c;
            fx_body += fxb;
            fy_body += fyb;
            mz += self.wx[i] * fyb - self.wy[i] * fxb;
            let torque = x[ix::TORQUE + i];
            dx[ix::OMEGA + i] = (torque - fx * self.r_w) / self.j_w;
            let t_cmd = u.torque_nm[i].clamp(-self.t_max, self.t_max);
            dx[ix::TORQUE + i] = (t_cmd - torque) / self.tau_m;
            ev.slip[i] = slip;
            ev.tan_alpha[i] = tan_alpha;
            ev.fx[i] = fx;
            ev.fy[i] = fy;
        }
        let fz_total: f64 = fz.iter().sum();
        let resist = self.drag * vx * vx.abs() + self.c_rr * fz_total * (vx / 0.5).clamp(-1.0, 1.0);
        ev.ax = (fx_body - resist) / self.m;
        ev.ay = fy_body / self.m;
        let (sy, cy) = yaw.sin_cos();
        dx[ix::X] = vx * cy - vy * sy;
        dx[ix::Y] = vx * sy + vy * cy;
        dx[ix::YAW] = r;
        dx[ix::VX] = ev.ax + vy * r;
        dx[ix::VY] = ev.ay - vx * r;
        dx[ix::R] = mz / self.iz;
        let d_cmd = u.delta_rad.clamp(-self.delta_max, self.delta_max);
        dx[ix::DELTA] = ((d_cmd - delta) / self.tau_s).clamp(-self.rate_max, self.rate_max);
        dx[ix::DIST] = vx.hypot(vy);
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
        }
    }

    /// Advance by `dt` seconds with one RK4 step; `mu` per wheel is held over the step.
    pub fn step(&mut self, u: &Commands, mu: &[f64; 4], dt: f64) {
        let m = &self.model;
        let fz = m.wheel_loads(self.ax, self.ay);
        let tires = m.tires(mu, &fz);
        let (k1, e1) = m.derivative(&self.x, u, &tires, &fz);
        let (k2, _) = m.derivative(&(self.x + k1 * (dt / 2.0)), u, &tires, &fz);
        let (k3, _) = m.derivative(&(self.x + k2 * (dt / 2.0)), u, &tires, &fz);
        let (k4, _) = m.derivative(&(self.x + k3 * dt), u, &tires, &fz);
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
        let m = &self.model;
        let fz = m.wheel_loads(self.ax, self.ay);
        let (dx, ev) = m.derivative(&self.x, u, &m.tires(mu, &fz), &fz);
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
