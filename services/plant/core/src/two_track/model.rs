//! The model's constants, derived once from the vehicle's parameters, and what holds over
//! one RK4 step: the loads, the tires on the road, the clamped commands, the angles' anchors.

use ddev_vehicle::VehicleParams;
use ddev_vehicle::params::LoadTransfer;
use ddev_vehicle::tire::{BrushTires, four};

use super::Commands;
use super::sin_cos::SinCos;

/// Constants of the model, derived once from [`VehicleParams`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Model {
    pub(super) m: f64,
    /// Wheel positions from the CG (x forward, y left), FL FR RL RR.
    pub(super) wx: [f64; 4],
    pub(super) wy: [f64; 4],
    pub(super) loads: LoadTransfer,
    pub(super) ca: [f64; 4],
    pub(super) cx: f64,
    pub(super) r_w: f64,
    pub(super) j_w: f64,
    pub(super) inv_j_w: f64,
    pub(super) slip_floor: f64,
    pub(super) inv_slip_floor: f64,
    pub(super) t_max: f64,
    pub(super) inv_tau_m: f64,
    pub(super) delta_max: f64,
    pub(super) rate_max: f64,
    pub(super) inv_tau_s: f64,
    pub(super) inv_m: f64,
    pub(super) inv_iz: f64,
    pub(super) drag: f64,
    pub(super) c_rr: f64,
}

/// Lower bound on the wheel's longitudinal speed when forming tan α, m/s.
pub(super) const SLIP_ANGLE_SPEED_FLOOR: f64 = 0.5;

impl Model {
    pub(super) fn new(p: &VehicleParams) -> Self {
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
    pub(super) fn wheel_loads(&self, ax: f64, ay: f64) -> [f64; 4] {
        self.loads.loads_n(ax, ay, 0.0)
    }
}

/// What holds over one RK4 step: the loads and the tires on the road (μ and F_z), the
/// clamped commands, and the anchors of the yaw and road-wheel angles.
#[derive(Debug, Clone, Copy)]
pub(super) struct StepFrame {
    pub(super) fz: [f64; 4],
    pub(super) tires: BrushTires,
    /// c_rr · ΣF_z, the rolling resistance at full speed.
    pub(super) rolling_n: f64,
    /// The commands held, clamped to the actuators' ranges.
    pub(super) torque_cmd: [f64; 4],
    pub(super) delta_cmd: f64,
    pub(super) yaw: SinCos,
    pub(super) delta: SinCos,
}

impl Model {
    /// The frame of a step with wheel friction `mu`, loads `fz` and the angles' anchors.
    #[inline(always)]
    pub(super) fn frame(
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
    pub(super) fn steer_rate(&self, f: &StepFrame, delta: f64) -> f64 {
        ((f.delta_cmd - delta) * self.inv_tau_s).clamp(-self.rate_max, self.rate_max)
    }
}
