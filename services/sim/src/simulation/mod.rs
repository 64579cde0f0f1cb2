//! [`Simulation`]: the closed loop built from a [`SimSetup`] and run tick by tick (the
//! tick itself is in `tick`).

mod tick;

use ddev_ampc::Ampc;
use ddev_can::{
    ActuatorStatus, BridgeConfig, BridgeSide, Ecus, SensorCodec, SensorEcus, SensorGateway,
    VehicleCodec,
};
use ddev_estimator::Estimator;
use ddev_estimator::friction::FrictionEstimator;
use ddev_gnss::{GnssConfig, GnssLine};
use ddev_plant::{Commands, Friction, Plant, VehicleModel, VehicleSide};
use ddev_vehicle::{Path, SensorLink, State, StateSource};

use crate::{
    ActuatorView, ControlStack, ExternalPlant, Mismatch, SimError, SimRow, SimSetup, Summary,
    SummaryBuilder, TruePathError,
};

/// A closed-loop run.
#[derive(Debug)]
pub struct Simulation {
    setup: SimSetup,
    /// The plant, its ECUs and sensors: the plant process's half of the bus.
    vehicle: VehicleSide,
    /// The road as the scenario describes it (the μ the controllers are told).
    road: Friction,
    controllers: ControlStack,
    /// The CAN bridge: the bridge process's half of the bus.
    bridge: BridgeSide,
    /// The bridge's view of the actuators after the last tick.
    actuators: ActuatorStatus,
    tick: u64,
    estimator: Option<Estimator>,
    /// The road-friction filter (mismatch `estimate_mu`).
    friction: Option<FrictionEstimator>,
    /// Sensor link `bus`: the bridge's gateway (the DBC), and the GNSS over its serial line
    /// (NMEA).
    sensor_bus: Option<(SensorGateway, GnssLine)>,
    truth: TruePathError,
    /// What the controllers read at the last tick.
    controller_input: (State, ActuatorView),
    /// Why an external plant ended the run.
    failure: Option<String>,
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
        let estimator = (setup.state_source == StateSource::Estimator)
            .then(|| Estimator::new(&setup.params, setup.estimator, p));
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
        let ecus = Ecus::new(codec.clone(), setup.bridge.ecu_timeout_ticks);
        let mut vehicle = VehicleSide::new(plant, ecus, &setup.scenario.faults, p);
        let mut sensor_bus = None;
        if estimator.is_some() {
            let on_bus = match setup.sensor_link {
                SensorLink::Bus => {
                    sensor_bus = Some((
                        SensorGateway::new(
                            codec.clone(),
                            SensorCodec::ddev()?,
                            setup.bridge.feedback_timeout_ticks,
                        ),
                        GnssLine::new(&GnssConfig::default()),
                    ));
                    Some(SensorEcus::new(SensorCodec::ddev()?, p))
                }
                _ => None,
            };
            vehicle = vehicle.with_sensors(setup.scenario.sensor_model(p), on_bus, true);
        }
        let bridge = BridgeSide::new(
            BridgeConfig::new(&setup.params, &setup.bridge, p),
            codec,
            setup.bridge.feedback_timeout_ticks,
        );
        Ok(Self {
            road: setup.scenario.friction.clone(),
            setup,
            vehicle,
            controllers,
            bridge,
            actuators: ActuatorStatus::default(),
            tick: 0,
            estimator,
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
        self.vehicle.commands()
    }

    /// The estimator, when it is the state source.
    pub fn estimator(&self) -> Option<&Estimator> {
        self.estimator.as_ref()
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.vehicle.model().time_s()
    }

    /// Number of ticks in the scenario's duration.
    pub fn ticks(&self) -> u64 {
        (self.setup.scenario.duration_s / self.setup.control_period_s).round() as u64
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
