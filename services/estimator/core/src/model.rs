//! The estimator's vehicle model: the single-track dynamics of eq. 7 with a brush tire
//! (eq. 3) at each wheel, per-wheel loads from the measured accelerations, the drive forces
//! from the inverters' torque feedback and the friction ellipse. It predicts the lateral
//! acceleration (the pseudo-measurement that makes v_y observable), the yaw acceleration,
//! and the speed each wheel-speed sensor should see.

use ddev_vehicle::VehicleParams;
use ddev_vehicle::params::LoadTransfer;
use ddev_vehicle::tire::{BrushTire, friction_ellipse};

/// Lower bound of a wheel's longitudinal speed when forming tan α, m/s (as the plant).
const SPEED_FLOOR_MPS: f64 = 0.5;

/// What the model needs besides the state: steering angle, drive torques, loads, friction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelInput {
    pub delta_rad: f64,
    pub torque_nm: [f64; 4],
    pub wheel_load_n: [f64; 4],
    pub mu: f64,
}

/// Body-frame forces of the model at one state, per unit mass / inertia.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelForces {
    pub ax_mps2: f64,
    pub ay_mps2: f64,
    pub yaw_accel_radps2: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct VehicleModel {
    m: f64,
    iz: f64,
    /// Wheel positions from the CG, FL FR RL RR.
    pub wx: [f64; 4],
    pub wy: [f64; 4],
    ca: [f64; 4],
    pub r_w: f64,
    cx: f64,
    pub loads: LoadTransfer,
}

impl VehicleModel {
    pub fn new(p: &VehicleParams) -> Self {
        let c = &p.chassis;
        let (a, b, t) = (c.cg_to_front_axle_m, c.cg_to_rear_axle_m, c.track_width_m);
        let caf = p.tire.cornering_stiffness_front_n_per_rad.abs();
        let car = p.tire.cornering_stiffness_rear_n_per_rad.abs();
        Self {
            m: c.mass_kg,
            iz: c.yaw_inertia_kg_m2,
            wx: [a, a, -b, -b],
            wy: [t / 2.0, -t / 2.0, t / 2.0, -t / 2.0],
            ca: [caf, caf, car, car],
            r_w: p.tire.wheel_radius_m,
            cx: p.tire.longitudinal_stiffness_n,
            loads: LoadTransfer::new(p),
        }
    }

    /// The wheel-centre speed along wheel i's heading (its rolling speed without slip).
    #[inline]
    pub fn rolling_speed(&self, i: usize, vx: f64, vy: f64, r: f64, sd: f64, cd: f64) -> f64 {
        let (s, c) = if i < 2 { (sd, cd) } else { (0.0, 1.0) };
        (vx - r * self.wy[i]) * c + (vy + r * self.wx[i]) * s
    }

    /// The relative slip wheel i's drive torque asks of its tire, F_x / C_x.
    #[inline]
    pub fn drive_slip(&self, torque_nm: f64) -> f64 {
        torque_nm / self.r_w / self.cx
    }

    /// Forces at state (v_x, v_y, r).
    #[inline]
    pub fn forces(&self, vx: f64, vy: f64, r: f64, u: &ModelInput) -> ModelForces {
        let (sd, cd) = u.delta_rad.sin_cos();
        let (mut fxb_sum, mut fyb_sum, mut mz) = (0.0, 0.0, 0.0);
        for i in 0..4 {
            let vxi = vx - r * self.wy[i];
            let vyi = vy + r * self.wx[i];
            let (s, c) = if i < 2 { (sd, cd) } else { (0.0, 1.0) };
            let v_long = vxi * c + vyi * s;
            let v_lat = -vxi * s + vyi * c;
            let tire = BrushTire::new(self.ca[i], u.mu, u.wheel_load_n[i]);
            let fx0 = u.torque_nm[i] / self.r_w;
            let fy0 = tire.force_tan(v_lat / v_long.abs().max(SPEED_FLOOR_MPS));
            let (fx, fy) = friction_ellipse(fx0, fy0, tire.f_max());
            let fxb = fx * c - fy * s;
            let fyb = fx * s + fy * c;
            fxb_sum += fxb;
            fyb_sum += fyb;
            mz += self.wx[i] * fyb - self.wy[i] * fxb;
        }
        ModelForces {
            ax_mps2: fxb_sum / self.m,
            ay_mps2: fyb_sum / self.m,
            yaw_accel_radps2: mz / self.iz,
        }
    }
}
