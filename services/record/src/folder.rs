//! The folder `ddev record` fills: MCAP files named `ddev-<unix seconds>-<n>.mcap` (their
//! names sort as they were begun), each closed (summary and index written) and the next begun
//! at `max_file_mib`; the oldest deleted so that the folder stays within `max_total_mib`; and
//! nothing written while the file system has less than `min_free_mib` free. Each file is whole
//! on its own: it carries the run spec and the configs as attachments and the recorder's
//! identity as metadata. Only the files of this naming are ever deleted.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ddev_stack::spec::Recording;

use crate::mcap_out::McapOut;

/// How often the free space is looked at.
const FREE_CHECK: Duration = Duration::from_secs(1);
/// How long after a failed file the next is begun.
const RETRY: Duration = Duration::from_secs(1);

pub struct Folder {
    dir: PathBuf,
    max_file: u64,
    max_total: u64,
    min_free: u64,
    /// The name's first part (the recorder's start, unix seconds) and the next file's number.
    started_unix: u64,
    next: u32,
    /// Attached to every file: (name, bytes).
    attachments: Vec<(String, Vec<u8>)>,
    identity: Vec<(&'static str, String)>,
    free_checked: Option<Instant>,
    low_on_space: bool,
    /// After a file failed (its error named once): when the next may be begun.
    retry_at: Option<Instant>,
    /// Files closed, messages in them, files deleted to stay within the total.
    pub closed: u64,
    pub messages: u64,
    pub deleted: u64,
    /// Messages not recorded: while space was short, and those the writer could not take.
    pub unrecorded: u64,
    pub lost: u64,
    /// Times the recorder paused for want of space.
    pub pauses: u64,
    /// The first error of a file or of the folder (writing goes on with the next file).
    pub error: Option<String>,
}

/// The files of the folder to delete, oldest first, so that those left plus one more file
/// of `next_file` bytes fit `max_total`. `files`: (name, bytes) of the folder's recordings.
pub fn to_delete(files: &[(String, u64)], next_file: u64, max_total: u64) -> Vec<String> {
    let mut sorted: Vec<&(String, u64)> = files.iter().collect();
    sorted.sort();
    let mut total: u64 = sorted.iter().map(|(_, b)| *b).sum::<u64>() + next_file;
    let mut out = Vec::new();
    for (name, bytes) in sorted {
        if total <= max_total {
            break;
        }
        total -= bytes;
        out.push(name.clone());
    }
    out
}

/// Whether `name` is a recording of ours (`ddev-<digits>-<digits>.mcap`).
pub fn is_recording(name: &str) -> bool {
    let Some(stem) = name
        .strip_prefix("ddev-")
        .and_then(|n| n.strip_suffix(".mcap"))
    else {
        return false;
    };
    let mut parts = stem.split('-');
    let digits =
        |p: Option<&str>| p.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()));
    digits(parts.next()) && digits(parts.next()) && parts.next().is_none()
}

/// Free bytes for an unprivileged writer on the file system of `dir`.
fn free_bytes(dir: &Path) -> std::io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes())?;
    // SAFETY: statvfs(3) with a NUL-terminated path and a zeroed out-struct it fills.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut s) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(s.f_bavail as u64 * s.f_frsize as u64)
}

impl Folder {
    /// The folder (made if missing and writable by us), the files every recording carries
    /// and the identity each file names.
    pub fn new(
        limits: &Recording,
        attachments: Vec<(String, Vec<u8>)>,
        identity: Vec<(&'static str, String)>,
    ) -> anyhow::Result<Self> {
        use anyhow::Context;
        let dir = limits.dir.clone();
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("recording.dir {}: cannot create", dir.display()))?;
        let probe = dir.join(".ddev-record-probe");
        std::fs::write(&probe, b"")
            .with_context(|| format!("recording.dir {}: cannot write", dir.display()))?;
        let _ = std::fs::remove_file(&probe);
        let started_unix = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        Ok(Self {
            dir,
            max_file: Recording::bytes(limits.max_file_mib),
            max_total: Recording::bytes(limits.max_total_mib),
            min_free: Recording::bytes(limits.min_free_mib),
            started_unix,
            next: 0,
            attachments,
            identity,
            free_checked: None,
            low_on_space: false,
            retry_at: None,
            closed: 0,
            messages: 0,
            deleted: 0,
            unrecorded: 0,
            lost: 0,
            pauses: 0,
            error: None,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// After each batch of the writer: close a full file and begin the next, pause while
    /// space is short, resume when it is back.
    pub fn tend(&mut self, mcap: &mut Option<McapOut>) {
        let was_low = self.low_on_space;
        let low = self.low_on_space();
        if low != was_low {
            ddev_runtime::errln!(
                "ddev record: {} free on {}: {}",
                if low {
                    "less than min_free_mib"
                } else {
                    "space again"
                },
                self.dir.display(),
                if low {
                    "recording paused"
                } else {
                    "recording resumed"
                }
            );
        }
        let may_begin = self.retry_at.is_none_or(|t| Instant::now() >= t);
        match mcap {
            Some(_) if low => {
                self.close(mcap);
                self.pauses += 1;
            }
            // a file that failed (full disk, removed folder, …): closed, the next in a while
            Some(m) if m.errors.error.is_some() => {
                // (the error itself was named as it happened, by `OutputErrors`)
                ddev_runtime::errln!(
                    "ddev record: {} closed after its error; the next is begun in {RETRY:?}",
                    m.path().display()
                );
                self.close(mcap);
                self.retry_at = Some(Instant::now() + RETRY);
            }
            Some(m) if m.file_bytes() >= self.max_file => {
                self.close(mcap);
                *mcap = Some(self.begin());
            }
            None if !low && may_begin => *mcap = Some(self.begin()),
            _ => {}
        }
    }

    /// Close the file being written (summary, index, fsync) and count it.
    pub fn close(&mut self, mcap: &mut Option<McapOut>) {
        if let Some(mut m) = mcap.take() {
            m.finish();
            self.messages += m.messages;
            self.closed += 1;
            if let Some(e) = &m.errors.error {
                self.error.get_or_insert_with(|| e.clone());
            }
        }
    }

    /// The free space, looked at every [`FREE_CHECK`] (unknown: not short).
    fn low_on_space(&mut self) -> bool {
        if self.free_checked.is_none_or(|t| t.elapsed() >= FREE_CHECK) {
            self.free_checked = Some(Instant::now());
            self.low_on_space = free_bytes(&self.dir).is_ok_and(|f| f < self.min_free);
        }
        self.low_on_space
    }

    /// The next file, after the oldest were deleted to make room for it.
    fn begin(&mut self) -> McapOut {
        self.make_room();
        // never over a file already there (a restart within the same second)
        let path = loop {
            let name = format!("ddev-{:010}-{:06}.mcap", self.started_unix, self.next);
            self.next += 1;
            let path = self.dir.join(name);
            if !path.exists() {
                break path;
            }
        };
        // chunks of a quarter of the file at most: it closes within one chunk of its limit
        let chunk = (self.max_file / 4).clamp(16 * 1024, mcap::WriteOptions::DEFAULT_CHUNK_SIZE);
        let mut out = McapOut::create_chunked(&path, chunk);
        for (name, bytes) in &self.attachments {
            out.attach(name, "application/toml", bytes);
        }
        let mut identity = self.identity.clone();
        identity.push(("file", self.next.to_string()));
        out.identity(&identity);
        out
    }

    fn make_room(&mut self) {
        let files: Vec<(String, u64)> = match std::fs::read_dir(&self.dir) {
            Ok(rd) => rd
                .flatten()
                .filter_map(|e| {
                    let name = e.file_name().into_string().ok()?;
                    let bytes = e.metadata().ok()?.len();
                    is_recording(&name).then_some((name, bytes))
                })
                .collect(),
            Err(_) => return,
        };
        for name in to_delete(&files, self.max_file, self.max_total) {
            match std::fs::remove_file(self.dir.join(&name)) {
                Ok(()) => self.deleted += 1,
                Err(e) if self.error.is_none() => self.error = Some(format!("{name}: {e}")),
                Err(_) => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_oldest_go_first_until_the_next_file_fits() {
        let files = [
            ("ddev-0000000200-000000.mcap".to_string(), 40),
            ("ddev-0000000100-000001.mcap".to_string(), 30),
            ("ddev-0000000100-000000.mcap".to_string(), 30),
        ];
        // 100 held + 40 next > 100: the two of the first start go, oldest first (80 left)
        assert_eq!(
            to_delete(&files, 40, 100),
            ["ddev-0000000100-000000.mcap", "ddev-0000000100-000001.mcap"]
        );
        // within 110 after the first
        assert_eq!(to_delete(&files, 40, 110), ["ddev-0000000100-000000.mcap"]);
        assert!(to_delete(&files, 40, 140).is_empty());
        assert_eq!(to_delete(&files, 0, 0).len(), 3);
    }

    #[test]
    fn only_our_own_files_count_as_recordings() {
        assert!(is_recording("ddev-1765000000-000012.mcap"));
        for other in [
            "ddev-1765000000-000012.mcap.bak",
            "notes.mcap",
            "ddev-x-1.mcap",
            "ddev-1-2-3.mcap",
            "ddev--1.mcap",
            "run.csv",
        ] {
            assert!(!is_recording(other), "{other}");
        }
    }
}
