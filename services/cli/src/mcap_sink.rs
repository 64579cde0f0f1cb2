//! The recorder's side of its MCAP file: each message is handed over (a copy) to a writer
//! thread at the lowest CPU priority (nice 19) that wakes every 50 ms, encodes the JSON,
//! compresses the chunks and writes them. On a loaded machine the control nodes run first and the recording
//! catches up after; the recorder itself only copies, so it keeps draining its topics. A
//! message the writer cannot take (a backlog of [`BACKLOG`]) is counted as lost.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::thread::JoinHandle;

use ddev_types::{Message, Topic};

use crate::mcap_out::McapOut;

/// Messages waiting for the writer at most (~20 s of a run's topics).
const BACKLOG: usize = 1 << 16;

type Job = Box<dyn FnOnce(&mut McapOut) + Send>;

pub struct McapSink {
    tx: SyncSender<Job>,
    writer: JoinHandle<McapOut>,
    path: PathBuf,
    dropped: u64,
}

impl McapSink {
    pub fn spawn(path: &Path) -> Self {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(BACKLOG);
        let file = path.to_path_buf();
        let writer = std::thread::spawn(move || {
            lowest_priority();
            let mut out = McapOut::create(&file);
            // every 50 ms, whatever has come: woken per message, the writer would take a CPU
            // just as the AMPC publishes and the DYC wakes (measured: ampc→dyc p50 1.3×)
            loop {
                std::thread::sleep(std::time::Duration::from_millis(50));
                loop {
                    match rx.try_recv() {
                        Ok(job) => job(&mut out),
                        Err(std::sync::mpsc::TryRecvError::Empty) => break,
                        Err(std::sync::mpsc::TryRecvError::Disconnected) => return out,
                    }
                }
            }
        });
        Self {
            tx,
            writer,
            path: path.to_path_buf(),
            dropped: 0,
        }
    }

    /// A message for `topic`'s channel.
    pub fn write<T: Message>(&mut self, topic: &'static Topic, m: T) {
        let job: Job = Box::new(move |out: &mut McapOut| out.write(topic, &m));
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = self.tx.try_send(job) {
            self.dropped += 1;
        }
    }

    /// Every message written; the file, still open for `ddev run`'s last records.
    pub fn finish(self) -> McapOut {
        drop(self.tx);
        let mut out = match self.writer.join() {
            Ok(out) => out,
            Err(_) => McapOut::failed(&self.path, "the MCAP writer thread panicked"),
        };
        out.lost(self.dropped);
        out
    }
}

/// This thread at nice 19 (Linux: a thread's nice value is its own).
fn lowest_priority() {
    // SAFETY: gettid(2) and setpriority(2) have no memory-safety preconditions; a failure
    // leaves the thread at the process's priority, which is only slower to catch up.
    unsafe {
        let tid = libc::gettid();
        let _ = libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 19);
    }
}
