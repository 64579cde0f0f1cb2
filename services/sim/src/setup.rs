//! What a closed-loop run is made of ([`SimSetup`]), how its plant may differ from the
//! controllers' model ([`Mismatch`]), and the controllers a set-up builds.

use ddev_allocator::AllocatorConfig;
use ddev_ampc::MpcConfig;
use ddev_can::BridgeFile;
use ddev_dyc::DycConfig;
use ddev_estimator::EstimatorConfig;
use ddev_plant::Scenario;
use ddev_vehicle::{Path, SensorLink, StateSource, VehicleParams};

use crate::{ControlStack, SimError, StackConfig};

/// Everything a closed-loop run is made of.
#[derive(Debug, Clone)]
pub struct SimSetup {
    pub params: VehicleParams,
    pub scenario: Scenario,
    pub mpc: MpcConfig,
    pub dyc: DycConfig,
    pub allocator: AllocatorConfig,
    /// The CAN bridge's limits (configs/can/bridge.toml).
    pub bridge: BridgeFile,
    /// Whether the direct yaw moment acts (`--dyc`).
    pub dyc_enabled: bool,
    /// Control tick, s (every stage).
    pub control_period_s: f64,
    /// Fault injection: every n-th AMPC QP ends at its iteration limit (0 = off).
    pub solver_fault_every: u64,
    /// Ground truth or the estimator (`--state`).
    pub state_source: StateSource,
    /// On estimated state: the sensors over the bus (as on the vehicle) or direct.
    pub sensor_link: SensorLink,
    /// configs/controllers/estimator.toml.
    pub estimator: EstimatorConfig,
    /// How the plant differs from the controllers' model (a robustness study; default: not).
    pub mismatch: Mismatch,
}

/// A plant that is not what the controllers assume (the robustness study of `ddev compare`):
/// its mass, yaw inertia and cornering stiffnesses scaled, and the road μ the controllers
/// are told.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Mismatch {
    /// The plant's mass, yaw inertia and (both axles') cornering stiffness as multiples of
    /// the controllers' (None: 1).
    pub mass_scale: Option<f64>,
    pub yaw_inertia_scale: Option<f64>,
    pub cornering_scale: Option<f64>,
    /// The road μ the controllers assume (None: the road's own, a perfect μ estimate).
    pub assumed_mu: Option<f64>,
    /// The controllers' μ from the friction filter ([`ddev_estimator::friction`]), which
    /// starts at the μ they are told and is used once confident (the friction-aware AMPC
    /// and DYC).
    pub estimate_mu: bool,
}

impl Mismatch {
    /// The plant's vehicle: the controllers' `params` with the scales applied.
    pub fn plant_params(&self, params: &VehicleParams) -> VehicleParams {
        let mut p = params.clone();
        p.chassis.mass_kg *= self.mass_scale.unwrap_or(1.0);
        p.chassis.yaw_inertia_kg_m2 *= self.yaw_inertia_scale.unwrap_or(1.0);
        let c = self.cornering_scale.unwrap_or(1.0);
        p.tire.cornering_stiffness_front_n_per_rad *= c;
        p.tire.cornering_stiffness_rear_n_per_rad *= c;
        p
    }

    /// The μ the controllers get where the road has `road_mu`.
    pub fn mu_told(&self, road_mu: f64) -> f64 {
        self.assumed_mu.unwrap_or(road_mu)
    }
}

impl ControlStack {
    /// The controllers of a set-up on `path` (its scenario's road), the MPC's wall-clock limit
    /// off (a lockstep run is a pure function of its inputs), the set-up's solver fault on.
    pub fn for_setup(setup: &SimSetup, path: Path) -> Result<Self, SimError> {
        let mut mpc = setup.mpc.clone();
        mpc.time_limit_fraction = 0.0;
        let mut controllers = ControlStack::new(StackConfig {
            params: setup.params.clone(),
            mpc,
            dyc: setup.dyc,
            allocator: setup.allocator,
            path,
            speed: setup.scenario.speed.clone(),
            dyc_enabled: setup.dyc_enabled,
            period_s: setup.control_period_s,
        })?;
        controllers
            .ampc_mut()
            .inject_solver_fault_every(setup.solver_fault_every);
        Ok(controllers)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mismatch_scales_the_plants_vehicle_only_where_it_says() {
        let p = VehicleParams::paper().unwrap();
        assert_eq!(Mismatch::default().plant_params(&p), p);
        let m = Mismatch {
            mass_scale: Some(1.2),
            cornering_scale: Some(0.8),
            assumed_mu: Some(0.6),
            ..Default::default()
        };
        let q = m.plant_params(&p);
        assert_eq!(q.chassis.mass_kg, p.chassis.mass_kg * 1.2);
        assert_eq!(q.chassis.yaw_inertia_kg_m2, p.chassis.yaw_inertia_kg_m2);
        assert_eq!(
            q.tire.cornering_stiffness_rear_n_per_rad,
            p.tire.cornering_stiffness_rear_n_per_rad * 0.8
        );
        assert_eq!(m.mu_told(0.45), 0.6);
        assert_eq!(Mismatch::default().mu_told(0.45), 0.45);
    }
}
