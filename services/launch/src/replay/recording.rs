//! A `ddev run` recording read back for a replay: its run spec and configs (attachments),
//! and every message's JSON by topic and tick.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::Context;
use ddev_stack::RunSpec;
use ddev_types::{TopicInfo, VEHICLE_STATE};

pub struct Recording {
    pub spec: RunSpec,
    /// Ticks recorded (the plant's states).
    pub ticks: u64,
    /// Topic → tick → the JSON of its messages of that tick, in recorded order.
    messages: HashMap<String, BTreeMap<u64, Vec<Vec<u8>>>>,
    /// Log time of each tick's state, ns.
    state_times: Vec<u64>,
    attachments: HashMap<String, Vec<u8>>,
    /// How the file was read (finished, or where an unfinished one was cut).
    pub read: String,
}

impl Recording {
    /// A recording, finished or not (a run killed before its end: every whole record up to
    /// the cut).
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let what = || format!("{}", path.display());
        let bytes = ddev_record::mcap_salvage::read_file(path)?;
        let s = ddev_record::mcap_salvage::salvage(&bytes).with_context(what)?;
        let attachments: HashMap<String, Vec<u8>> = s
            .attachments
            .iter()
            .map(|a| (a.name.clone(), a.data.to_vec()))
            .collect();
        let spec_text = attachments
            .iter()
            .find(|(name, _)| name.ends_with("run.toml"))
            .map(|(_, data)| String::from_utf8_lossy(data).to_string())
            .with_context(|| {
                format!(
                    "{}: no run.toml attached: not a ddev run recording",
                    path.display()
                )
            })?;
        let spec: RunSpec = toml::from_str(&spec_text)
            .with_context(|| format!("{}: its run.toml is not a run spec", path.display()))?;
        let mut messages: HashMap<String, BTreeMap<u64, Vec<Vec<u8>>>> = HashMap::new();
        let mut state_times = Vec::new();
        for (h, data) in &s.messages {
            let Some(channel) = s.channels.get(&h.channel_id) else {
                continue;
            };
            let seq = u64::from(h.sequence);
            if channel.topic == VEHICLE_STATE.name {
                state_times.push(h.log_time);
            }
            messages
                .entry(channel.topic.clone())
                .or_default()
                .entry(seq)
                .or_default()
                .push(data.to_vec());
        }
        let ticks = state_times.len() as u64;
        anyhow::ensure!(ticks > 0, "{}: no vehicle state recorded", path.display());
        Ok(Self {
            spec,
            ticks,
            messages,
            state_times,
            attachments,
            read: s.describe(),
        })
    }

    /// The JSON of `topic`'s messages of tick `k`.
    pub fn messages(&self, topic: &TopicInfo, k: u64) -> Vec<&[u8]> {
        self.messages
            .get(topic.name)
            .and_then(|by_tick| by_tick.get(&k))
            .map(|v| v.iter().map(Vec::as_slice).collect())
            .unwrap_or_default()
    }

    /// Tick `k`'s time after the first tick, s.
    pub fn time_of(&self, k: u64) -> f64 {
        let first = self.state_times.first().copied().unwrap_or(0);
        let t = usize::try_from(k)
            .ok()
            .and_then(|k| self.state_times.get(k))
            .copied()
            .unwrap_or(first);
        t.saturating_sub(first) as f64 * 1e-9
    }

    /// Write the recorded config files into `dir` and point `spec` at them.
    pub fn extract_configs(&self, spec: &mut RunSpec, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir)?;
        for (name, path) in config_paths(spec) {
            let Some(path) = path else { continue };
            // by its role; a recording of an earlier version named it by its path
            let data = self
                .attachments
                .get(&format!("{name}.toml"))
                .or_else(|| self.attachments.get(&path.display().to_string()))
                .with_context(|| {
                    format!(
                        "the recording has no copy of its {name} config {}",
                        path.display()
                    )
                })?;
            let copy = dir.join(format!("{name}.toml"));
            std::fs::write(&copy, data)?;
            *path = copy;
        }
        Ok(())
    }
}

/// The spec's config files by name (`vehicle` and `estimator` may be absent).
fn config_paths(spec: &mut RunSpec) -> [(&'static str, Option<&mut PathBuf>); 7] {
    [
        ("scenario", Some(&mut spec.scenario)),
        ("mpc", Some(&mut spec.mpc)),
        ("dyc", Some(&mut spec.dyc)),
        ("allocator", Some(&mut spec.allocator)),
        ("bridge", Some(&mut spec.bridge)),
        ("vehicle", spec.vehicle.as_mut()),
        ("estimator", spec.estimator.as_mut()),
    ]
}

/// `--config NAME=FILE`: the spec uses FILE for NAME.
pub fn override_config(spec: &mut RunSpec, arg: &str) -> anyhow::Result<()> {
    let (name, file) = arg
        .split_once('=')
        .with_context(|| format!("--config {arg}: expected NAME=FILE"))?;
    let file = std::fs::canonicalize(file).with_context(|| format!("--config {arg}: {file}"))?;
    if name == "vehicle" || name == "estimator" {
        let slot = match name {
            "vehicle" => &mut spec.vehicle,
            _ => &mut spec.estimator,
        };
        *slot = Some(file);
        return Ok(());
    }
    let names: Vec<&str> = config_paths(spec).iter().map(|(n, _)| *n).collect();
    let slot = config_paths(spec)
        .into_iter()
        .find(|(n, _)| *n == name)
        .and_then(|(_, p)| p)
        .with_context(|| format!("--config {arg}: {name} is not one of {}", names.join(", ")))?;
    *slot = file;
    Ok(())
}
