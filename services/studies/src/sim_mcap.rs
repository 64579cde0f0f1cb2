//! `ddev sim --out DIR`'s MCAP recording, beside its CSV: what the in-process loop computed,
//! on the channels and wire types of `ddev run`'s recording — the plant's state, the
//! estimate (on the estimated state), the AMPC's, the DYC's and the allocator's commands and
//! the derived `ddev/tracking` — one message per tick at its simulated time, with the run's
//! variant as `ddev.run` metadata. The CAN frames, the sensors and Health exist only between
//! processes: they are in `ddev run`'s recording.

use std::path::Path;

use ddev_sim::{SimRow, SimSetup};
use ddev_types::{
    CHASSIS_DEMAND, ESTIMATED_STATE, Header, Message, STEERING_CMD, TopicInfo, VEHICLE_STATE,
    VehicleState, WHEEL_TORQUE_CMD,
};

use ddev_record::derived::{self, TRACKING, TRACKING_TYPE};
use ddev_record::mcap_out::{McapOut, schema_json};

/// Write `rows` to `path`; the recording's line for the summary, or its error.
pub fn write(
    path: &Path,
    setup: &SimSetup,
    rows: &[SimRow],
    label: &str,
) -> Result<String, String> {
    let mut out = McapOut::create(path);
    let gates = setup.scenario.path.gates();
    for r in rows {
        let k = r.tick;
        let s = &r.plant.state;
        let t_ns = (s.t_s * 1e9).round() as u64;
        let header = Header::new(k, t_ns);
        let mu = setup.scenario.friction.nominal_mu(s.distance_m);
        put(
            &mut out,
            &VEHICLE_STATE,
            &ddev_plant_node::convert::to_wire(k, &r.plant, mu),
        );
        if let Some(e) = r.estimate {
            put(&mut out, &ESTIMATED_STATE, &VehicleState::new(header, e));
        }
        put(
            &mut out,
            &STEERING_CMD,
            &ddev_ampc_node::convert::to_wire(header, &r.ampc),
        );
        let demand = ddev_dyc_node::convert::to_wire(header, &r.dyc, r.ampc.delta_rad);
        put(&mut out, &CHASSIS_DEMAND, &demand);
        let status = r.allocation.solver_status();
        let (t, delta, mask) = (r.torque_nm, r.ampc.delta_rad, r.available_mask);
        let torque = ddev_allocator_node::convert::to_wire(header, t, delta, mask, status);
        put(&mut out, &WHEEL_TORQUE_CMD, &torque);
        let tracking = derived::tracking(r, gates.as_ref().map(|g| &g[..]));
        if let Some(ch) =
            out.channel_named(TRACKING, TRACKING_TYPE, schema_json::<derived::Tracking>)
        {
            out.write_json(ch, k, t_ns, &tracking);
        }
    }
    let identity = [
        ("clock", "in-process (ddev sim)".to_string()),
        ("variant", label.to_string()),
        ("scenario", setup.scenario.name.clone()),
        ("ddev_version", env!("CARGO_PKG_VERSION").to_string()),
    ];
    out.identity(&identity);
    out.finish();
    out.describe("  mcap ")
}

/// A wire message on its topic's channel, at its header's time.
fn put<T: Message>(out: &mut McapOut, topic: &TopicInfo, m: &T) {
    let h = m.header();
    if let Some(ch) = out.channel_named(topic.name, topic.type_name, schema_json::<T>) {
        out.write_json(ch, h.seq, h.sim_time_ns, m);
    }
}
