//! The plant: a nonlinear two-track vehicle with hub motors and a steering actuator
//! ([`two_track`]), road friction ([`friction`]), scenarios ([`scenario`]), open-loop
//! input profiles ([`open_loop`]) and the vehicle's side of a control tick, the model with
//! its ECUs and sensors ([`vehicle_side`]). Pure and deterministic; time is passed in.

pub mod open_loop;
pub mod scenario;
pub mod sensors;
pub mod two_track;
pub mod vehicle_model;
pub mod vehicle_side;

pub use ddev_vehicle::friction::{self, Friction};
pub use scenario::{FaultKind, FaultSpec, PlantSpec, Scenario, Wheel};
pub use sensors::{SensorFault, SensorFaultKind, SensorKind, SensorModel, SensorSpec};
pub use two_track::{Commands, PlantOutputs, SNAPSHOT_LEN, TwoTrack, WheelOutputs};
pub use vehicle_model::{ExternalPlant, VehicleModel};
pub use vehicle_side::{VehicleSide, VehicleTick};

use ddev_vehicle::{State, VehicleParams};

/// Default integration step, s (RK4 at 1 ms).
pub const DEFAULT_DT_S: f64 = 0.001;

/// A plant snapshot with a non-finite value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("plant snapshot holds a non-finite value")]
pub struct BadSnapshot;

/// The plant of one run: the two-track model on a road, integrated at a fixed step.
#[derive(Debug, Clone)]
pub struct Plant {
    model: TwoTrack,
    friction: Friction,
    dt: f64,
}

impl Plant {
    pub fn new(params: &VehicleParams, friction: Friction, init: &State, dt: f64) -> Self {
        Self {
            model: TwoTrack::new(params, init),
            friction,
            dt,
        }
    }

    /// The plant a scenario describes, at the default step.
    pub fn for_scenario(params: &VehicleParams, scenario: &Scenario) -> Self {
        Self::new(
            params,
            scenario.friction.clone(),
            &scenario.initial_state(),
            DEFAULT_DT_S,
        )
    }

    /// Integrate `steps` fixed steps with the commands held (zero-order hold).
    ///
    /// On an x86-64 CPU with AVX2 the same code runs compiled for AVX2 (three-operand
    /// instructions, wider lanes): the results are bit for bit those of the baseline build,
    /// since neither build fuses a multiply into an add (a test compares the two).
    pub fn advance(&mut self, u: &Commands, steps: usize) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { self.advance_avx2(u, steps) };
            return;
        }
        self.advance_baseline(u, steps);
    }

    /// [`Plant::advance`] compiled for the target's baseline instruction set.
    #[inline(always)]
    fn advance_baseline(&mut self, u: &Commands, steps: usize) {
        for _ in 0..steps {
            let mu = self.friction.wheel_mu(self.model.distance_m());
            self.model.step(u, &mu, self.dt);
        }
    }

    /// [`Plant::advance`] compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn advance_avx2(&mut self, u: &Commands, steps: usize) {
        self.advance_baseline(u, steps);
    }

    /// [`Plant::advance`] on the baseline build whatever the CPU (to compare the two).
    #[doc(hidden)]
    pub fn advance_on_baseline(&mut self, u: &Commands, steps: usize) {
        self.advance_baseline(u, steps);
    }

    /// Number of integration steps in `period_s` (at least one).
    pub fn steps_per(&self, period_s: f64) -> usize {
        ((period_s / self.dt).round() as usize).max(1)
    }

    /// Outputs at the current instant, with `u` the commands about to act.
    pub fn outputs(&self, u: &Commands) -> PlantOutputs {
        let mu = self.friction.wheel_mu(self.model.distance_m());
        self.model.outputs(u, &mu)
    }

    pub fn time_s(&self) -> f64 {
        self.model.time_s()
    }

    /// The integrator state (see [`TwoTrack::snapshot`]).
    pub fn snapshot(&self) -> [f64; two_track::SNAPSHOT_LEN] {
        self.model.snapshot()
    }

    /// Continue from a snapshot; refused (nothing changed) when it holds a non-finite value.
    pub fn restore(&mut self, s: &[f64; two_track::SNAPSHOT_LEN]) -> Result<(), BadSnapshot> {
        if s.iter().any(|v| !v.is_finite()) {
            return Err(BadSnapshot);
        }
        self.model.restore(s);
        Ok(())
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The angle free-castoring front wheels take now ([`TwoTrack::castor_angle_rad`]).
    pub fn castor_angle_rad(&self) -> f64 {
        self.model.castor_angle_rad()
    }

    /// The steering angle the actuator follows over the next tick: what the steering ECU
    /// decoded, or, when the actuator has lost its torque (`free`), the castor angle.
    pub fn steering_target_rad(&self, decoded_rad: f64, free: bool) -> f64 {
        if free {
            self.castor_angle_rad()
        } else {
            decoded_rad
        }
    }

    pub fn model(&self) -> &TwoTrack {
        &self.model
    }

    pub fn friction(&self) -> &Friction {
        &self.friction
    }
}

/// The plant's state trace, one line per control tick, in shortest round-trip formatting (so
/// that two runs can be compared byte for byte): the in-process and multi-process runs both
/// write it. Its state columns come from [`ddev_vehicle::columns`].
pub mod trace {
    use std::fmt::Write;

    use ddev_vehicle::columns::{
        DELTA_RAD, StateColumn, T_S, VX_MPS, VY_MPS, X_M, Y_M, YAW_RAD, YAW_RATE_RADPS,
    };

    use crate::PlantOutputs;

    /// The state's columns of the trace, in file order; the motors' actual torques follow.
    const STATE: [StateColumn; 8] = [
        T_S,
        X_M,
        Y_M,
        YAW_RAD,
        VX_MPS,
        VY_MPS,
        YAW_RATE_RADPS,
        DELTA_RAD,
    ];
    const TORQUES: [&str; 4] = [
        "torque_fl_nm",
        "torque_fr_nm",
        "torque_rl_nm",
        "torque_rr_nm",
    ];

    /// The header line (without its line end).
    pub fn header() -> String {
        let names: Vec<&str> = STATE.iter().map(|c| c.name).chain(TORQUES).collect();
        names.join(",")
    }

    /// The line of `o` (without its line end).
    pub fn row(o: &PlantOutputs) -> String {
        let mut out = String::new();
        write_row(o, &mut out);
        out
    }

    /// [`row`] appended to `out`.
    pub fn write_row(o: &PlantOutputs, out: &mut String) {
        for (i, c) in STATE.iter().enumerate() {
            let sep = if i == 0 { "" } else { "," };
            // writing to a String cannot fail
            let _ = write!(out, "{sep}{}", (c.get)(&o.state));
        }
        for t in o.wheels.motor_torque_nm {
            let _ = write!(out, ",{t}");
        }
    }
}
