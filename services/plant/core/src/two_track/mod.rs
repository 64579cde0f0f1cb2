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
//! Written for speed (docs/benchmarks.md has the measurements): the four wheels side by side
//! in lanes without jumps, the per-step constants in a step frame (`model`), sin/cos by
//! series from anchors (`sin_cos`), and the travel (X, Y, distance) of the four RK4 stages
//! after the stages (`derivative` leaves it out). `tests/plant_trajectory.rs` holds the
//! motion to stored reference trajectories, so that a change for speed cannot change it.

use nalgebra::SVector;

use ddev_vehicle::tire::four;
use ddev_vehicle::{GRAVITY_MPS2, State, Validity, VehicleParams};

mod derivative;
mod model;
mod sin_cos;

use model::{Model, StepFrame};
use sin_cos::SinCos;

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
