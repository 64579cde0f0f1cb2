//! The estimator's [`Stage`]: the IMU triggers a tick; wheel speeds, steering angle and GNSS
//! of the same tick are taken beside it if they came, the inverters' torque feedback from the
//! bridge's status of tick k − 1.

use ddev_estimator::{Estimator, EstimatorConfig, Sensor};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RuntimeError, Stage, Sub};
use ddev_stack::RunSpec;
use ddev_types::{
    ACTUATOR_STATUS, ActuatorStatus, ESTIMATED_STATE, GNSS, GnssFix, Header, IMU, ImuSample,
    NodeId, STEERING_ANGLE, Stamp, SteeringAngle, Topic, VehicleState, WHEEL_SPEED, WheelSpeeds,
};
use ddev_vehicle::Mission;
use ddev_vehicle::config::load_toml;

pub struct EstimatorStage {
    est: Estimator,
    mission: Mission,
    wheels: Sub<WheelSpeeds>,
    steering: Sub<SteeringAngle>,
    gnss: Sub<GnssFix>,
    actuators: Sub<ActuatorStatus>,
    out: Pub<VehicleState>,
    /// The last tick stepped, and the torque feedback last received.
    last_k: Option<u64>,
    /// The time of the last GNSS fix used.
    last_fix_s: Option<f64>,
    torque: Option<[f64; 4]>,
}

impl EstimatorStage {
    /// The GNSS fix delivered at tick `k`. The GNSS ingest in realtime counts its fixes,
    /// not the ticks: there the newest fix not yet used.
    fn gnss_fix(
        &mut self,
        mon: &mut Monitor,
        spec: &RunSpec,
        k: u64,
    ) -> Result<Option<GnssFix>, RuntimeError> {
        let g = match spec.lockstep() || !spec.sensors_over_bus() {
            true => mon.side_optional(&self.gnss, k)?,
            false => mon
                .side_latest(&self.gnss, k)?
                .filter(|g| self.last_fix_s.is_none_or(|l| g.measured_s > l)),
        };
        if let Some(g) = &g {
            self.last_fix_s = Some(g.measured_s);
        }
        Ok(g)
    }
}

impl Stage for EstimatorStage {
    const NODE: NodeId = NodeId::Estimator;
    // the trace has no estimator stamps: the state's "published" stamp becomes the
    // estimator's, so the per-hop latency downstream reads as with the plant's state
    const RECEIVED: Stamp = Stamp::StatePublished;
    type Trigger = ImuSample;
    type Spec = RunSpec;

    fn trigger(spec: &RunSpec) -> Topic<Self::Trigger> {
        spec.sensor_topic(&IMU)
    }

    fn open(spec: &RunSpec, node: &ddev_runtime::IoxNode) -> Result<Self, RuntimeError> {
        let cfg_path = spec.estimator.as_ref().ok_or_else(|| RuntimeError::Node {
            name: NodeId::Estimator.name().into(),
            reason: "run spec: no estimator config (estimator = FILE)".into(),
        })?;
        let cfg: EstimatorConfig = load_toml(cfg_path)?;
        Ok(Self {
            est: Estimator::new(&spec.vehicle_params()?, cfg, spec.period_s()),
            mission: Mission::load(&spec.scenario)?,
            wheels: Sub::open(node, &spec.sensor_topic(&WHEEL_SPEED))?,
            steering: Sub::open(node, &spec.sensor_topic(&STEERING_ANGLE))?,
            gnss: Sub::open(node, &spec.sensor_topic(&GNSS))?,
            actuators: Sub::open(node, &ACTUATOR_STATUS)?,
            out: Pub::open(node, &ESTIMATED_STATE)?,
            last_k: None,
            last_fix_s: None,
            torque: None,
        })
    }

    fn wait_for_readers(&self, spec: &RunSpec) -> Result<(), RuntimeError> {
        let n = spec.subscribers_of(&ESTIMATED_STATE);
        self.out.wait_for_subscribers(n, LOCKSTEP_TIMEOUT)
    }

    fn tick(
        &mut self,
        mon: &mut Monitor,
        spec: &RunSpec,
        input: Input<ImuSample>,
    ) -> Result<Flow, RuntimeError> {
        // without the IMU (realtime: it fell silent) the newest wheel speeds set the tick
        let mut w = None;
        let (mut header, t_s, imu) = match input {
            Input::Sample(i) => (i.header, i.t_s, Some(i)),
            Input::Missed if !spec.lockstep() => match mon.side_latest(&self.wheels, 0)? {
                Some(ws) if self.last_k.is_none_or(|l| ws.header.seq > l) => {
                    w = Some(ws);
                    let h = Header::new(ws.header.seq, ws.header.sim_time_ns);
                    (h, ws.header.sim_time_ns as f64 * 1e-9, None)
                }
                _ => return Ok(Flow::Continue),
            },
            Input::Missed => return Ok(Flow::Continue),
        };
        let k = header.seq;
        if k > 0
            && let Some(a) = mon.side_latest(&self.actuators, k - 1)?
        {
            self.torque = Some(a.torque_actual_nm);
        }
        if w.is_none() {
            w = mon.side_optional(&self.wheels, k)?;
        }
        let s = mon.side_optional(&self.steering, k)?;
        let g = self.gnss_fix(mon, spec, k)?;
        let (imu, w, s, g) = (imu.as_ref(), w.as_ref(), s.as_ref(), g.as_ref());
        let frame = ddev_types::sensors::frame_from_wire(t_s, imu, w, s, g, self.torque);
        let mu = self.mission.friction.nominal_mu(self.est.distance_m());
        let e = self.est.step(&frame, mu);
        header.trace.stamp(Stamp::StatePublished, monotonic_ns());
        self.out.send(VehicleState::new(header, e))?;
        mon.publish_health(&header)?;
        self.last_k = Some(k);
        Ok(spec.flow_after(k))
    }

    /// Per sensor: rejected, gated, lost ticks; then the speed restarts and slipping wheels.
    fn finish(self, _mon: &mut Monitor, _spec: &RunSpec) -> Vec<(String, u64)> {
        let c = self.est.counters();
        Sensor::ALL
            .iter()
            .flat_map(|s| {
                let (n, i) = (s.name(), *s as usize);
                [
                    (format!("{n}_rejected"), c.rejected[i]),
                    (format!("{n}_gated"), c.gated[i]),
                    (format!("{n}_lost_ticks"), c.lost_ticks[i]),
                ]
            })
            .chain([
                ("speed_restarts".to_string(), c.speed_restarts),
                ("wheels_slipping".to_string(), c.wheels_slipping),
            ])
            .collect()
    }
}
