//! The plant process (simulation): publishes vehicle state k, waits for the CAN frames of
//! tick k, decodes them as the emulated inverters and steering ECU would, and integrates to
//! k + 1 (lockstep). Writes its state trace.

use std::io::Write;

use ddev_can::{BridgeFile, Ecus, Frame, VehicleCodec};
use ddev_plant::{Commands, Plant, PlantOutputs, Scenario, trace};
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{LOCKSTEP_TIMEOUT, Pub, RunSpec, Sub, create_node};
use ddev_types::{CAN_BUS, CanFrame, Header, RECORDED, VEHICLE_STATE, VehicleState};

fn state(k: u64, o: &PlantOutputs, mu: f64) -> VehicleState {
    VehicleState {
        header: Header::new(k, (o.t_s * 1e9).round() as u64),
        x_m: o.x_m,
        y_m: o.y_m,
        yaw_rad: o.yaw_rad,
        vx_mps: o.vx_mps,
        vy_mps: o.vy_mps,
        yaw_rate_radps: o.yaw_rate_radps,
        beta_rad: o.beta_rad,
        beta_rate_radps: o.beta_rate_radps,
        ax_mps2: o.ax_mps2,
        ay_mps2: o.ay_mps2,
        delta_rad: o.delta_rad,
        wheel_speed_radps: o.wheel_speed_radps,
        wheel_load_n: o.wheel_load_n,
        mu,
        distance_m: o.distance_m,
        time_s: o.t_s,
    }
}

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    let params = vehicle(spec)?;
    let scenario: Scenario = load(&spec.scenario)?;
    let bridge: BridgeFile = load(&spec.bridge)?;
    let mut plant = Plant::for_scenario(&params, &scenario);
    let mut ecus = Ecus::new(VehicleCodec::ddev()?, bridge.ecu_timeout_ticks);
    let steps = plant.steps_per(spec.period_s());
    let node = create_node("plant", &spec.prefix)?;
    let out = Pub::<VehicleState>::open(&node, &VEHICLE_STATE)?;
    let bus = Sub::<CanFrame>::open(&node, &CAN_BUS)?;
    let recorded = if spec.recorder {
        Some(Sub::<Header>::open(&node, &RECORDED)?)
    } else {
        None
    };
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&spec.plant_csv)?);
    writeln!(csv, "{}", trace::HEADER)?;
    ddev_runtime::ready("plant");
    // the three controllers read the state
    out.wait_for_subscribers(spec.subscribers(3), LOCKSTEP_TIMEOUT)?;
    let mut commands = Commands::default();
    let mut frames: Vec<Frame> = Vec::with_capacity(8);
    for k in 0..spec.ticks {
        let o = plant.outputs(&commands);
        writeln!(csv, "{}", trace::row(&o))?;
        out.send(state(k, &o, plant.friction().nominal_mu(o.distance_m)))?;
        frames.clear();
        let start = std::time::Instant::now();
        while frames.len() < 5 {
            bus.drain(|f| {
                if f.header.seq == k && !frames.iter().any(|g| g.id == f.id) {
                    frames.push(Frame {
                        id: f.id,
                        extended: f.extended == 1,
                        data: f.data,
                    });
                }
            })?;
            if frames.len() < 5 {
                anyhow::ensure!(
                    start.elapsed() < LOCKSTEP_TIMEOUT,
                    "tick {k}: {} of 5 CAN frames",
                    frames.len()
                );
                bus.wait(std::time::Duration::from_millis(5))?;
            }
        }
        if let Some(r) = &recorded {
            r.wait_for(LOCKSTEP_TIMEOUT, |h| h.seq == k)?;
        }
        let (torque_nm, delta_rad) = ecus.receive(&frames);
        commands = Commands {
            torque_nm,
            delta_rad,
        };
        plant.advance(&commands, steps);
    }
    csv.flush()?;
    Ok(())
}
