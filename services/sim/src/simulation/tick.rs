//! One control tick of the [`Simulation`], in the order the processes of a multi-process run
//! act: the vehicle's side (`VehicleSide::sense`: the plant's outputs, the sensors and the
//! ECUs' feedback); the state the controllers read; the controllers; the CAN bridge's side
//! (`BridgeSide::tick`); the vehicle's side again (`VehicleSide::actuate`: the ECUs decode,
//! the plant integrates to the next tick). The plant and bridge nodes step the same two
//! pieces. Nothing here allocates but the message of an external plant that failed.

use ddev_can::{BridgeCommand, BridgeOutput, FeedbackFrames, wheel_mask};
use ddev_estimator::friction::FrictionEstimate;
use ddev_plant::VehicleTick;
use ddev_vehicle::{SensorFrame, State};

use super::Simulation;
use crate::{ActuatorView, SimRow, StackOutput};

impl Simulation {
    /// One control tick: compute the commands from the current state, then advance the plant
    /// to the next tick. Returns the row of this tick.
    pub fn step(&mut self) -> SimRow {
        let v = self.vehicle.sense();
        let o = v.plant;
        let sampled = self.sense(&v);
        let mut mu = self
            .setup
            .mismatch
            .mu_told(self.road.nominal_mu(o.state.distance_m));
        let estimate = self.estimate(sampled);
        let mut s = estimate.unwrap_or_else(|| o.ground_truth(mu));
        let friction = self.filter_friction(&mut s, &mut mu);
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
        let sent = self.actuate(&v.feedback, alloc.torque_nm, ampc.delta_rad);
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
        self.tick += 1;
        row
    }

    /// The sensors' reading of the vehicle's tick `v` (state source `estimator`); with the
    /// sensors over the bus, the reading as the bridge's gateway decodes it and the GNSS fix
    /// as its serial line carries it.
    fn sense(&mut self, v: &VehicleTick) -> Option<SensorFrame> {
        let mut sampled = v.reading;
        if let (Some(f), Some((gateway, gnss))) = (&mut sampled, &mut self.sensor_bus) {
            // the plant's header of the tick: the GNSS line's lockstep marker
            let ns = ddev_can::sensors::header_time_ns(f.t_s);
            *f = ddev_can::sensors::over_the_bus(gateway, f, &v.feedback, &v.sensor_frames);
            f.gnss = gnss.carry(f.gnss.as_ref(), self.tick, ns);
        }
        sampled
    }

    /// The estimator's state from the sensors' reading (None: the state source is the
    /// plant), with the inverters' torque feedback of tick k − 1.
    fn estimate(&mut self, sampled: Option<SensorFrame>) -> Option<State> {
        let mismatch = self.setup.mismatch;
        let friction = &self.road;
        let felt = self.friction.as_ref();
        self.estimator.as_mut().map(|estimator| {
            let mut frame = sampled.unwrap_or_default();
            // the inverters' feedback of tick k − 1 (none before the first)
            frame.torque_nm = (self.tick > 0).then_some(self.actuators.torque_actual_nm);
            // the road's μ where the estimate says the car is (as the estimator node does),
            // or the friction filter's once confident
            let told = mismatch.mu_told(friction.nominal_mu(estimator.distance_m()));
            estimator.step(&frame, felt.map_or(told, |f| f.used(told)))
        })
    }

    /// The friction filter's step on the state `s` (mismatch `estimate_mu`); once it has a
    /// μ, the controllers use it, in `s` and in `mu`.
    fn filter_friction(&mut self, s: &mut State, mu: &mut f64) -> Option<FrictionEstimate> {
        // the road as felt: the inverters' torques of tick k − 1 drove this state
        let torque = self.actuators.torque_actual_nm;
        let period = self.setup.control_period_s;
        let friction = self
            .friction
            .as_mut()
            .map(|f| f.step(s, torque, *mu, period));
        if let Some(f) = &friction {
            (s.mu, *mu) = (f.mu_used, f.mu_used);
        }
        friction
    }

    /// The bridge takes this tick's feedback, then the commands (its safety rules, the DBC);
    /// the ECUs decode the frames into what the plant holds until the next tick, and the
    /// plant is integrated to it. An external plant's failure ends the run.
    fn actuate(
        &mut self,
        feedback: &FeedbackFrames,
        torque_nm: [f64; 4],
        delta_rad: f64,
    ) -> BridgeOutput {
        let cmd = BridgeCommand {
            seq: self.tick + 1,
            torque_nm,
            delta_rad,
        };
        let tick = self.bridge.tick(feedback.iter().flatten(), Some(&cmd));
        self.actuators = tick.status;
        if let Err(e) = self.vehicle.actuate(&tick.frames) {
            let t_s = self.tick as f64 * self.setup.control_period_s;
            self.failure = Some(format!("plant at t = {t_s:.2} s: {e}"));
        }
        tick.out
    }
}
