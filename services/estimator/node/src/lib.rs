//! The estimator process: the sensors of tick k in (the IMU is the trigger; wheel speeds,
//! steering angle and GNSS beside it; the inverters' torque feedback from the bridge's
//! actuator status of tick k − 1), the estimated vehicle state k out
//! (`ddev/estimator/vehicle_state`), which the controllers read with
//! `state_source = "estimator"`. In real time a silent IMU is a deadline miss; the estimator
//! then steps on the other sensors alone (the estimate degrades, its flags say so).
//!
//! Sensor values are checked by the estimator core (counted per sensor: rejected, gated,
//! lost), not at the port: a NaN reading is the estimator's to reject and report.

use ddev_estimator::{Estimator, EstimatorConfig, Sensor};
use ddev_plant::Scenario;
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, Sub, create_node};
use ddev_types::{
    ACTUATOR_STATUS, ActuatorStatus, ESTIMATED_STATE, GNSS, GnssFix, Header, IMU, ImuSample,
    STEERING_ANGLE, Stamp, SteeringAngle, VehicleState, WHEEL_SPEED, WheelSpeeds,
};

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let params = vehicle(spec)?;
    let scenario: Scenario = load(&spec.scenario)?;
    let cfg_path = spec
        .estimator
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("run spec: no estimator config (estimator = FILE)"))?;
    let cfg: EstimatorConfig = load(cfg_path)?;
    let mut est = Estimator::new(&params, cfg, spec.period_s());
    let node = create_node("estimator", &spec.prefix)?;
    let imu = Sub::<ImuSample>::open(&node, &IMU)?;
    let wheels = Sub::<WheelSpeeds>::open(&node, &WHEEL_SPEED)?;
    let steering = Sub::<SteeringAngle>::open(&node, &STEERING_ANGLE)?;
    let gnss = Sub::<GnssFix>::open(&node, &GNSS)?;
    let actuators = Sub::<ActuatorStatus>::open(&node, &ACTUATOR_STATUS)?;
    let out = Pub::<VehicleState>::open(&node, &ESTIMATED_STATE)?;
    let mut mon = Monitor::open(&node, "estimator", spec)?;
    ddev_runtime::ready("estimator");
    out.wait_for_subscribers(spec.subscribers_of(&ESTIMATED_STATE), LOCKSTEP_TIMEOUT)?;
    // the last tick stepped, and the torque feedback last received
    let mut last_k = None;
    let mut torque = None;
    // the trace has no estimator stages: the state's "published" stamp becomes the
    // estimator's, so the per-hop latency downstream reads as with the plant's state
    mon.run(&imu, Stamp::StatePublished, |mon, input| {
        // without the IMU (realtime: it fell silent) the newest wheel speeds set the tick
        let mut w = None;
        let (header, t_s, sample) = match input {
            Input::Sample(i) => (i.header, i.t_s, Some(i)),
            Input::Missed if !spec.lockstep() => match mon.side_latest(&wheels, 0)? {
                Some(ws) if last_k.is_none_or(|l| ws.header.seq > l) => {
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
            && let Some(a) = mon.side_latest(&actuators, k - 1)?
        {
            torque = Some(a.torque_actual_nm);
        }
        if w.is_none() {
            w = mon.side_optional(&wheels, k)?;
        }
        let s = mon.side_optional(&steering, k)?;
        let g = mon.side_optional(&gnss, k)?;
        let frame = ddev_types::sensors::frame_from_wire(
            t_s,
            sample.as_ref(),
            w.as_ref(),
            s.as_ref(),
            g.as_ref(),
            torque,
        );
        let mu = scenario.friction.nominal_mu(est.distance_m());
        let e = est.step(&frame, mu);
        let mut header = header;
        header.trace.stamp(Stamp::StatePublished, monotonic_ns());
        out.send(VehicleState::from_state(header, &e))?;
        mon.publish_health(&header)?;
        last_k = Some(k);
        Ok(spec.flow_after(k))
    })?;
    let c = est.counters();
    let mut report = Vec::with_capacity(16);
    for s in Sensor::ALL {
        let i = s as usize;
        report.push((s.name(), c.rejected[i], c.gated[i], c.lost_ticks[i]));
    }
    let named: Vec<(String, u64)> = report
        .iter()
        .flat_map(|(n, r, g, l)| {
            [
                (format!("{n}_rejected"), *r),
                (format!("{n}_gated"), *g),
                (format!("{n}_lost_ticks"), *l),
            ]
        })
        .chain([
            ("speed_restarts".to_string(), c.speed_restarts),
            ("wheels_slipping".to_string(), c.wheels_slipping),
        ])
        .collect();
    let refs: Vec<(&str, u64)> = named.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    mon.report(&refs);
    Ok(())
}
