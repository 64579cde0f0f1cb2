//! The deadline misses for `ddev record`: the nodes append one JSON line per miss to the
//! spec's `deadline_log` (under systemd it grows across restarts), and the recorder follows it
//! like `tail -F` — from its end at start-up, the lines appended since each poll, a truncated
//! or replaced file read again from its start. A line that does not parse is counted; a
//! poll reads at most [`MAX_READ`], so a huge file cannot stall the recorder.

use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;

use ddev_runtime::monitor::DeadlineMiss;

/// The most one poll reads, bytes (the rest is read by the next).
const MAX_READ: u64 = 1 << 20;

pub struct DeadlineTail {
    path: PathBuf,
    offset: u64,
    /// The last line's start when it had no newline yet.
    partial: Vec<u8>,
    pub unparsed: u64,
}

impl DeadlineTail {
    /// Following `path` from its current end (a missing file: from its start once it exists).
    pub fn new(path: PathBuf) -> Self {
        let offset = std::fs::metadata(&path).map_or(0, |m| m.len());
        Self {
            path,
            offset,
            partial: Vec::new(),
            unparsed: 0,
        }
    }

    /// Every miss appended since the last poll, in order.
    pub fn poll(&mut self, mut each: impl FnMut(DeadlineMiss)) {
        let Ok(mut f) = std::fs::File::open(&self.path) else {
            return; // not there (yet)
        };
        let len = f.metadata().map_or(0, |m| m.len());
        if len < self.offset {
            (self.offset, self.partial) = (0, Vec::new()); // truncated or replaced
        }
        if len == self.offset || f.seek(SeekFrom::Start(self.offset)).is_err() {
            return;
        }
        let mut chunk = Vec::new();
        let Ok(n) = f.take(MAX_READ).read_to_end(&mut chunk) else {
            return;
        };
        self.offset += n as u64;
        self.partial.extend_from_slice(&chunk);
        let complete = match self.partial.iter().rposition(|b| *b == b'\n') {
            Some(i) => i + 1,
            None => {
                // a line that never ends is not a miss: held at most one line's bound
                if self.partial.len() > ddev_runtime::monitor::LOG_LIMITS.max_line {
                    self.partial.clear();
                    self.unparsed += 1;
                }
                return;
            }
        };
        let lines: Vec<u8> = self.partial.drain(..complete).collect();
        for line in lines.split(|b| *b == b'\n').filter(|l| !l.is_empty()) {
            match serde_json::from_slice::<DeadlineMiss>(line) {
                Ok(m) => each(m),
                Err(_) => self.unparsed += 1,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn line(tick: u64) -> String {
        let m = DeadlineMiss {
            node: "dyc".into(),
            tick,
            what: "state".into(),
            budget_us: 12_000.0,
            actual_us: Some(15_000.0),
            cause: "late input".into(),
            t_ns: tick,
        };
        format!("{}\n", serde_json::to_string(&m).unwrap_or_default())
    }

    #[test]
    fn it_follows_the_log_from_its_end_line_by_line() {
        let path = std::env::temp_dir().join(format!("ddev-tail-{}.jsonl", std::process::id()));
        std::fs::write(&path, line(1)).unwrap_or_default();
        let mut tail = DeadlineTail::new(path.clone());
        let mut got = Vec::new();
        tail.poll(|m| got.push(m.tick));
        assert!(
            got.is_empty(),
            "the misses before the start are not this recording's"
        );
        let mut f = std::fs::OpenOptions::new().append(true).open(&path).ok();
        let second = line(2);
        let (head, rest) = second.split_at(10);
        for part in [head.to_string(), format!("{rest}not json\n{}", line(3))] {
            if let Some(f) = &mut f {
                let _ = f.write_all(part.as_bytes());
            }
            tail.poll(|m| got.push(m.tick));
        }
        assert_eq!(got, [2, 3], "a half-written line waits for its end");
        assert_eq!(tail.unparsed, 1);
        std::fs::write(&path, line(4)).unwrap_or_default(); // replaced: shorter
        tail.poll(|m| got.push(m.tick));
        assert_eq!(got, [2, 3, 4]);
        let _ = std::fs::remove_file(&path);
    }
}
