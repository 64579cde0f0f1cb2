//! A recording read back record by record, finished or not. A run killed before it could
//! close its MCAP file leaves no footer, summary or index, and its last chunk cut off; every
//! whole record before the cut is still good. [`salvage`] reads them in file order (chunks
//! unpacked) up to the end of the data section or the first record it cannot step over, and
//! says which; a chunk whose content is damaged (a flipped byte in its compressed data, a
//! size over [`MAX_CHUNK_BYTES`]) is skipped and counted, and the records after it are read
//! on. [`recover`] writes them into a finished, indexed file (as `mcap recover` does).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use mcap::records::{MessageHeader, Metadata, Record};

/// The largest recording read whole into memory.
pub const MAX_BYTES: u64 = 4 << 30;

/// The largest chunk unpacked (ours hold at most a few MiB): a larger size is damage.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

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
    /// Chunks skipped as damaged, and the first one's reason.
    pub damaged_chunks: u64,
    pub first_chunk_damage: Option<String>,
}

impl Salvaged<'_> {
    /// A line for a person: what was read, and whether the file was finished.
    pub fn describe(&self) -> String {
        let state = match (&self.damage, self.whole) {
            (None, true) => "finished".to_string(),
            (Some(d), _) => format!("unfinished: {d}"),
            (None, false) => "unfinished: it ends without its data end".to_string(),
        };
        let skipped = match &self.first_chunk_damage {
            Some(why) => format!(
                "; {} damaged chunk(s) skipped (the first: {why})",
                self.damaged_chunks
            ),
            None => String::new(),
        };
        format!(
            "{} message(s) on {} channel(s), {} attachment(s), {} metadata record(s); {state}{skipped}",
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
    let records = mcap::read::LinearReader::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )?;
    for record in records {
        match record {
            Ok(Record::Chunk { header, data }) => out.take_chunk(header, &data),
            Ok(Record::DataEnd(_)) => {
                out.whole = true;
                break;
            }
            Ok(r) => out.take(r),
            Err(e) => {
                out.damage = Some(format!("reading stopped at a damaged or cut record ({e})"));
                break;
            }
        }
    }
    Ok(out)
}

impl<'a> Salvaged<'a> {
    /// The records of one chunk, up to its first damaged one (the chunk then counted). The
    /// chunk is unpacked here, into at most [`MAX_CHUNK_BYTES`], its CRC checked, and its
    /// records read with their lengths bounded by what was unpacked.
    fn take_chunk(&mut self, header: mcap::records::ChunkHeader, data: &[u8]) {
        let unpacked = match unpack(&header, data) {
            Ok(u) => u,
            Err(why) => return self.damaged(why),
        };
        let mut kept = Vec::new();
        for r in mcap::read::LinearReader::sans_magic(&unpacked) {
            match r {
                Ok(r) => kept.push(r.into_owned()),
                Err(e) => {
                    self.damaged(e.to_string());
                    break;
                }
            }
        }
        for r in kept {
            self.take(r);
        }
    }

    fn damaged(&mut self, why: String) {
        self.damaged_chunks += 1;
        self.first_chunk_damage.get_or_insert(why);
    }

    /// One record (not a chunk) into its place.
    fn take(&mut self, record: Record<'a>) {
        match record {
            Record::Schema { header, data } => {
                self.schemas.insert(
                    header.id,
                    Schema {
                        name: header.name,
                        encoding: header.encoding,
                        data,
                    },
                );
            }
            Record::Channel(c) => {
                self.channels.insert(
                    c.id,
                    Channel {
                        topic: c.topic,
                        schema_id: c.schema_id,
                        message_encoding: c.message_encoding,
                        metadata: c.metadata,
                    },
                );
            }
            Record::Message { header, data } => self.messages.push((header, data)),
            Record::Attachment { header, data, .. } => self.attachments.push(Attachment {
                name: header.name,
                media_type: header.media_type,
                log_time: header.log_time,
                create_time: header.create_time,
                data,
            }),
            Record::Metadata(m) => self.metadata.push(m),
            _ => {}
        }
    }
}

/// A chunk's records, unpacked: at most [`MAX_CHUNK_BYTES`], exactly the size its header
/// gives, with the CRC its header gives (0: none).
fn unpack(header: &mcap::records::ChunkHeader, data: &[u8]) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let size = header.uncompressed_size;
    if size > MAX_CHUNK_BYTES {
        return Err(format!(
            "{size} bytes unpacked, over the {MAX_CHUNK_BYTES} allowed"
        ));
    }
    let unpacked = match header.compression.as_str() {
        "" => data.to_vec(),
        "lz4" => {
            let mut out = Vec::with_capacity(size as usize);
            lz4::Decoder::new(data)
                .and_then(|d| d.take(size + 1).read_to_end(&mut out))
                .map_err(|e| format!("its lz4 data: {e}"))?;
            out
        }
        other => return Err(format!("compression {other:?}: not read")),
    };
    if unpacked.len() as u64 != size {
        return Err(format!(
            "{} bytes unpacked, its header says {size}",
            unpacked.len()
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(&unpacked) != header.uncompressed_crc {
        return Err("its CRC does not match".into());
    }
    Ok(unpacked)
}

/// Read `path` (bounded) for [`salvage`].
pub fn read_file(path: &Path) -> anyhow::Result<Vec<u8>> {
    Ok(ddev_vehicle::config::bounded::read(path, MAX_BYTES)?)
}

/// Write what `s` holds into `out` as a finished MCAP file: lz4 chunks, summary and indexes,
/// every schema, channel, message, attachment and metadata record in its order.
pub fn write_finished(s: &Salvaged<'_>, out: &Path) -> anyhow::Result<()> {
    // private as the run's files are
    let file = ddev_vehicle::config::output::create_with_mode(
        out,
        ddev_vehicle::config::output::Open::Truncate,
        0o640,
    )
    .with_context(|| format!("{}: cannot create", out.display()))?;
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

/// `ddev recover FILE [--out COPY]`: a finished, indexed copy of `file` at `out` (default:
/// `file` with `.recovered.mcap`).
pub fn recover(file: &Path, out: Option<&Path>) -> anyhow::Result<()> {
    let bytes = read_file(file)?;
    let s = salvage(&bytes).with_context(|| file.display().to_string())?;
    let out = out.map_or_else(|| file.with_extension("recovered.mcap"), Path::to_path_buf);
    anyhow::ensure!(
        out != file,
        "--out {}: the copy must not overwrite the recording",
        out.display()
    );
    write_finished(&s, &out)?;
    ddev_runtime::outln!("ddev recover: {}: {}", file.display(), s.describe());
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

    #[test]
    fn a_damaged_chunk_is_skipped_and_the_rest_read_on() {
        let whole = recording(200);
        // the data section's chunks, and where each one's compressed records are
        let chunks: Vec<usize> = mcap::read::LinearReader::new(&whole)
            .unwrap()
            .filter_map(|r| match r.unwrap() {
                Record::Chunk { header, .. } => Some(header.compressed_size as usize),
                _ => None,
            })
            .collect();
        assert!(chunks.len() > 10, "{} chunks", chunks.len());
        // a byte flipped in the middle of the file: inside some chunk's data
        let mut kept_most = false;
        for at in (whole.len() / 3..whole.len() / 2).step_by(37) {
            let mut bad = whole.clone();
            bad[at] ^= 0x5a;
            let s = salvage(&bad).unwrap();
            if s.damaged_chunks == 1 && s.whole {
                assert!(
                    s.describe().contains("1 damaged chunk(s) skipped"),
                    "{}",
                    s.describe()
                );
                kept_most |= s.messages.len() >= 170;
            }
        }
        assert!(kept_most, "no flip skipped one chunk and kept the rest");
    }
}
