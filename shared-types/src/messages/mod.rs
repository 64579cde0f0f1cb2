//! The control messages of one tick: state → steering → chassis demand → wheel torques → CAN.

use iceoryx2::prelude::*;

mod message;
pub use message::{Message, PayloadVisitor, visit_payload};

use crate::SolverStatus;
use crate::header::Header;
use crate::validate::{Limits, ValidationError, range, sym, sym4};
use ddev_vehicle::State;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Vehicle state at tick k: the plant's ground truth (`ddev/plant/vehicle_state`) or the
/// estimator's estimate (`ddev/estimator/vehicle_state`): the one [`State`] under a header.
/// Body-frame velocities at the centre of gravity; pose in the map frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct VehicleState {
    pub header: Header,
    pub state: State,
}

// SAFETY: `Header` is `ZeroCopySend`; `State` is `#[repr(C)]` plain data (f64, arrays of f64
// and two `u8`s: every bit pattern is a value, no pointers, no enums, no bools), so the
// struct is self-contained and `#[repr(C)]` as the trait asks. `State`'s own docs hold it
// to that; `state_layout_is_the_wire_layout` below pins its size.
unsafe impl ZeroCopySend for VehicleState {
    unsafe fn type_name() -> &'static str {
        crate::topics::VEHICLE_STATE.type_name
    }
}

impl VehicleState {
    pub fn validate(&self) -> Result<(), ValidationError> {
        let s = &self.state;
        sym("x_m", s.x_m, Limits::POSITION_M)?;
        sym("y_m", s.y_m, Limits::POSITION_M)?;
        sym("yaw_rad", s.yaw_rad, Limits::POSITION_M)?;
        sym("vx_mps", s.vx_mps, Limits::SPEED_MPS)?;
        sym("vy_mps", s.vy_mps, Limits::SPEED_MPS)?;
        sym("yaw_rate_radps", s.yaw_rate_radps, Limits::YAW_RATE_RADPS)?;
        sym("beta_rad", s.beta_rad, std::f64::consts::PI)?;
        sym(
            "beta_rate_radps",
            s.beta_rate_radps,
            Limits::YAW_RATE_RADPS * 10.0,
        )?;
        sym("ax_mps2", s.ax_mps2, Limits::ACCEL_MPS2)?;
        sym("ay_mps2", s.ay_mps2, Limits::ACCEL_MPS2)?;
        sym("delta_rad", s.delta_rad, Limits::STEER_RAD)?;
        sym4(
            "wheel_speed_radps",
            &s.wheel_speed_radps,
            Limits::WHEEL_SPEED_RADPS,
        )?;
        for fz in s.wheel_load_n {
            range("wheel_load_n", fz, 0.0, 1.0e5)?;
        }
        range("mu", s.mu, 0.0, 2.0)?;
        range("distance_m", s.distance_m, 0.0, 1.0e7)?;
        range("t_s", s.t_s, 0.0, 1.0e7)?;
        if s.validity.0 > 0x0F || s.sensors_lost > 0x1F {
            return Err(ValidationError::Invalid {
                field: "validity",
                reason: "validity bits 0..3, sensors_lost bits 0..4",
            });
        }
        range("vx_std_mps", s.vx_std_mps, 0.0, 1.0e3)?;
        range("beta_std_rad", s.beta_std_rad, 0.0, 1.0e3)?;
        range("yaw_std_rad", s.yaw_std_rad, 0.0, 1.0e3)?;
        range("position_std_m", s.position_std_m, 0.0, 1.0e7)
    }
}

/// Upper layer output (`ddev/ampc/steering_cmd`): front road-wheel angle and what produced it.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.SteeringCmd.v2")]
#[repr(C)]
pub struct SteeringCmd {
    pub header: Header,
    pub delta_rad: f64,
    /// Prediction horizon, weights used this tick (AMPC table or fixed).
    pub np: u32,
    pub iterations: u32,
    pub q_y: f64,
    pub r_delta: f64,
    /// Slack ε of the softened stability constraints.
    pub slack: f64,
    /// Nearest path point (arc length) and the vehicle's offset from the path there.
    pub s_m: f64,
    pub lateral_error_m: f64,
    pub heading_error_rad: f64,
    /// [`SolverStatus`] as u8.
    #[schemars(schema_with = "crate::codes::solver_status")]
    pub status: u8,
    /// 0 = this tick's solution, 1 = next move of the previous plan, 2 = δ held.
    #[schemars(schema_with = "crate::codes::fallback")]
    pub fallback: u8,
    /// 1 when the horizon ran past the end of the path.
    pub path_end: u8,
    #[serde(skip)]
    pub _pad: [u8; 5],
}

impl SteeringCmd {
    pub fn validate(&self) -> Result<(), ValidationError> {
        sym("delta_rad", self.delta_rad, Limits::STEER_RAD)?;
        range("q_y", self.q_y, 0.0, 1.0e9)?;
        range("r_delta", self.r_delta, 0.0, 1.0e9)?;
        range("slack", self.slack, 0.0, 1.0e9)?;
        range("s_m", self.s_m, 0.0, 1.0e7)?;
        sym("lateral_error_m", self.lateral_error_m, Limits::POSITION_M)?;
        sym("heading_error_rad", self.heading_error_rad, 10.0)?;
        status_code("status", self.status)?;
        if self.fallback > 2 {
            return Err(ValidationError::Invalid {
                field: "fallback",
                reason: "0, 1 or 2",
            });
        }
        flag("path_end", self.path_end)
    }
}

/// Lower layer output (`ddev/dyc/chassis_demand`): total drive force and direct yaw moment,
/// with the steering command passed through so the bridge receives one consistent tick.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.ChassisDemand.v1")]
#[repr(C)]
pub struct ChassisDemand {
    pub header: Header,
    pub fx_n: f64,
    pub mz_nm: f64,
    pub delta_rad: f64,
    pub yaw_rate_ref_radps: f64,
    /// |B1·β̇ + B2·β| of eq. 19.
    pub phase_plane: f64,
    /// 1 while DYC intervenes (eq. 19).
    pub dyc_active: u8,
    /// 1 while the steering-failure fallback tracks the path by yaw moment.
    pub steering_fallback: u8,
    #[serde(skip)]
    pub _pad: [u8; 6],
}

impl ChassisDemand {
    pub fn validate(&self) -> Result<(), ValidationError> {
        sym("fx_n", self.fx_n, Limits::FORCE_N)?;
        sym("mz_nm", self.mz_nm, Limits::YAW_MOMENT_NM)?;
        sym("delta_rad", self.delta_rad, Limits::STEER_RAD)?;
        sym(
            "yaw_rate_ref_radps",
            self.yaw_rate_ref_radps,
            Limits::YAW_RATE_RADPS,
        )?;
        range("phase_plane", self.phase_plane, 0.0, 1.0e6)?;
        flag("dyc_active", self.dyc_active)?;
        flag("steering_fallback", self.steering_fallback)
    }
}

/// Allocator output (`ddev/allocator/wheel_torque_cmd`): hub-motor torques and the steering
/// angle, everything the CAN bridge sends this tick.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.WheelTorqueCmd.v1")]
#[repr(C)]
pub struct WheelTorqueCmd {
    pub header: Header,
    /// FL, FR, RL, RR; positive drives forward.
    pub torque_nm: [f64; 4],
    pub delta_rad: f64,
    /// Bit i set = wheel i available to the allocator.
    pub wheel_available_mask: u8,
    /// [`SolverStatus`] of the allocation QP.
    #[schemars(schema_with = "crate::codes::solver_status")]
    pub status: u8,
    #[serde(skip)]
    pub _pad: [u8; 6],
}

impl WheelTorqueCmd {
    pub fn validate(&self) -> Result<(), ValidationError> {
        sym4("torque_nm", &self.torque_nm, Limits::WHEEL_TORQUE_NM)?;
        sym("delta_rad", self.delta_rad, Limits::STEER_RAD)?;
        if self.wheel_available_mask > 0x0F {
            return Err(ValidationError::Invalid {
                field: "wheel_available_mask",
                reason: "only bits 0..3 may be set",
            });
        }
        for (i, t) in self.torque_nm.iter().enumerate() {
            if self.wheel_available_mask & (1 << i) == 0 && *t != 0.0 {
                return Err(ValidationError::Invalid {
                    field: "torque_nm",
                    reason: "non-zero torque on an unavailable wheel",
                });
            }
        }
        status_code("status", self.status)
    }
}

/// What the CAN bridge knows of the actuators from their feedback frames
/// (`ddev/can/actuator_status`, once per tick after the bridge's tick): the allocator
/// re-allocates on the wheels available.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.ActuatorStatus.v1")]
#[repr(C)]
pub struct ActuatorStatus {
    pub header: Header,
    /// Last valid feedback: actual torque, N m, FL, FR, RL, RR.
    pub torque_actual_nm: [f64; 4],
    /// Last valid feedback: wheel speed, rad/s.
    pub wheel_speed_radps: [f64; 4],
    /// Bit i set = wheel i may be driven.
    pub available_mask: u8,
    /// Bit i set = inverter i reported a fault (latched).
    pub motor_fault_mask: u8,
    /// Bit i set = no valid feedback from inverter i for more than the timeout.
    pub motor_silent_mask: u8,
    /// The steering ECU reported a fault (1) or is silent (2), or both (3).
    #[schemars(schema_with = "crate::codes::steering_flags")]
    pub steering_flags: u8,
    #[serde(skip)]
    pub _pad: [u8; 4],
}

impl ActuatorStatus {
    pub fn validate(&self) -> Result<(), ValidationError> {
        sym4(
            "torque_actual_nm",
            &self.torque_actual_nm,
            Limits::WHEEL_TORQUE_NM,
        )?;
        sym4(
            "wheel_speed_radps",
            &self.wheel_speed_radps,
            Limits::WHEEL_SPEED_RADPS,
        )?;
        for (field, m) in [
            ("available_mask", self.available_mask),
            ("motor_fault_mask", self.motor_fault_mask),
            ("motor_silent_mask", self.motor_silent_mask),
        ] {
            if m > 0x0F {
                return Err(ValidationError::Invalid {
                    field,
                    reason: "only bits 0..3 may be set",
                });
            }
        }
        if self.available_mask & (self.motor_fault_mask | self.motor_silent_mask) != 0 {
            return Err(ValidationError::Invalid {
                field: "available_mask",
                reason: "a faulted or silent wheel cannot be available",
            });
        }
        if self.steering_flags > 3 {
            return Err(ValidationError::Invalid {
                field: "steering_flags",
                reason: "only bits 0..1 may be set",
            });
        }
        Ok(())
    }
}

/// The plant's integrator state after tick `header.seq` (`ddev/plant/checkpoint`, kept as
/// the topic's history): a restarted plant process continues from it instead of from t = 0.
/// Simulation only; on the vehicle the vehicle is the plant.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[type_name("ddev.PlantCheckpoint.v1")]
#[repr(C)]
pub struct PlantCheckpoint {
    pub header: Header,
    /// The two-track model's 17 states and its last accelerations (`TwoTrack::snapshot`).
    pub state: [f64; 19],
    /// The commands the actuators held (FL, FR, RL, RR torque, N m; steering, rad).
    pub torque_nm: [f64; 4],
    pub delta_rad: f64,
}

impl Default for PlantCheckpoint {
    fn default() -> Self {
        Self {
            header: Header::default(),
            state: [0.0; 19],
            torque_nm: [0.0; 4],
            delta_rad: 0.0,
        }
    }
}

impl PlantCheckpoint {
    pub fn validate(&self) -> Result<(), ValidationError> {
        if self.state.iter().any(|v| !v.is_finite()) {
            return Err(ValidationError::Invalid {
                field: "state",
                reason: "not finite",
            });
        }
        sym4("torque_nm", &self.torque_nm, Limits::WHEEL_TORQUE_NM)?;
        sym("delta_rad", self.delta_rad, Limits::STEER_RAD)
    }
}

/// A classic CAN frame on the virtual bus (`ddev/can/<bus>`).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.CanFrame.v1")]
#[repr(C)]
pub struct CanFrame {
    pub header: Header,
    /// 11-bit standard or 29-bit extended identifier.
    pub id: u32,
    /// Data length code, 0..=8.
    pub len: u8,
    /// 1 = extended (29-bit) identifier.
    pub extended: u8,
    #[serde(skip)]
    pub _pad: [u8; 2],
    pub data: [u8; 8],
}

impl CanFrame {
    pub fn validate(&self) -> Result<(), ValidationError> {
        if self.len > 8 {
            return Err(ValidationError::Invalid {
                field: "len",
                reason: "classic CAN carries at most 8 bytes",
            });
        }
        flag("extended", self.extended)?;
        let max_id = if self.extended == 1 {
            0x1FFF_FFFF
        } else {
            0x7FF
        };
        if self.id > max_id {
            return Err(ValidationError::Invalid {
                field: "id",
                reason: "identifier wider than its format",
            });
        }
        Ok(())
    }
    /// The payload bytes actually carried.
    pub fn payload(&self) -> &[u8] {
        &self.data[..usize::from(self.len.min(8))]
    }
}

pub(crate) fn flag(field: &'static str, v: u8) -> Result<(), ValidationError> {
    if v > 1 {
        return Err(ValidationError::Invalid {
            field,
            reason: "flag must be 0 or 1",
        });
    }
    Ok(())
}

fn status_code(field: &'static str, v: u8) -> Result<(), ValidationError> {
    SolverStatus::from_u8(v)
        .map(|_| ())
        .ok_or(ValidationError::Invalid {
            field,
            reason: "unknown solver status code",
        })
}

#[cfg(test)]
mod tests;
