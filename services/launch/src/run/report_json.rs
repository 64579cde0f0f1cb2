//! `ddev run --json`: what the text report says, as one JSON object on stdout — the run, the
//! summary's figures (as `ddev sim --json`), the per-hop latency, every node's counters, and
//! where each output went (with the incomplete ones and their first errors).

use std::path::Path;

use ddev_stack::RunSpec;
use serde_json::{Value, json};

use crate::supervisor::Supervisor;
use ddev_record::run_recorder::Recording;

pub struct RunFacts<'a> {
    pub spec: &'a RunSpec,
    pub setup: &'a ddev_sim::SimSetup,
    pub sup: &'a Supervisor,
    pub rec: &'a Recording,
    pub elapsed_s: f64,
    pub label: &'a str,
    pub csv: &'a Path,
    pub trace: Option<&'a Path>,
    pub incomplete: &'a [String],
}

pub fn run_json(f: &RunFacts) -> anyhow::Result<Value> {
    let (spec, rec) = (f.spec, f.rec);
    let ticks = rec.rows + rec.incomplete;
    let mut j = ddev_variant::summary_json(
        &f.setup.scenario.name,
        f.label,
        spec.period_ms,
        &rec.summary,
        f.elapsed_s,
        ticks,
    );
    j["clock"] = format!("{:?}", spec.topology.clock).to_lowercase().into();
    j["events"] = spec.topology.events.name().into();
    j["prefix"] = spec.prefix.clone().into();
    j["ticks_recorded"] = rec.rows.into();
    j["ticks_incomplete"] = rec.incomplete.into();
    j["interrupted"] = rec.interrupted.into();
    j["safe_state_episodes"] = rec
        .safe_state
        .iter()
        .map(|(from, n)| json!({"from_tick": from, "ticks": n}))
        .collect::<Vec<_>>()
        .into();
    j["latency_us"] = serde_json::to_value(super::report::latency_stats(spec))?;
    let nodes: serde_json::Map<String, Value> = f
        .sup
        .reports()
        .into_iter()
        .map(|(name, r, restarts)| {
            let v = match r {
                Some(r) => json!({
                    "ticks": r.counters.ticks, "deadline_misses": r.counters.deadline_misses,
                    "invalid_inputs": r.counters.invalid_inputs, "seq_gaps": r.counters.seq_gaps,
                    "fallbacks": r.counters.fallbacks, "restarts": restarts,
                    "extra": r.extra.into_iter().map(|(k, v)| (k, Value::from(v)))
                        .collect::<serde_json::Map<String, Value>>(),
                    "notes": r.notes,
                }),
                None => json!({ "restarts": restarts, "report": null }),
            };
            (name.name().to_string(), v)
        })
        .collect();
    j["nodes"] = nodes.into();
    j["deadline_log"] = spec.deadline_log.display().to_string().into();
    j["supervisor_events"] = f.sup.events.clone().into();
    let mcap = rec.outputs.mcap.as_ref();
    j["outputs"] = json!({
        "csv": f.csv.display().to_string(),
        "mcap": mcap.map(|m| m.path().display().to_string()),
        "mcap_messages": mcap.map(|m| m.messages),
        "plant_trace": spec.plant_csv.display().to_string(),
        "can_log": spec.topology.can.log.then(|| spec.can_log.display().to_string()),
        "trace": f.trace.map(|p| p.display().to_string()),
        "live_view_clients": rec.outputs.live.as_ref().map(|l| l.clients),
        "incomplete": f.incomplete,
    });
    Ok(j)
}
