//! The channels the recorder derives each tick, for the MCAP file and the live view:
//! - `ddev/latency`: the tick's per-hop latency (the hops of [`ddev_stack::latency::HOPS`],
//!   µs) from the stamps the stages wrote into the trace the bridge's Health carries, so a
//!   plot shows where a late tick spent its time;
//! - `ddev/tracking`: what a path-tracking plot wants in one message — the pose beside the
//!   reference point, the true lateral error, the yaw rate beside its reference (eq. 24), β,
//!   and on an ISO 3888 course the gate's lane boundaries where the vehicle is in a gate.

use std::collections::BTreeMap;

use ddev_stack::latency::HOPS;
use ddev_types::{Health, TopicInfo};
use ddev_vehicle::path::Gate;

use crate::live::{LiveChannel, LiveServer};
use crate::mcap_out::schema_json;
use crate::record_sink::RecordSink;

pub const LATENCY: &str = "ddev/latency";
pub const LATENCY_TYPE: &str = "ddev.TickLatency";
pub const TRACKING: &str = "ddev/tracking";
pub const TRACKING_TYPE: &str = "ddev.Tracking";

/// The bridge's Health on `topic` and the tick's latency derived from it, into the recording.
pub fn write_bridge_health(out: &mut RecordSink, topic: &TopicInfo, h: Health) {
    out.write(topic, h);
    let (seq, time) = (h.header.seq, h.header.sim_time_ns);
    out.write_named(LATENCY, LATENCY_TYPE, seq, time, latency(seq, &h));
}

/// The live view on `listener`: the topics that have a producer in the run `spec` describes
/// (a node of its topology, or the recorder) and the two derived channels.
pub fn live_server(
    listener: &crate::live::LiveListener,
    spec: &ddev_stack::RunSpec,
) -> anyhow::Result<LiveServer> {
    let listener = listener.try_clone()?;
    let on_bus = spec.sensors_over_bus();
    let runs = |t: &TopicInfo| {
        let producer = t.as_published(on_bus).producer;
        producer == ddev_types::NodeId::Recorder || spec.topology.nodes.contains(&producer)
    };
    let mut channels: Vec<LiveChannel> = crate::live::topic_channels()
        .into_iter()
        .filter(|c| ddev_types::find_topic(c.topic).is_some_and(runs))
        .collect();
    channels.extend(live_channels());
    LiveServer::new(listener, channels)
}

/// The live view's channels for the two.
pub fn live_channels() -> [LiveChannel; 2] {
    [
        LiveChannel {
            topic: LATENCY,
            schema_name: LATENCY_TYPE,
            schema: schema_json::<TickLatency>(),
        },
        LiveChannel {
            topic: TRACKING,
            schema_name: TRACKING_TYPE,
            schema: schema_json::<Tracking>(),
        },
    ]
}

#[derive(serde::Serialize, schemars::JsonSchema)]
pub struct TickLatency {
    pub tick: u64,
    /// Per hop (`plant_to_ampc`, `ampc`, …, `state_to_can`), µs; a hop whose stamps are
    /// missing is absent.
    pub hops_us: BTreeMap<String, f64>,
}

/// A hop's name as a field name: `state→CAN` → `state_to_can`.
pub fn hop_key(name: &str) -> String {
    name.replace('→', "_to_").to_lowercase()
}

/// Tick `tick`'s hops from the bridge's Health of that tick.
pub fn latency(tick: u64, bridge_health: &Health) -> TickLatency {
    let trace = &bridge_health.header.trace;
    TickLatency {
        tick,
        hops_us: HOPS
            .iter()
            .filter_map(|h| {
                let ns = trace.span_ns(h.from, h.to)?;
                Some((hop_key(h.name), ns as f64 / 1e3))
            })
            .collect(),
    }
}

#[derive(serde::Serialize, schemars::JsonSchema)]
pub struct Tracking {
    pub tick: u64,
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// The nearest point of the path.
    pub x_ref_m: f64,
    pub y_ref_m: f64,
    pub lateral_error_m: f64,
    pub yaw_rate_radps: f64,
    /// The DYC's reference, eq. 24.
    pub yaw_rate_ref_radps: f64,
    pub beta_rad: f64,
    pub beta_rate_radps: f64,
    /// The lane boundaries of the gate the vehicle is in (ISO 3888 courses), m.
    pub lane_left_m: Option<f64>,
    pub lane_right_m: Option<f64>,
}

/// Tick `row.tick`'s tracking message; `gates`: the course's, if it has any.
pub fn tracking(row: &ddev_sim::SimRow, gates: Option<&[Gate]>) -> Tracking {
    let s = &row.plant.state;
    let gate = gates
        .into_iter()
        .flatten()
        .find(|g| (g.x_start..=g.x_end).contains(&s.x_m));
    Tracking {
        tick: row.tick,
        t_s: s.t_s,
        x_m: s.x_m,
        y_m: s.y_m,
        x_ref_m: row.x_ref_m,
        y_ref_m: row.y_ref_m,
        lateral_error_m: row.lateral_error_m,
        yaw_rate_radps: s.yaw_rate_radps,
        yaw_rate_ref_radps: row.dyc.yaw_rate_ref_radps,
        beta_rad: s.beta_rad,
        beta_rate_radps: s.beta_rate_radps,
        lane_left_m: gate.map(|g| g.y_left),
        lane_right_m: gate.map(|g| g.y_right),
    }
}
