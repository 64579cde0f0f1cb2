//! `ddev echo` and `ddev hz`: a topic of a running stack decoded (one JSON line per sample)
//! or timed (rate and period jitter per window), as `ros2 topic echo` / `hz` do. Each adds
//! one subscriber to the topic; no producer ever waits for it (it is not a lockstep reader,
//! and a full buffer drops its oldest sample): a slow terminal loses samples here, never a
//! tick of control. With `--mcap FILE` they read a recording instead (finished or not: a
//! killed run's file up to its cut), timed by the messages' log times.

use std::io::Write;
use std::time::Duration;

use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::{IoxNode, Sub};
use ddev_types::{Header, Message, PayloadVisitor, Topic, TopicInfo, visit_payload};

use crate::attach::RunRef;

#[derive(Clone, Debug)]
pub struct EchoOptions {
    /// The topic (`ddev/plant/vehicle_state`; the leading `ddev/` may be left out).
    pub topic: String,
    /// Only these fields, as dotted paths: `--fields header.seq,state.vx_mps`.
    pub fields: Vec<String>,
    /// Stop after this many samples (default: until Ctrl-C).
    pub count: Option<u64>,
    /// Give up when no sample has come for this long, s.
    pub timeout: f64,
    /// Read this recording instead of a running stack.
    pub mcap: Option<std::path::PathBuf>,
    pub run: RunRef,
}

#[derive(Clone, Debug)]
pub struct HzOptions {
    /// The topic (`ddev/ampc/steering_cmd`; the leading `ddev/` may be left out).
    pub topic: String,
    /// Length of each measuring window, s (0.2..=60).
    pub window: f64,
    /// Stop after this many windows (default: until Ctrl-C).
    pub count: Option<u64>,
    /// Give up when no sample has come for this long, s.
    pub timeout: f64,
    /// Read this recording instead of a running stack.
    pub mcap: Option<std::path::PathBuf>,
    pub run: RunRef,
}

/// The topic named `name` (with or without `ddev/`), or an error listing them all.
fn topic(name: &str) -> anyhow::Result<&'static TopicInfo> {
    let full = match name.starts_with("ddev/") {
        true => name.to_string(),
        false => format!("ddev/{name}"),
    };
    ddev_types::find_topic(&full).ok_or_else(|| {
        let all: Vec<&str> = ddev_types::all_topics().map(|t| t.name).collect();
        anyhow::anyhow!("{name}: no such topic; the topics: {}", all.join(", "))
    })
}

fn check_seconds(flag: &str, v: f64, range: std::ops::RangeInclusive<f64>) -> anyhow::Result<()> {
    anyhow::ensure!(
        range.contains(&v),
        "{flag} {v}: allowed {}..={} s",
        range.start(),
        range.end()
    );
    Ok(())
}

/// One sample as the tools see it: when it was taken off the topic, its header and (for
/// echo) its JSON.
struct Sample {
    received_ns: u64,
    header: Header,
    json: Option<serde_json::Value>,
}

/// What to do with each sample: `Ok(false)` stops; also called with `None` every 50 ms
/// (hz closes its windows on time).
type OnSample<'a> = &'a mut dyn FnMut(Option<Sample>) -> anyhow::Result<bool>;

/// Subscribe to the topic with its own payload type and feed `on` until it stops, Ctrl-C, or
/// no sample came for `timeout`.
struct Watch<'a> {
    node: &'a IoxNode,
    json: bool,
    timeout: Duration,
    on: OnSample<'a>,
}

impl PayloadVisitor for Watch<'_> {
    type Out = anyhow::Result<()>;
    fn visit<T: Message>(self, topic: Topic<T>) -> Self::Out {
        let sub = Sub::<T>::attach(self.node, &topic, 64).map_err(|e| match e {
            // every slot taken: the error says so, and how many a topic allows
            ddev_runtime::RuntimeError::Topic { .. } => anyhow::Error::from(e),
            _ => anyhow::anyhow!(
                "{e}: no run under this prefix? (`ddev run` prints its prefix; `--out DIR` reads it from DIR/run.toml)"
            ),
        })?;
        let mut last_sample = monotonic_ns();
        let timeout_ns = u64::try_from(self.timeout.as_nanos()).unwrap_or(u64::MAX);
        loop {
            if ddev_runtime::signals::termination_requested() {
                return Ok(()); // Ctrl-C
            }
            sub.wait(Duration::from_millis(50))?;
            let now = monotonic_ns();
            let mut samples = Vec::new();
            sub.drain(|m| samples.push(m))?;
            for m in samples {
                last_sample = now;
                let json = match self.json {
                    true => Some(serde_json::to_value(m)?),
                    false => None,
                };
                let s = Sample {
                    received_ns: now,
                    header: *m.header(),
                    json,
                };
                if !(self.on)(Some(s))? {
                    return Ok(());
                }
            }
            if !(self.on)(None)? {
                return Ok(());
            }
            anyhow::ensure!(
                now.saturating_sub(last_sample) < timeout_ns,
                "{}: no sample in {:.1} s: no run there, or its producer is not running? \
                 (`ddev run` prints its prefix; `--out DIR` reads it from DIR/run.toml)",
                topic.name,
                self.timeout.as_secs_f64()
            );
        }
    }
}

/// Every message of `name` in the recording at `path`, in file order, as samples taken at
/// their log time; a recording cut short is read up to its cut (said on stderr).
fn from_file(path: &std::path::Path, name: &str, on: OnSample<'_>) -> anyhow::Result<()> {
    let topic = topic(name)?;
    let bytes = ddev_record::mcap_salvage::read_file(path)?;
    let s = ddev_record::mcap_salvage::salvage(&bytes)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if !s.whole || s.damage.is_some() {
        ddev_runtime::errln!("{}: {}", path.display(), s.describe());
    }
    let channels: Vec<u16> = s
        .channels
        .iter()
        .filter(|(_, c)| c.topic == topic.name)
        .map(|(id, _)| *id)
        .collect();
    anyhow::ensure!(
        !channels.is_empty(),
        "{}: no channel {} in the recording",
        path.display(),
        topic.name
    );
    for (h, data) in s
        .messages
        .iter()
        .filter(|(h, _)| channels.contains(&h.channel_id))
    {
        let json: serde_json::Value = serde_json::from_slice(data)
            .map_err(|e| anyhow::anyhow!("{}: a message of {}: {e}", path.display(), topic.name))?;
        let header: Header = json
            .get("header")
            .and_then(|h| serde_json::from_value(h.clone()).ok())
            .unwrap_or_else(|| Header::new(u64::from(h.sequence), h.log_time));
        let sample = Sample {
            received_ns: h.log_time,
            header,
            json: Some(json),
        };
        if !on(Some(sample))? {
            return Ok(());
        }
    }
    Ok(())
}

/// Attach to the run and watch `name`; the tool's own iceoryx2 files go with it.
fn watch(
    run: &RunRef,
    name: &str,
    timeout: f64,
    json: bool,
    on: OnSample<'_>,
) -> anyhow::Result<()> {
    let topic = topic(name)?;
    check_seconds("--timeout", timeout, 0.1..=3600.0)?;
    let run = run.resolve()?;
    let tool = format!("ddev-tool-{}", std::process::id());
    let node = run.node(&tool)?;
    let watch = Watch {
        node: &node,
        json,
        timeout: Duration::from_secs_f64(timeout),
        on,
    };
    let r = visit_payload(topic, watch)
        .unwrap_or_else(|| anyhow::bail!("{}: no message type {}", topic.name, topic.type_name));
    drop(node);
    crate::cleanup::remove_if_unused(&run.root, &run.prefix);
    r
}

/// The fields of `v` at the dotted `paths` (an object keyed by the paths), or an error naming
/// the fields there are.
fn pick(v: &serde_json::Value, paths: &[String], topic: &str) -> anyhow::Result<serde_json::Value> {
    let mut out = serde_json::Map::new();
    for p in paths {
        let pointer = format!("/{}", p.replace('.', "/"));
        let Some(field) = v.pointer(&pointer) else {
            let fields: Vec<&String> = v
                .as_object()
                .map(|o| o.keys().collect())
                .unwrap_or_default();
            anyhow::bail!(
                "--fields {p}: not in {topic} (its fields: {fields:?}; nested with a dot)"
            );
        };
        out.insert(p.clone(), field.clone());
    }
    Ok(serde_json::Value::Object(out))
}

pub fn echo(args: &EchoOptions) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    let mut out = std::io::LineWriter::new(stdout.lock());
    let mut n = 0u64;
    let name = args.topic.clone();
    let mut on = |s: Option<Sample>| -> anyhow::Result<bool> {
        let Some(json) = s.and_then(|s| s.json) else {
            return Ok(true);
        };
        let line = match args.fields.is_empty() {
            true => json,
            false => pick(&json, &args.fields, &name)?,
        };
        if writeln!(out, "{line}").is_err() {
            return Ok(false); // the reader went away (`| head`)
        }
        n += 1;
        Ok(args.count.is_none_or(|c| n < c))
    };
    match &args.mcap {
        Some(file) => from_file(file, &args.topic, &mut on),
        None => watch(&args.run, &args.topic, args.timeout, true, &mut on),
    }
}

/// One window's samples: receive times and seq gaps.
#[derive(Default)]
struct Window {
    start_ns: u64,
    times: Vec<u64>,
    last_seq: Option<u64>,
    seq_gaps: u64,
}

impl Window {
    /// `topic  100.0 Hz  n 100  period ms: mean … min … max … std …  seq gaps 0`.
    fn line(&self, topic: &str, seconds: f64) -> String {
        let periods: Vec<f64> = self
            .times
            .windows(2)
            .map(|w| (w[1] - w[0]) as f64 * 1e-6)
            .collect();
        let rate = self.times.len() as f64 / seconds;
        if periods.is_empty() {
            return format!("{topic}  {rate:.1} Hz  n {}", self.times.len());
        }
        let mean = periods.iter().sum::<f64>() / periods.len() as f64;
        let var = periods.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / periods.len() as f64;
        let (min, max) = periods
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(*p), b.max(*p)));
        format!(
            "{topic}  {rate:.1} Hz  n {}  period ms: mean {mean:.3} min {min:.3} max {max:.3} std {:.3}  seq gaps {}",
            self.times.len(),
            var.sqrt(),
            self.seq_gaps
        )
    }
}

pub fn hz(args: &HzOptions) -> anyhow::Result<()> {
    check_seconds("--window", args.window, 0.2..=60.0)?;
    let window_ns = (args.window * 1e9) as u64;
    let name = topic(&args.topic)?.name;
    let mut w = Window {
        start_ns: monotonic_ns(),
        ..Window::default()
    };
    let mut windows = 0u64;
    // live: windows on this machine's clock; a recording: on its messages' log times
    let on_log_time = args.mcap.is_some();
    let mut last_ns = 0;
    let mut on = |s: Option<Sample>| -> anyhow::Result<bool> {
        let now = match (&s, on_log_time) {
            (Some(s), true) => s.received_ns,
            _ => monotonic_ns(),
        };
        last_ns = now;
        if let Some(s) = s {
            // several samples of one tick (CAN frames) share a seq: only a jump is a gap
            if let Some(last) = w.last_seq
                && s.header.seq > last + 1
            {
                w.seq_gaps += s.header.seq - last - 1;
            }
            w.last_seq = Some(s.header.seq);
            // the first window starts at the first sample
            if w.times.is_empty() && windows == 0 {
                w.start_ns = s.received_ns;
            }
            w.times.push(s.received_ns);
        }
        if w.times.is_empty() || now < w.start_ns + window_ns {
            return Ok(true);
        }
        ddev_runtime::outln!("{}", w.line(name, (now - w.start_ns) as f64 * 1e-9));
        windows += 1;
        w = Window {
            start_ns: now,
            last_seq: w.last_seq,
            ..Window::default()
        };
        Ok(args.count.is_none_or(|c| windows < c))
    };
    match &args.mcap {
        Some(file) => {
            from_file(file, &args.topic, &mut on)?;
            // the recording's last, partial window
            if w.times.len() > 1 && args.count.is_none_or(|c| windows < c) {
                let seconds = (last_ns - w.start_ns) as f64 * 1e-9;
                ddev_runtime::outln!("{}", w.line(name, seconds.max(1e-9)));
            }
            Ok(())
        }
        None => watch(&args.run, &args.topic, args.timeout, false, &mut on),
    }
}
