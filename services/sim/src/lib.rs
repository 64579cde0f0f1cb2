//! The closed loop in one process (`ddev sim`, `ddev compare`, `ddev explain`): the plant and
//! the AMPC, DYC and allocator cores composed directly, in lockstep at the configured rates.
//!
//! One control tick k (every `control_period_s`): read the plant's state; AMPC → δ_f;
//! DYC → [F_x, M_z]; allocator → four torques; the CAN bridge's safety rules and DBC
//! encoding (alive counter, CRC); the emulated inverters and steering ECU decode the frames;
//! hold what they decoded over the plant's RK4 steps to tick k + 1 (zero-order hold, as the
//! multi-process lockstep run does), so both see the bus's quantisation.
//!
//! The ECUs' feedback frames of tick k (actual torque, wheel speed, fault) go to the bridge's
//! [`FeedbackMonitor`] at tick k; the wheels it finds available are the allocator's at tick
//! k + 1 (in the multi-process run the bridge publishes them after the allocator's tick k),
//! and the bridge itself zeroes an unavailable wheel at once.
//!
//! The controllers read a [`State`]: the plant's ground truth, or (state source `estimator`)
//! what the estimator makes of the simulated sensors ([`SensorModel`]) and the inverters'
//! torque feedback of tick k − 1. Every metric is taken on the ground truth.

pub mod metrics;
pub mod stack;

use ddev_allocator::{AllocationStatus, AllocatorConfig};
use ddev_ampc::{Ampc, AmpcOutput, MpcConfig};
use ddev_can::{
    ActuatorStatus, BridgeCommand, BridgeConfig, BridgeFile, BridgeTx, Ecus, FeedbackMonitor,
    SensorCodec, SensorEcus, SensorGateway, VehicleCodec, wheel_mask, wheel_speeds_sent,
};
use ddev_dyc::{DycConfig, DycOutput};
use ddev_estimator::friction::{FrictionEstimate, FrictionEstimator};
use ddev_estimator::{Estimator, EstimatorConfig};
use ddev_gnss::{GnssConfig, GnssLine};
use ddev_plant::{Commands, Friction, Plant, PlantOutputs, Scenario, SensorModel, VehicleModel};
use ddev_vehicle::{Path, SensorLink, State, StateSource, VehicleParams};

pub use ddev_plant::ExternalPlant;
pub use metrics::{EstimationErrors, FrictionErrors, Summary, SummaryBuilder, cone_score};
pub use stack::{ActuatorView, ControlStack, StackConfig, StackOutput};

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

/// A plant that is not what the controllers assume (issue 19's robustness table): its mass,
/// yaw inertia and cornering stiffnesses scaled, and the road μ the controllers are told.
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
    /// starts at the μ they are told and is used once confident (issue 19's friction-aware
    /// AMPC and DYC).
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

/// Why a simulation could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("AMPC: {0}")]
    Ampc(#[from] ddev_ampc::BuildError),
    #[error("DYC: {0}")]
    Dyc(#[from] ddev_dyc::BuildError),
    #[error("control period {0} s: allowed (0.001, 0.1] and a multiple of the plant step")]
    Period(f64),
    #[error("CAN layout: {0}")]
    Can(#[from] ddev_can::DbcLoadError),
    #[error("{0}")]
    ExternalPlant(&'static str),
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

/// One row of the time series, at tick k.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SimRow {
    pub tick: u64,
    pub plant: PlantOutputs,
    pub ampc: AmpcOutput,
    pub dyc: DycOutput,
    pub torque_nm: [f64; 4],
    pub allocation: AllocationStatus,
    pub target_speed_mps: f64,
    /// Wheels the allocator could use (bit i = wheel i, FL, FR, RL, RR).
    pub available_mask: u8,
    /// The CAN bridge held the safe state (zero torque, steering held) this tick.
    pub bridge_safe_state: bool,
    /// The vehicle's nearest path point (the reference position).
    pub x_ref_m: f64,
    pub y_ref_m: f64,
    /// The true lateral offset from the path (the AMPC's own is on its input state).
    pub lateral_error_m: f64,
    /// What the estimator made of the sensors (state source `estimator`).
    pub estimate: Option<State>,
    /// The road μ the controllers used (told, or the friction filter's).
    pub mu_used: f64,
    /// What the friction filter made of the road (mismatch `estimate_mu`).
    pub friction: Option<FrictionEstimate>,
}

impl SimRow {
    /// φ̇ − φ̇_ref (eq. 24 reference).
    pub fn yaw_rate_error_radps(&self) -> f64 {
        self.plant.state.yaw_rate_radps - self.dyc.yaw_rate_ref_radps
    }
}

/// A closed-loop run.
#[derive(Debug)]
pub struct Simulation {
    setup: SimSetup,
    plant: VehicleModel,
    /// The road as the scenario describes it (the μ the controllers are told).
    road: Friction,
    controllers: ControlStack,
    bus_tx: BridgeTx,
    ecus: Ecus,
    feedback: FeedbackMonitor,
    actuators: ActuatorStatus,
    steps_per_tick: usize,
    tick: u64,
    commands: Commands,
    estimation: Option<(SensorModel, Estimator)>,
    /// The road-friction filter (mismatch `estimate_mu`).
    friction: Option<FrictionEstimator>,
    /// The sensors' side of the bus and the bridge's gateway (sensor link `bus`).
    /// The sensors over the bus (the DBC) and the GNSS over its serial line (NMEA).
    sensor_bus: Option<(SensorEcus, SensorGateway, GnssLine)>,
    truth: TruePathError,
    /// What the controllers read at the last tick.
    controller_input: (State, ActuatorView),
    /// Why an external plant ended the run.
    failure: Option<String>,
}

/// The vehicle's true lateral offset from the path, tick by tick (on estimated state the
/// AMPC's own offset is the estimate's).
#[derive(Debug, Clone)]
pub struct TruePathError {
    path: Path,
    s_hint: Option<f64>,
}

impl TruePathError {
    pub fn new(path: Path) -> Self {
        Self { path, s_hint: None }
    }

    /// The offset of the true position (x, y), m (positive: left of the path).
    pub fn lateral_error_m(&mut self, x_m: f64, y_m: f64) -> f64 {
        let proj = self.path.project(x_m, y_m, self.s_hint);
        self.s_hint = Some(proj.point.s);
        proj.lateral_error_m
    }
}

impl Simulation {
    /// Build the loop. The MPC's wall-clock time limit is switched off: a lockstep run is a
    /// pure function of its inputs, whatever the machine's load (the iteration cap stays).
    pub fn new(setup: SimSetup) -> Result<Self, SimError> {
        let path = setup.scenario.build_path();
        Self::with_path(setup, path)
    }

    /// [`Simulation::new`] on a path already built from `setup.scenario.path` (a study that
    /// runs one road many times, as `ddev tune-ampc`, builds it once; building it is most
    /// of a short run's set-up).
    pub fn with_path(setup: SimSetup, path: Path) -> Result<Self, SimError> {
        if setup.scenario.plant.fmu.is_some() {
            return Err(SimError::ExternalPlant(
                "the scenario's [plant] is an FMU: `ddev sim` loads it; this command runs our \
                 two-track plant only",
            ));
        }
        let plant =
            Plant::for_scenario(&setup.mismatch.plant_params(&setup.params), &setup.scenario);
        Self::build(setup, path, VehicleModel::Native(plant))
    }

    /// The loop around an external vehicle model (a vehicle FMU) instead of our plant; the
    /// scenario's road, faults and sensors apply as they do to ours. Refused with a plant
    /// mismatch or a steering-free fault (both need our model).
    pub fn with_external_plant(
        setup: SimSetup,
        plant: Box<dyn ExternalPlant>,
    ) -> Result<Self, SimError> {
        if setup.mismatch != Mismatch::default() {
            return Err(SimError::ExternalPlant(
                "a plant mismatch scales our two-track model, not an external plant",
            ));
        }
        if setup
            .scenario
            .faults
            .iter()
            .any(|f| f.kind.steering() == Some(ddev_vehicle::SteeringFailure::Free))
        {
            return Err(SimError::ExternalPlant(
                "a steering-free fault castors our model's front wheels; an external plant has \
                 no castor model",
            ));
        }
        let path = setup.scenario.build_path();
        Self::build(setup, path, VehicleModel::External(plant))
    }

    fn build(mut setup: SimSetup, path: Path, plant: VehicleModel) -> Result<Self, SimError> {
        setup.mpc.time_limit_fraction = 0.0;
        let p = setup.control_period_s;
        let dt = match &plant {
            VehicleModel::Native(n) => n.dt(),
            VehicleModel::External(_) => p,
        };
        let steps = (p / dt).round();
        if !(0.001..=0.1).contains(&p) || (steps * dt - p).abs() > 1e-9 {
            return Err(SimError::Period(p));
        }
        let estimation = (setup.state_source == StateSource::Estimator).then(|| {
            (
                setup.scenario.sensor_model(p),
                Estimator::new(&setup.params, setup.estimator, p),
            )
        });
        let friction = setup.mismatch.estimate_mu.then(|| {
            let road_mu = setup.scenario.friction.nominal_mu(0.0);
            FrictionEstimator::new(
                &setup.params,
                setup.estimator.friction,
                setup.mismatch.mu_told(road_mu),
            )
        });
        let controllers = ControlStack::for_setup(&setup, path.clone())?;
        let codec = VehicleCodec::ddev()?;
        let bus_tx = BridgeTx::new(
            BridgeConfig::new(&setup.params, &setup.bridge, p),
            codec.clone(),
        );
        let ecus = Ecus::new(codec.clone(), setup.bridge.ecu_timeout_ticks);
        let sensor_bus = match (&estimation, setup.sensor_link) {
            (Some(_), SensorLink::Bus) => Some((
                SensorEcus::new(SensorCodec::ddev()?, p),
                SensorGateway::new(
                    codec.clone(),
                    SensorCodec::ddev()?,
                    setup.bridge.feedback_timeout_ticks,
                ),
                GnssLine::new(&GnssConfig::default()),
            )),
            _ => None,
        };
        let feedback = FeedbackMonitor::new(codec, setup.bridge.feedback_timeout_ticks);
        Ok(Self {
            road: setup.scenario.friction.clone(),
            setup,
            plant,
            controllers,
            bus_tx,
            ecus,
            feedback,
            actuators: ActuatorStatus::default(),
            steps_per_tick: steps as usize,
            tick: 0,
            commands: Commands::default(),
            estimation,
            friction,
            sensor_bus,
            truth: TruePathError::new(path),
            controller_input: (State::default(), ActuatorView::default()),
            failure: None,
        })
    }

    pub fn setup(&self) -> &SimSetup {
        &self.setup
    }

    pub fn ampc(&self) -> &Ampc {
        self.controllers.ampc()
    }

    /// What the controllers read at the last tick: the state (the plant's ground truth with
    /// the μ they are told, or the estimate) and the actuators' status.
    pub fn controller_input(&self) -> &(State, ActuatorView) {
        &self.controller_input
    }

    /// The commands the plant holds until the next tick (what the ECUs decoded at the last
    /// tick; the steering's target).
    pub fn commands(&self) -> &Commands {
        &self.commands
    }

    /// The estimator, when it is the state source.
    pub fn estimator(&self) -> Option<&Estimator> {
        self.estimation.as_ref().map(|(_, e)| e)
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.plant.time_s()
    }

    /// Number of ticks in the scenario's duration.
    pub fn ticks(&self) -> u64 {
        (self.setup.scenario.duration_s / self.setup.control_period_s).round() as u64
    }

    /// One control tick: compute the commands from the current state, then advance the plant
    /// to the next tick. Returns the row of this tick.
    pub fn step(&mut self) -> SimRow {
        let o = self.plant.outputs(&self.commands);
        self.ecus
            .set_faults(self.setup.scenario.faults_at(o.state.t_s));
        let mut sampled = self
            .estimation
            .as_mut()
            .map(|(sensors, _)| sensors.sample(&o));
        // over the bus the inverters send the wheel-speed sensors' reading (else the truth)
        let on_bus = sampled.as_ref().filter(|_| self.sensor_bus.is_some());
        let omega = wheel_speeds_sent(on_bus, o.state.wheel_speed_radps);
        let feedback = self
            .ecus
            .feedback(o.wheels.motor_torque_nm, omega, o.state.delta_rad);
        if let (Some(f), Some((sensors, gateway, gnss))) = (&mut sampled, &mut self.sensor_bus) {
            // the plant's header of the tick: the GNSS line's lockstep marker
            let ns = ddev_can::sensors::header_time_ns(f.t_s);
            *f = ddev_can::sensors::over_the_bus(sensors, gateway, f, &feedback, true);
            f.gnss = gnss.carry(f.gnss.as_ref(), self.tick, ns);
        }
        let mismatch = self.setup.mismatch;
        let mut mu = mismatch.mu_told(self.road.nominal_mu(o.state.distance_m));
        let friction = &self.road;
        let felt = self.friction.as_ref();
        let estimate = self.estimation.as_mut().map(|(_, estimator)| {
            let mut frame = sampled.unwrap_or_default();
            // the inverters' feedback of tick k − 1 (none before the first)
            frame.torque_nm = (self.tick > 0).then_some(self.actuators.torque_actual_nm);
            // the road's μ where the estimate says the car is (as the estimator node does),
            // or the friction filter's once confident
            let told = mismatch.mu_told(friction.nominal_mu(estimator.distance_m()));
            estimator.step(&frame, felt.map_or(told, |f| f.used(told)))
        });
        let mut s = estimate.unwrap_or_else(|| o.ground_truth(mu));
        // the road as felt: the inverters' torques of tick k − 1 drove this state
        let torque = self.actuators.torque_actual_nm;
        let period = self.setup.control_period_s;
        let friction = self
            .friction
            .as_mut()
            .map(|f| f.step(&s, torque, mu, period));
        if let Some(f) = &friction {
            (s.mu, mu) = (f.mu_used, f.mu_used);
        }
        // the bridge's status after tick k − 1 (the allocator's wheels, the steering's health)
        let view = ActuatorView {
            available: self.actuators.available,
            steering_failed: self.actuators.steering_failed(),
        };
        self.controller_input = (s, view);
        let StackOutput {
            ampc,
            target_speed_mps,
            dyc,
            allocation: alloc,
        } = self.controllers.step(&s, mu, view);
        let available_mask = wheel_mask(&self.actuators.available);
        self.actuators = self.feedback.receive(feedback.iter().flatten());
        self.bus_tx.follow_feedback(&self.actuators);
        let cmd = BridgeCommand {
            seq: self.tick + 1,
            torque_nm: alloc.torque_nm,
            delta_rad: ampc.delta_rad,
        };
        let (sent, frames) = self.bus_tx.send(Some(&cmd), self.actuators.available);
        let (torque_nm, delta_rad) = self.ecus.receive(&frames);
        self.commands = Commands {
            torque_nm,
            delta_rad: self
                .plant
                .steering_target_rad(delta_rad, self.ecus.steering_is_free()),
        };
        let nearest = self.controllers.ampc().path().at(ampc.s_m);
        let lateral_error_m = match estimate {
            Some(_) => self.truth.lateral_error_m(o.state.x_m, o.state.y_m),
            None => ampc.lateral_error_m,
        };
        let row = SimRow {
            tick: self.tick,
            plant: o,
            ampc,
            dyc,
            torque_nm: alloc.torque_nm,
            allocation: alloc.status,
            target_speed_mps,
            available_mask,
            bridge_safe_state: sent.safe_state,
            x_ref_m: nearest.x,
            y_ref_m: nearest.y,
            lateral_error_m,
            estimate,
            mu_used: mu,
            friction,
        };
        if let Err(e) = self.plant.advance(
            &self.commands,
            self.steps_per_tick,
            self.setup.control_period_s,
        ) {
            let t_s = self.tick as f64 * self.setup.control_period_s;
            self.failure = Some(format!("plant at t = {t_s:.2} s: {e}"));
        }
        self.tick += 1;
        row
    }

    /// Why an external plant ended the run early (None: it ran, or runs, to its end).
    pub fn failure(&self) -> Option<&str> {
        self.failure.as_deref()
    }

    /// Run the scenario to its end (or an external plant's failure), handing every row to
    /// `on_row`.
    pub fn run(&mut self, mut on_row: impl FnMut(&SimRow)) -> Summary {
        let mut summary = SummaryBuilder::new(self.setup.control_period_s);
        for _ in 0..self.ticks() {
            let row = self.step();
            summary.add(&row);
            on_row(&row);
            if self.failure.is_some() {
                break;
            }
        }
        summary.finish()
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
