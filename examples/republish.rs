//! A stage's relay over iceoryx2 with ddev-runtime's typed ports: a "plant" node publishes
//! three `VehicleState` samples on `ddev/plant/vehicle_state`, a "relay" node takes each by
//! its tick (Sub) and publishes it again on `ddev/estimator/vehicle_state` (Pub), where a
//! third subscriber reads it. Its iceoryx2 files live in a run folder of its own, removed
//! at the end, under a prefix of its own.
//!
//! Run: `cargo run -p ddev-examples --example republish`

use std::time::Duration;

use ddev_runtime::ports::root::RunFolder;
use ddev_runtime::{EventKind, Pub, Sub, create_node_in};
use ddev_types::{ESTIMATED_STATE, Header, VEHICLE_STATE, VehicleState};

fn main() -> anyhow::Result<()> {
    // declared first, dropped last: after every node and port of the run
    let folder = RunFolder::new()?;
    let prefix = format!("ddev_example_{}_", std::process::id());
    let node = |name| create_node_in(name, &prefix, EventKind::Socket, folder.path());
    let (plant, relay) = (node("example_plant")?, node("example_relay")?);

    // subscribers first: a topic keeps no history for a late subscriber
    let state_out = Pub::<VehicleState>::open(&plant, &VEHICLE_STATE)?;
    let state_in = Sub::<VehicleState>::open(&relay, &VEHICLE_STATE)?;
    let relayed_out = Pub::<VehicleState>::open(&relay, &ESTIMATED_STATE)?;
    let relayed_in = Sub::<VehicleState>::open(&plant, &ESTIMATED_STATE)?;
    println!("iceoryx2 root {}, prefix {prefix}", folder.path().display());
    println!("relay: {} -> {}", VEHICLE_STATE.name, ESTIMATED_STATE.name);

    let timeout = Duration::from_millis(200);
    for k in 1..=3u64 {
        let t_s = k as f64 * 0.01;
        let mut state = ddev_vehicle::State::at(20.0 * t_s, 0.0, 0.0, 20.0, 0.0, 0.0);
        state.t_s = t_s;
        state_out.send(VehicleState::new(Header::new(k, k * 10_000_000), state))?;

        // the stage: the sample of tick k in, the same sample out on its own topic
        let Some(sample) = state_in.take_seq(k, timeout)? else {
            anyhow::bail!("tick {k}: no sample on {}", VEHICLE_STATE.name);
        };
        let readers = relayed_out.send(sample)?;

        let Some(got) = relayed_in.take_seq(k, timeout)? else {
            anyhow::bail!("tick {k}: nothing relayed on {}", ESTIMATED_STATE.name);
        };
        let s = got.state;
        println!(
            "tick {k}: relayed x = {:.2} m, v_x = {:.1} m/s, t = {:.2} s to {readers} reader",
            s.x_m, s.vx_mps, s.t_s
        );
    }

    drop((state_out, state_in, relayed_out, relayed_in));
    drop((plant, relay));
    let root = folder.path().to_path_buf();
    drop(folder);
    println!("removed {} (exists: {})", root.display(), root.exists());
    Ok(())
}
