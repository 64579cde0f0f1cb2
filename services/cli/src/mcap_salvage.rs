//! A recording read back record by record, finished or not. A run killed before it could
//! close its MCAP file leaves no footer, summary or index, and its last chunk cut off; every
//! whole record before the cut is still good. [`salvage`] reads them in file order (chunks
//! unpacked) up to the end of the data section or the first damaged record, and says which;
//! [`recover`] writes them into a finished, indexed file (as `mcap recover` does).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use mcap::records::{MessageHeader, Metadata, Record};

/// The largest recording read whole into memory.
pub const MAX_BYTES: u64 = 4 << 30;

/// One channel of a recording.
#[derive(Debug, Clone)]
pub struct Channel {
    pub topic: String,
    pub schema_id: u16,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// One schema of a recording.
#[derive(Debug, Clone)]
pub struct Schema<'a> {
    pub name: String,
    pub encoding: String,
    pub data: Cow<'a, [u8]>,
}

/// One attachment of a recording.
#[derive(Debug, Clone)]
pub struct Attachment<'a> {
    pub name: String,
    pub media_type: String,
    pub log_time: u64,
    pub create_time: u64,
    pub data: Cow<'a, [u8]>,
}

/// Every whole record of a recording, in file order.
#[derive(Debug, Default)]
pub struct Salvaged<'a> {
    pub schemas: BTreeMap<u16, Schema<'a>>,
    pub channels: BTreeMap<u16, Channel>,
    pub messages: Vec<(MessageHeader, Cow<'a, [u8]>)>,
    pub attachments: Vec<Attachment<'a>>,
    pub metadata: Vec<Metadata>,
    /// The data section ended as it should (a finished file, or one cut after its data end).
    pub whole: bool,
    /// Where reading stopped early and why (`None`: it did not).
    pub damage: Option<String>,
}

impl Salvaged<'_> {
    /// A line for a person: what was read, and whether the file was finished.
    pub fn describe(&self) -> String {
        let state = match (&self.damage, self.whole) {
            (None, true) => "finished".to_string(),
            (Some(d), _) => format!("unfinished: {d}"),
            (None, false) => "unfinished: it ends without its data end".to_string(),
        };
        format!(
            "{} message(s) on {} channel(s), {} attachment(s), {} metadata record(s); {state}",
            self.messages.len(),
            self.channels.len(),
            self.attachments.len(),
            self.metadata.len()
        )
    }
}

/// Every whole record of `bytes` (an MCAP file, finished or cut short).
pub fn salvage(bytes: &[u8]) -> anyhow::Result<Salvaged<'_>> {
    anyhow::ensure!(
        bytes.starts_with(mcap::MAGIC),
        "not an MCAP file (it does not start with MCAP's magic bytes)"
    );
    let mut out = Salvaged::default();
    let records = mcap::read::ChunkFlattener::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )?;
    for record in records {
        match record {
            Ok(Record::Schema { header, data }) => {
                out.schemas.insert(
                    header.id,
                    Schema {
                        name: header.name,
                        encoding: header.encoding,
                        data,
                    },
                );
            }
            Ok(Record::Channel(c)) => {
                out.channels.insert(
                    c.id,
                    Channel {
                        topic: c.topic,
                        schema_id: c.schema_id,
                        message_encoding: c.message_encoding,
                        metadata: c.metadata,
                    },
                );
            }
            Ok(Record::Message { header, data }) => out.messages.push((header, data)),
            Ok(Record::Attachment { header, data, .. }) => out.attachments.push(Attachment {
                name: header.name,
                media_type: header.media_type,
                log_time: header.log_time,
                create_time: header.create_time,
                data,
            }),
            Ok(Record::Metadata(m)) => out.metadata.push(m),
            Ok(Record::DataEnd(_)) => {
                out.whole = true;
                break;
            }
            Ok(_) => {}
            Err(e) => {
                out.damage = Some(format!("reading stopped at a damaged or cut record ({e})"));
                break;
            }
        }
    }
    Ok(out)
}

/// Read `path` (bounded) for [`salvage`].
pub fn read_file(path: &Path) -> anyhow::Result<Vec<u8>> {
    Ok(ddev_vehicle::config::bounded::read(path, MAX_BYTES)?)
}

/// Write what `s` holds into `out` as a finished MCAP file: lz4 chunks, summary and indexes,
/// every schema, channel, message, attachment and metadata record in its order.
pub fn write_finished(s: &Salvaged<'_>, out: &Path) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("")
        .create(std::io::BufWriter::new(file))?;
    for (id, schema) in &s.schemas {
        w.add_schema_with_id(*id, &schema.name, &schema.encoding, &schema.data)?;
    }
    for (id, c) in &s.channels {
        w.add_channel_with_id(*id, c.schema_id, &c.topic, &c.message_encoding, &c.metadata)?;
    }
    for a in &s.attachments {
        w.attach(&mcap::Attachment {
            log_time: a.log_time,
            create_time: a.create_time,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            data: Cow::Borrowed(&a.data),
        })?;
    }
    for (header, data) in &s.messages {
        if s.channels.contains_key(&header.channel_id) {
            w.write_to_known_channel(header, data)?;
        }
    }
    for m in &s.metadata {
        w.write_metadata(m)?;
    }
    w.finish()?;
    let file = w
        .into_inner()
        .into_inner()
        .map_err(|e| anyhow::anyhow!("{}: {}", out.display(), e.error()))?;
    file.sync_all()
        .with_context(|| format!("{}: cannot write", out.display()))?;
    Ok(())
}

/// `ddev recover FILE [--out COPY]`.
#[derive(clap::Args)]
pub struct RecoverArgs {
    /// The recording (e.g. of a run that was killed before it could close it).
    pub file: std::path::PathBuf,
    /// Where the finished copy goes (default: FILE with `.recovered.mcap`).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
}

pub fn recover(args: &RecoverArgs) -> anyhow::Result<()> {
    let bytes = read_file(&args.file)?;
    let s = salvage(&bytes).with_context(|| args.file.display().to_string())?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.file.with_extension("recovered.mcap"));
    anyhow::ensure!(
        out != args.file,
        "--out {}: the copy must not overwrite the recording",
        out.display()
    );
    write_finished(&s, &out)?;
    ddev_runtime::outln!("ddev recover: {}: {}", args.file.display(), s.describe());
    ddev_runtime::outln!("  wrote {} (finished and indexed)", out.display());
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn recording(messages: u64) -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(256))
            .create(&mut buf)
            .unwrap();
        let s = w
            .add_schema("T", "jsonschema", br#"{"type":"object"}"#)
            .unwrap();
        let c = w
            .add_channel(s, "ddev/t", "json", &BTreeMap::new())
            .unwrap();
        w.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: "run.toml".into(),
            media_type: "application/toml".into(),
            data: Cow::Borrowed(b"x = 1"),
        })
        .unwrap();
        for k in 0..messages {
            let h = MessageHeader {
                channel_id: c,
                sequence: k as u32,
                log_time: k,
                publish_time: k,
            };
            w.write_to_known_channel(&h, format!("{{\"k\":{k}}}").as_bytes())
                .unwrap();
        }
        w.finish().unwrap();
        drop(w);
        buf.into_inner()
    }

    #[test]
    fn a_cut_recording_gives_every_whole_record_before_the_cut() {
        let whole = recording(200);
        let s = salvage(&whole).unwrap();
        assert!(s.whole && s.damage.is_none(), "{}", s.describe());
        assert_eq!(s.messages.len(), 200);
        // cut in the middle of the data section: a crash
        let cut = &whole[..whole.len() * 2 / 3];
        let s = salvage(cut).unwrap();
        assert!(!s.whole);
        assert!(s.damage.is_some(), "{}", s.describe());
        let n = s.messages.len();
        assert!((50..200).contains(&n), "{n} of 200 messages before the cut");
        for (k, (h, _)) in s.messages.iter().enumerate() {
            assert_eq!(h.sequence as usize, k, "in order, none skipped");
        }
        let run = s.attachments.iter().find(|a| a.name == "run.toml").unwrap();
        assert_eq!(run.data.as_ref(), b"x = 1");
        let e = salvage(b"garbage").unwrap_err().to_string();
        assert!(e.starts_with("not an MCAP file"), "{e}");
    }
}
