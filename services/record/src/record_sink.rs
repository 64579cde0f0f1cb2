//! The recorder's outputs besides the CSV: the MCAP file and the live Foxglove view. Each
//! message is handed over (a copy) to a writer thread at the lowest CPU priority (nice 19)
//! that wakes every 50 ms, encodes the JSON once, gives it to the MCAP file (which compresses
//! and writes its chunks) and to the live view's subscribers. On a loaded machine the control
//! nodes run first and the outputs catch up after; the recorder itself only copies, so it
//! keeps draining its topics. A message the writer cannot take (a backlog of [`BACKLOG`]) is
//! counted as lost.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{SyncSender, TryRecvError, TrySendError};
use std::thread::JoinHandle;
use std::time::Duration;

use ddev_types::{Message, TopicInfo};

use crate::folder::Folder;
use crate::live::{LiveServer, LiveStats};
use crate::mcap_out::{McapOut, schema_json};

/// Messages waiting for the writer at most (~20 s of a run's topics).
const BACKLOG: usize = 1 << 16;
/// How often the writer wakes: woken per message, it would take a CPU just as the AMPC
/// publishes and the DYC wakes (measured: ampc→dyc p50 1.3×).
const WAKE: Duration = Duration::from_millis(50);

/// What the writer thread holds.
pub struct Outputs {
    pub mcap: Option<McapOut>,
    pub live: Option<LiveServer>,
    /// `ddev record`: the folder the MCAP files rotate in (None: one file, `ddev run`'s).
    pub folder: Option<Folder>,
    /// One message's JSON, reused.
    buf: Vec<u8>,
}

impl Outputs {
    /// A wire message on its topic's channel, at its header's time.
    pub fn write<T: Message>(&mut self, topic: &TopicInfo, m: &T) {
        let h = m.header();
        let (name, type_name) = (topic.name, topic.type_name);
        self.write_named(name, type_name, schema_json::<T>, h.seq, h.sim_time_ns, m);
    }

    /// Any value on a named channel (e.g. the per-tick latency the recorder derives).
    pub fn write_named(
        &mut self,
        name: &'static str,
        type_name: &'static str,
        schema: fn() -> Vec<u8>,
        seq: u64,
        time_ns: u64,
        value: &impl serde::Serialize,
    ) {
        self.buf.clear();
        if serde_json::to_writer(&mut self.buf, value).is_err() {
            return; // our own types always serialise; nothing to record otherwise
        }
        match &mut self.mcap {
            Some(out) => {
                if let Some(ch) = out.channel_named(name, type_name, schema) {
                    out.write_bytes(ch, seq, time_ns, &self.buf);
                }
            }
            None => {
                if let Some(f) = &mut self.folder {
                    f.unrecorded += 1; // paused: the disk is short of space
                }
            }
        }
        if let Some(live) = &mut self.live {
            live.publish(name, time_ns, &self.buf);
        }
    }
}

type Job = Box<dyn FnOnce(&mut Outputs) + Send>;

pub struct RecordSink {
    tx: SyncSender<Job>,
    writer: JoinHandle<Outputs>,
    mcap_path: Option<PathBuf>,
    dropped: u64,
}

/// What the writer thread leaves: the MCAP file still open (`ddev run` adds its last
/// records), and what the live view did.
pub struct Finished {
    pub mcap: Option<McapOut>,
    pub live: Option<LiveStats>,
    pub folder: Option<Folder>,
}

impl RecordSink {
    /// The writer thread, with the MCAP file (`mcap`, beginning with `attachments` and the
    /// `identity` metadata) and/or the live view (`live`).
    pub fn spawn(
        mcap: Option<&Path>,
        live: Option<LiveServer>,
        attachments: Vec<(String, Vec<u8>)>,
        identity: Vec<(&'static str, String)>,
    ) -> Self {
        let file = mcap.map(Path::to_path_buf);
        let path = file.clone();
        Self::spawn_with(path, live, None, move || {
            file.as_deref().map(|p| {
                let mut out = McapOut::create(p);
                for (name, bytes) in &attachments {
                    out.attach(name, crate::mcap_run::media_type(name), bytes);
                }
                out.identity(&identity);
                out
            })
        })
    }

    /// The writer thread with a folder of rotating files (`ddev record`) and/or the live view.
    pub fn spawn_rotating(folder: Folder, live: Option<LiveServer>) -> Self {
        Self::spawn_with(None, live, Some(folder), || None)
    }

    fn spawn_with(
        mcap_path: Option<PathBuf>,
        live: Option<LiveServer>,
        folder: Option<Folder>,
        open: impl FnOnce() -> Option<McapOut> + Send + 'static,
    ) -> Self {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(BACKLOG);
        let writer = std::thread::spawn(move || {
            ddev_runtime::rt::lowest_priority();
            let mut out = Outputs {
                mcap: open(),
                live,
                folder,
                buf: Vec::new(),
            };
            if let Some(f) = &mut out.folder {
                f.tend(&mut out.mcap); // the first file
            }
            loop {
                std::thread::sleep(WAKE);
                let more = loop {
                    match rx.try_recv() {
                        Ok(job) => job(&mut out),
                        Err(TryRecvError::Empty) => break true,
                        Err(TryRecvError::Disconnected) => break false,
                    }
                };
                // what came this wake is on disk in a chunk of its own: a crash of the
                // process loses at most the last wake's messages
                if let Some(m) = &mut out.mcap {
                    m.end_chunk();
                }
                if let Some(f) = &mut out.folder {
                    f.tend(&mut out.mcap);
                }
                if !more {
                    return out;
                }
            }
        });
        Self {
            tx,
            writer,
            mcap_path,
            dropped: 0,
        }
    }

    /// A message for `topic`'s channel.
    pub fn write<T: Message>(&mut self, topic: &TopicInfo, m: T) {
        let topic = *topic;
        self.send(Box::new(move |out: &mut Outputs| out.write(&topic, &m)));
    }

    /// A value for a named channel.
    pub fn write_named<V: serde::Serialize + schemars::JsonSchema + Send + 'static>(
        &mut self,
        name: &'static str,
        type_name: &'static str,
        seq: u64,
        time_ns: u64,
        value: V,
    ) {
        self.send(Box::new(move |out: &mut Outputs| {
            out.write_named(name, type_name, schema_json::<V>, seq, time_ns, &value)
        }));
    }

    fn send(&mut self, job: Job) {
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = self.tx.try_send(job) {
            self.dropped += 1;
        }
    }

    /// Every message written and the live view closed.
    pub fn finish(self) -> Finished {
        drop(self.tx);
        let out = self.writer.join();
        let (mut mcap, live, mut folder) = match out {
            Ok(out) => (out.mcap, out.live.map(LiveServer::close), out.folder),
            Err(_) => (
                self.mcap_path
                    .as_deref()
                    .map(|p| McapOut::failed(p, "the recording's writer thread panicked")),
                None,
                None,
            ),
        };
        if let Some(f) = &mut folder {
            f.close(&mut mcap); // each file closes itself; the lost are the folder's
            f.lost += self.dropped;
        } else if let Some(m) = &mut mcap {
            m.lost(self.dropped);
        }
        Finished { mcap, live, folder }
    }
}
