//! The controllers of one control tick, composed once: AMPC → δ_f; DYC and speed loop →
//! [F_x, M_z] (eqs. 19–29); allocation QP → four wheel torques (eqs. 30–33). `ddev sim`
//! closes the loop around it with our plant, the controller FMU (`ddev export-fmu`) with
//! whatever simulator drives it.

use ddev_allocator::{Allocation, AllocationInput, Allocator, AllocatorConfig};
use ddev_ampc::{Ampc, AmpcOutput, MpcConfig};
use ddev_dyc::{Dyc, DycConfig, DycInput, DycOutput, PathErrors};
use ddev_vehicle::{Path, SpeedProfile, State, VehicleParams};

/// What the controllers read at a tick besides the state: what the CAN bridge knows of the
/// actuators after the previous tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorView {
    /// Wheels the allocator may use (FL, FR, RL, RR).
    pub available: [bool; 4],
    /// The steering ECU reports a failure (the DYC's fallback tracks the path by M_z).
    pub steering_failed: bool,
}

impl Default for ActuatorView {
    fn default() -> Self {
        Self {
            available: [true; 4],
            steering_failed: false,
        }
    }
}

/// The commands of one tick and what produced them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StackOutput {
    pub ampc: AmpcOutput,
    /// The speed target the speed loop followed.
    pub target_speed_mps: f64,
    pub dyc: DycOutput,
    pub allocation: Allocation,
}

/// AMPC, DYC and allocator cores, stepped in the order the nodes run them.
#[derive(Debug)]
pub struct ControlStack {
    ampc: Ampc,
    dyc: Dyc,
    allocator: Allocator,
    speed: SpeedProfile,
    period_s: f64,
    dyc_enabled: bool,
}

/// The controllers' configuration.
#[derive(Debug, Clone)]
pub struct StackConfig {
    pub params: VehicleParams,
    pub mpc: MpcConfig,
    pub dyc: DycConfig,
    pub allocator: AllocatorConfig,
    /// The path the AMPC tracks and the speed profile the speed loop follows.
    pub path: Path,
    pub speed: SpeedProfile,
    /// Whether the direct yaw moment acts (`--dyc`).
    pub dyc_enabled: bool,
    /// Control tick, s.
    pub period_s: f64,
}

impl ControlStack {
    pub fn new(c: StackConfig) -> Result<Self, crate::SimError> {
        Ok(Self {
            ampc: Ampc::new(&c.params, c.mpc, c.path, c.period_s)?,
            dyc: Dyc::new(&c.params, c.dyc, c.period_s)?,
            allocator: Allocator::new(&c.params, c.allocator),
            speed: c.speed,
            period_s: c.period_s,
            dyc_enabled: c.dyc_enabled,
        })
    }

    pub fn ampc(&self) -> &Ampc {
        &self.ampc
    }

    pub fn ampc_mut(&mut self) -> &mut Ampc {
        &mut self.ampc
    }

    /// One tick on state `s`; `mu` is the road μ the allocator's friction limits use.
    pub fn step(&mut self, s: &State, mu: f64, actuators: ActuatorView) -> StackOutput {
        let ampc = self.ampc.step_on(s, s.validity.steering_ok());
        let dyc_in = DycInput::from_state(s, &self.speed, self.period_s, self.dyc_enabled)
            .with_steering(
                actuators.steering_failed,
                PathErrors::new(ampc.lateral_error_m, ampc.heading_error_rad),
            );
        let dyc = self.dyc.step_on(&dyc_in, s.validity.speed_ok());
        let request = AllocationInput::from_demand(
            &self.allocator,
            [dyc.fx_n, dyc.mz_nm],
            s,
            mu,
            actuators.available,
        );
        StackOutput {
            ampc,
            target_speed_mps: dyc_in.target_speed_mps,
            dyc,
            allocation: self.allocator.allocate(&request),
        }
    }
}
