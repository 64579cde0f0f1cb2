//! Validation shared by every message: finite and within a physical range.

/// Why a message was rejected. `field` names the offending field.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ValidationError {
    #[error("{field} is not finite")]
    NotFinite { field: &'static str },
    #[error("{field} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        field: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("{field}: {reason}")]
    Invalid {
        field: &'static str,
        reason: &'static str,
    },
}

/// Physical plausibility bounds used by `validate()`. They are wide on purpose: they catch
/// garbage (NaN, Inf, unit errors, bit flips), not controller limits, which each core enforces.
#[derive(Debug, Clone, Copy)]
pub struct Limits;

impl Limits {
    /// |speed| of a road vehicle, m/s (≈ 360 km/h).
    pub const SPEED_MPS: f64 = 100.0;
    /// |yaw rate|, rad/s.
    pub const YAW_RATE_RADPS: f64 = 10.0;
    /// |acceleration|, m/s².
    pub const ACCEL_MPS2: f64 = 100.0;
    /// |road-wheel steering angle|, rad.
    pub const STEER_RAD: f64 = 1.0;
    /// |steering rate|, rad/s.
    pub const STEER_RATE_RADPS: f64 = 10.0;
    /// |position| in the map frame, m.
    pub const POSITION_M: f64 = 1.0e6;
    /// |wheel torque|, N m.
    pub const WHEEL_TORQUE_NM: f64 = 5000.0;
    /// |total longitudinal force|, N.
    pub const FORCE_N: f64 = 1.0e5;
    /// |yaw moment|, N m.
    pub const YAW_MOMENT_NM: f64 = 1.0e5;
    /// |wheel spin rate|, rad/s.
    pub const WHEEL_SPEED_RADPS: f64 = 1000.0;
}

/// `Ok` when `value` is finite and inside `[-limit, limit]`.
pub fn sym(field: &'static str, value: f64, limit: f64) -> Result<(), ValidationError> {
    range(field, value, -limit, limit)
}

/// `Ok` when `value` is finite and inside `[min, max]`.
pub fn range(field: &'static str, value: f64, min: f64, max: f64) -> Result<(), ValidationError> {
    if !value.is_finite() {
        return Err(ValidationError::NotFinite { field });
    }
    if value < min || value > max {
        return Err(ValidationError::OutOfRange {
            field,
            value,
            min,
            max,
        });
    }
    Ok(())
}

/// Every element of a per-wheel array inside `[-limit, limit]`.
pub(crate) fn sym4(
    field: &'static str,
    values: &[f64; 4],
    limit: f64,
) -> Result<(), ValidationError> {
    values.iter().try_for_each(|v| sym(field, *v, limit))
}
