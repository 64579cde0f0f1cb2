//! One MCAP file per run (mcap.dev; Foxglove and PlotJuggler open it): every topic as a
//! channel with the JSON Schema of its wire type (derived from the type: `schemars`), one
//! JSON message per sample, lz4-compressed chunks, indexed; the run's configs as attachments
//! and its identity as metadata.
//!
//! JSON + JSON Schema because Foxglove decodes it without a plug-in and the schema comes from
//! the wire types themselves (nothing written twice); it costs ~3× the bytes of the `repr(C)`
//! form before compression.
//!
//! Like the CSV it is an observer: a write that fails (full disk, …) is named once with the
//! path and counted, the recording goes on without it, and control never waits for it.

use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::Path;

use crate::output_errors::OutputErrors;

type Writer = mcap::Writer<BufWriter<std::fs::File>>;

/// The JSON Schema of a wire type, as bytes, in the form the viewers' parser takes
/// ([`crate::viewer_schema`]: no references, no type lists).
pub fn schema_json<T: schemars::JsonSchema>() -> Vec<u8> {
    let derived = serde_json::to_value(schemars::schema_for!(T)).unwrap_or_default();
    // a schema that cannot be flattened (none of ours: a test checks every one) is written
    // as derived rather than not at all: the JSON readers still take it
    let schema = crate::viewer_schema::flatten(derived.clone()).unwrap_or(derived);
    serde_json::to_vec(&schema).unwrap_or_default()
}

pub struct McapOut {
    w: Option<Writer>,
    /// Channel id per topic name; schema id per type name.
    channels: HashMap<&'static str, u16>,
    schemas: HashMap<&'static str, u16>,
    /// One message's JSON, reused.
    buf: Vec<u8>,
    pub messages: u64,
    pub errors: OutputErrors,
}

impl McapOut {
    pub fn create(path: &Path) -> Self {
        Self::create_chunked(path, mcap::WriteOptions::DEFAULT_CHUNK_SIZE)
    }

    /// A file whose chunks hold `chunk_bytes` of messages before compression (a file with a
    /// size limit wants small ones: it grows a chunk at a time).
    pub fn create_chunked(path: &Path, chunk_bytes: u64) -> Self {
        let mut out = Self::create_closed(path);
        let opened = ddev_vehicle::config::output::create(
            path,
            ddev_vehicle::config::output::Open::Truncate,
        )
        .map_err(mcap::McapError::from);
        let writer = opened.and_then(|f| {
            mcap::WriteOptions::new()
                .compression(Some(mcap::Compression::Lz4))
                .chunk_size(Some(chunk_bytes))
                .profile("")
                .create(BufWriter::new(f))
        });
        match writer {
            Ok(w) => out.w = Some(w),
            Err(e) => out.fail_mcap(&e),
        }
        out
    }

    /// A recording that could not be made at all (`reason` is its error).
    pub fn failed(path: &Path, reason: &str) -> Self {
        let mut out = Self::create_closed(path);
        out.fail(&reason);
        out
    }

    fn create_closed(path: &Path) -> Self {
        Self {
            w: None,
            channels: HashMap::new(),
            schemas: HashMap::new(),
            buf: Vec::new(),
            messages: 0,
            errors: OutputErrors::new(path),
        }
    }

    /// `n` messages that never reached the writer (its backlog was full).
    pub fn lost(&mut self, n: u64) {
        if n > 0 {
            self.fail(&format!("{n} message(s) lost: the writer fell behind"));
            self.errors.failed += n - 1;
        }
    }

    pub fn path(&self) -> &Path {
        &self.errors.path
    }

    fn fail(&mut self, e: &dyn std::fmt::Display) {
        self.errors.fail(e);
    }

    /// A failure of the mcap writer, with the operating system's word for an I/O error (the
    /// writer's own text for it names none).
    fn fail_mcap(&mut self, e: &mcap::McapError) {
        match e {
            mcap::McapError::Io(io) => self.errors.fail(io),
            other => self.errors.fail(other),
        }
    }

    /// A channel by name with its schema (`schema` is called once per type name).
    pub fn channel_named(
        &mut self,
        name: &'static str,
        type_name: &'static str,
        schema: impl FnOnce() -> Vec<u8>,
    ) -> Option<u16> {
        if let Some(id) = self.channels.get(name) {
            return Some(*id);
        }
        let w = self.w.as_mut()?;
        let schema_id = match self.schemas.get(type_name) {
            Some(id) => Ok(*id),
            None => w.add_schema(type_name, "jsonschema", &schema()),
        };
        let added = schema_id.and_then(|s| {
            self.schemas.insert(type_name, s);
            w.add_channel(s, name, "json", &BTreeMap::new())
        });
        match added {
            Ok(id) => {
                self.channels.insert(name, id);
                Some(id)
            }
            Err(e) => {
                self.fail_mcap(&e);
                None
            }
        }
    }

    /// A value as JSON on channel `ch`.
    pub fn write_json(&mut self, ch: u16, seq: u64, time_ns: u64, value: &impl serde::Serialize) {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        match serde_json::to_writer(&mut buf, value) {
            Ok(()) => self.write_bytes(ch, seq, time_ns, &buf),
            Err(e) => self.fail(&e),
        }
        self.buf = buf;
    }

    /// One message, already JSON, on channel `ch` at `time_ns` (simulated or vehicle time).
    pub fn write_bytes(&mut self, ch: u16, seq: u64, time_ns: u64, json: &[u8]) {
        let Some(w) = self.w.as_mut() else { return };
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            // MCAP's sequence is 32 bits: the tick, wrapping after 497 days at 100 Hz
            sequence: seq as u32,
            log_time: time_ns,
            publish_time: time_ns,
        };
        match w.write_to_known_channel(&header, json) {
            Ok(()) => self.messages += 1,
            Err(e) => self.fail_mcap(&e),
        }
    }

    /// A file of the run (a config) as an attachment.
    pub fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) {
        let Some(w) = self.w.as_mut() else { return };
        let r = w.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        });
        if let Err(e) = r {
            self.fail_mcap(&e);
        }
    }

    /// A metadata record (`ddev.run`: the run's identity).
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) {
        let Some(w) = self.w.as_mut() else { return };
        let r = w.write_metadata(&mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries,
        });
        if let Err(e) = r {
            self.fail_mcap(&e);
        }
    }

    /// The run's identity as the `ddev.run` metadata record.
    pub fn identity(&mut self, entries: &[(&str, String)]) {
        let map = entries
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect::<BTreeMap<_, _>>();
        self.metadata("ddev.run", map);
    }

    /// Close the chunk being filled and hand it to the file (a crash then loses nothing of
    /// what came before).
    pub fn end_chunk(&mut self) {
        let Some(w) = self.w.as_mut() else { return };
        if let Err(e) = w.flush() {
            self.fail_mcap(&e);
        }
    }

    /// The recording's line in a summary (`head`: how the line starts), or its first error.
    pub fn describe(&self, head: &str) -> Result<String, String> {
        match &self.errors.error {
            None => Ok(format!(
                "{head}{} ({} messages on {} topics; Foxglove opens it)",
                self.path().display(),
                self.messages,
                self.channels()
            )),
            Some(e) => Err(e.clone()),
        }
    }

    /// How large the file is on disk so far (the chunk being filled not counted).
    pub fn file_bytes(&self) -> u64 {
        std::fs::metadata(self.path()).map_or(0, |m| m.len())
    }

    /// The channels (topics) it holds.
    pub fn channels(&self) -> usize {
        self.channels.len()
    }

    /// Write the summary and index and close the file.
    pub fn finish(&mut self) {
        if let Some(mut w) = self.w.take() {
            let r = w.finish().map_err(|e| e.to_string()).and_then(|_| {
                w.into_inner()
                    .into_inner()
                    .map_err(|e| e.error().to_string())
                    .and_then(|f| f.sync_all().map_err(|e| e.to_string()))
            });
            if let Err(e) = r {
                self.fail(&e);
            }
        }
    }
}
