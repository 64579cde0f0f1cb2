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
    STEERING_ANGLE, Stage, SteeringAngle, VehicleState, WHEEL_SPEED, WheelSpeeds,
};

/// Wire ↔ core, in one place (the plant sends what the sensor model reads; `ddev run`'s
/// recorder reads the estimate back).
pub mod convert {
    use ddev_estimator::Estimate;
    use ddev_types::{GnssFix, Header, ImuSample, SteeringAngle, VehicleState, WheelSpeeds};
    use ddev_vehicle::Validity;
    use ddev_vehicle::sensors::{
        GnssReading, ImuReading, SensorFrame, SteeringReading, WheelSpeedReading,
    };

    /// The sensor messages of one tick (the IMU's always, `fresh = 0` when it sent nothing).
    #[derive(Debug, Clone, Copy)]
    pub struct SensorMessages {
        pub imu: ImuSample,
        pub wheels: Option<WheelSpeeds>,
        pub steering: Option<SteeringAngle>,
        pub gnss: Option<GnssFix>,
    }

    pub fn sensors_to_wire(header: Header, f: &SensorFrame) -> SensorMessages {
        let i = f.imu.unwrap_or_default();
        SensorMessages {
            imu: ImuSample {
                header,
                t_s: f.t_s,
                ax_mps2: i.ax_mps2,
                ay_mps2: i.ay_mps2,
                yaw_rate_radps: i.yaw_rate_radps,
                fresh: u8::from(f.imu.is_some()),
                _pad: [0; 7],
            },
            wheels: f.wheels.map(|w| WheelSpeeds {
                header,
                omega_radps: w.omega_radps,
            }),
            steering: f.steering.map(|s| SteeringAngle {
                header,
                delta_rad: s.delta_rad,
            }),
            gnss: f.gnss.map(|g| GnssFix {
                header,
                measured_s: g.measured_s,
                x_m: g.x_m,
                y_m: g.y_m,
                heading_rad: g.heading_rad,
                speed_mps: g.speed_mps,
            }),
        }
    }

    /// The frame the estimator steps on, from what arrived of tick `t_s`.
    pub fn frame_from_wire(
        t_s: f64,
        imu: Option<&ImuSample>,
        wheels: Option<&WheelSpeeds>,
        steering: Option<&SteeringAngle>,
        gnss: Option<&GnssFix>,
        torque_nm: Option<[f64; 4]>,
    ) -> SensorFrame {
        SensorFrame {
            t_s,
            imu: imu.filter(|i| i.fresh == 1).map(|i| ImuReading {
                ax_mps2: i.ax_mps2,
                ay_mps2: i.ay_mps2,
                yaw_rate_radps: i.yaw_rate_radps,
            }),
            wheels: wheels.map(|w| WheelSpeedReading {
                omega_radps: w.omega_radps,
            }),
            steering: steering.map(|s| SteeringReading {
                delta_rad: s.delta_rad,
            }),
            gnss: gnss.map(|g| GnssReading {
                measured_s: g.measured_s,
                x_m: g.x_m,
                y_m: g.y_m,
                heading_rad: g.heading_rad,
                speed_mps: g.speed_mps,
            }),
            torque_nm,
        }
    }

    pub fn to_wire(header: Header, e: &Estimate) -> VehicleState {
        VehicleState {
            header,
            x_m: e.x_m,
            y_m: e.y_m,
            yaw_rad: e.yaw_rad,
            vx_mps: e.vx_mps,
            vy_mps: e.vy_mps,
            yaw_rate_radps: e.yaw_rate_radps,
            beta_rad: e.beta_rad,
            beta_rate_radps: e.beta_rate_radps,
            ax_mps2: e.ax_mps2,
            ay_mps2: e.ay_mps2,
            delta_rad: e.delta_rad,
            wheel_speed_radps: e.wheel_speed_radps,
            wheel_load_n: e.wheel_load_n,
            mu: e.mu,
            distance_m: e.distance_m,
            time_s: e.t_s,
            validity: e.validity.0,
            sensors_lost: e.sensors_lost,
            _pad: [0; 6],
            vx_std_mps: e.vx_std_mps,
            beta_std_rad: e.beta_std_rad,
            yaw_std_rad: e.yaw_std_rad,
            position_std_m: e.position_std_m,
        }
    }

    /// A state off the wire as the controllers read it (the plant's, or an estimate).
    pub fn from_wire(s: &VehicleState) -> Estimate {
        Estimate {
            t_s: s.time_s,
            x_m: s.x_m,
            y_m: s.y_m,
            yaw_rad: s.yaw_rad,
            vx_mps: s.vx_mps,
            vy_mps: s.vy_mps,
            yaw_rate_radps: s.yaw_rate_radps,
            beta_rad: s.beta_rad,
            beta_rate_radps: s.beta_rate_radps,
            ax_mps2: s.ax_mps2,
            ay_mps2: s.ay_mps2,
            delta_rad: s.delta_rad,
            wheel_speed_radps: s.wheel_speed_radps,
            wheel_load_n: s.wheel_load_n,
            mu: s.mu,
            distance_m: s.distance_m,
            validity: Validity(s.validity),
            sensors_lost: s.sensors_lost,
            vx_std_mps: s.vx_std_mps,
            beta_std_rad: s.beta_std_rad,
            yaw_std_rad: s.yaw_std_rad,
            position_std_m: s.position_std_m,
        }
    }
}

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
    out.wait_for_subscribers(spec.subscribers(3), LOCKSTEP_TIMEOUT)?;
    // the last tick stepped, and the torque feedback last received
    let mut last_k = None;
    let mut torque = None;
    // the trace has no estimator stages: the state's "published" stamp becomes the
    // estimator's, so the per-hop latency downstream reads as with the plant's state
    mon.run(&imu, Stage::StatePublished, |mon, input| {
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
        let frame = convert::frame_from_wire(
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
        header.trace.stamp(Stage::StatePublished, monotonic_ns());
        out.send(convert::to_wire(header, &e))?;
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
