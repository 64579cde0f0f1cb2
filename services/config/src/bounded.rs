//! Files read back with a bound. Every file the stack reads that it did not just write
//! itself — a config, a log, a trace, a recording, a replayed bus log — may be huge, endless
//! (a symlink to `/dev/zero` or `/dev/full`), a FIFO no one writes, or garbage. A reader here
//! opens without blocking, takes regular files only, reads at most its limit, and says what
//! it skipped; every error names the file.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// Why a file was not read (or not all of it).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{file}: cannot read: {cause}")]
    Io {
        file: PathBuf,
        cause: std::io::Error,
    },
    #[error("{file}: not a regular file ({kind}): not read")]
    NotRegular { file: PathBuf, kind: &'static str },
    #[error("{file}: larger than the {limit} bytes allowed: not read")]
    TooLarge { file: PathBuf, limit: u64 },
    #[error("{file}: not UTF-8 text")]
    NotText { file: PathBuf },
}

/// Open `path` for reading: without blocking on a FIFO, and only if it is a regular file.
pub fn open(path: &Path) -> Result<File, ReadError> {
    let io = |cause| ReadError::Io {
        file: path.to_path_buf(),
        cause,
    };
    let file = read_options().open(path).map_err(io)?;
    let kind = file.metadata().map_err(io)?.file_type();
    if kind.is_file() {
        return Ok(file);
    }
    Err(ReadError::NotRegular {
        file: path.to_path_buf(),
        kind: kind_of(kind),
    })
}

/// Options to open for reading that do not wait for a writer on a FIFO. Windows (where the
/// FMU's library reads its resources) has no FIFO in the file system, so a plain open is as
/// safe there.
fn read_options() -> std::fs::OpenOptions {
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    options
}

/// What a file that is not a regular one is, in words.
pub(crate) fn kind_of(kind: std::fs::FileType) -> &'static str {
    if kind.is_dir() {
        return "a folder";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        match () {
            _ if kind.is_char_device() => return "a character device",
            _ if kind.is_block_device() => return "a block device",
            _ if kind.is_fifo() => return "a FIFO",
            _ if kind.is_socket() => return "a socket",
            _ => {}
        }
    }
    "not a file"
}

/// The whole of `path`, at most `limit` bytes (a larger file is refused, not cut).
pub fn read(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    let file = open(path)?;
    // a file already over the limit is refused before a byte of it is read
    if file.metadata().is_ok_and(|m| m.len() > limit) {
        return Err(ReadError::TooLarge {
            file: path.to_path_buf(),
            limit,
        });
    }
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|cause| ReadError::Io {
            file: path.to_path_buf(),
            cause,
        })?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge {
            file: path.to_path_buf(),
            limit,
        });
    }
    Ok(bytes)
}

/// [`read`] as UTF-8 text.
pub fn read_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    String::from_utf8(read(path, limit)?).map_err(|_| ReadError::NotText {
        file: path.to_path_buf(),
    })
}

/// The bounds of a line-by-line read.
#[derive(Debug, Clone, Copy)]
pub struct LineLimits {
    /// A longer line is skipped (and counted), never held.
    pub max_line: usize,
    /// The read stops after this many bytes (and says so).
    pub max_total: u64,
}

/// What a line-by-line read met besides its lines.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LineReport {
    pub lines: u64,
    pub too_long: u64,
    pub not_text: u64,
    /// The read stopped at [`LineLimits::max_total`] before the end of the file.
    pub cut: bool,
}

impl LineReport {
    /// What was skipped, for a message naming the file (`None`: nothing).
    pub fn skipped(&self, limits: LineLimits) -> Option<String> {
        let mut parts = Vec::new();
        if self.too_long > 0 {
            parts.push(format!(
                "{} line(s) over {} bytes skipped",
                self.too_long, limits.max_line
            ));
        }
        if self.not_text > 0 {
            parts.push(format!("{} line(s) not UTF-8 skipped", self.not_text));
        }
        if self.cut {
            parts.push(format!("only its first {} bytes read", limits.max_total));
        }
        (!parts.is_empty()).then(|| parts.join(", "))
    }
}

/// Each line of `path` (without its newline, UTF-8, within the limits), in order, with its
/// 1-based number. Memory stays within one line of `max_line` bytes whatever the file holds.
pub fn for_each_line(
    path: &Path,
    limits: LineLimits,
    each: impl FnMut(u64, &str),
) -> Result<LineReport, ReadError> {
    let file = open(path)?;
    each_line_of(BufReader::with_capacity(64 * 1024, file), limits, each).map_err(|cause| {
        ReadError::Io {
            file: path.to_path_buf(),
            cause,
        }
    })
}

/// [`for_each_line`] over any reader.
pub fn each_line_of(
    mut reader: impl BufRead,
    limits: LineLimits,
    mut each: impl FnMut(u64, &str),
) -> std::io::Result<LineReport> {
    let mut report = LineReport::default();
    let mut line: Vec<u8> = Vec::with_capacity(limits.max_line.min(64 * 1024));
    let mut skipping = false;
    let mut total = 0u64;
    let mut number = 0u64;
    let mut end_line = |line: &mut Vec<u8>, skipping: &mut bool, report: &mut LineReport| {
        number += 1;
        if std::mem::take(skipping) {
            report.too_long += 1;
        } else {
            match std::str::from_utf8(line) {
                Ok(text) => {
                    report.lines += 1;
                    each(number, text.strip_suffix('\r').unwrap_or(text));
                }
                Err(_) => report.not_text += 1,
            }
        }
        line.clear();
    };
    loop {
        if total >= limits.max_total {
            report.cut = !reader.fill_buf()?.is_empty();
            // a line already too long counts as such; a shorter one is part of what was cut
            report.too_long += u64::from(skipping);
            break;
        }
        let buf = reader.fill_buf()?;
        if buf.is_empty() {
            if !line.is_empty() || skipping {
                end_line(&mut line, &mut skipping, &mut report);
            }
            break;
        }
        let room = usize::try_from(limits.max_total - total).unwrap_or(usize::MAX);
        let buf = &buf[..buf.len().min(room)];
        let (chunk, newline) = match buf.iter().position(|b| *b == b'\n') {
            Some(i) => (&buf[..i], Some(i + 1)),
            None => (buf, None),
        };
        if !skipping && line.len() + chunk.len() <= limits.max_line {
            line.extend_from_slice(chunk);
        } else {
            skipping = true;
            line.clear();
        }
        let used = newline.unwrap_or(chunk.len());
        reader.consume(used);
        total += used as u64;
        if newline.is_some() {
            end_line(&mut line, &mut skipping, &mut report);
        }
    }
    Ok(report)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const LIMITS: LineLimits = LineLimits {
        max_line: 8,
        max_total: 1 << 20,
    };

    fn lines_of(bytes: &[u8], limits: LineLimits) -> (Vec<String>, LineReport) {
        let mut got = Vec::new();
        let r = each_line_of(bytes, limits, |_, l| got.push(l.to_string())).unwrap();
        (got, r)
    }

    #[test]
    fn long_lines_and_bad_bytes_are_skipped_and_counted() {
        let (got, r) = lines_of(b"ab\nthis one is long\n\xff\xfe\ncd\r\nlast", LIMITS);
        assert_eq!(got, ["ab", "cd", "last"]);
        assert_eq!((r.lines, r.too_long, r.not_text, r.cut), (3, 1, 1, false));
        assert_eq!(
            r.skipped(LIMITS).unwrap(),
            "1 line(s) over 8 bytes skipped, 1 line(s) not UTF-8 skipped"
        );
    }

    #[test]
    fn an_endless_stream_is_read_to_the_limit_only() {
        let limits = LineLimits {
            max_line: 64,
            max_total: 10_000,
        };
        // /dev/zero's kind of content: no newline ever
        let (got, r) = lines_of(&vec![0u8; 50_000], limits);
        assert!(got.is_empty());
        assert!(r.cut);
        assert_eq!(r.too_long, 1);
        let (got, r) = lines_of("x\n".repeat(10_000).as_bytes(), limits);
        assert_eq!(got.len(), 5000);
        assert!(r.cut);
    }

    #[test]
    fn devices_fifos_and_large_files_are_refused_naming_the_file() {
        let e = read(Path::new("/dev/zero"), 10).unwrap_err().to_string();
        assert_eq!(
            e,
            "/dev/zero: not a regular file (a character device): not read"
        );
        let dir = std::env::temp_dir().join(format!("ddev-bounded-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("fifo");
        let c = std::ffi::CString::new(fifo.to_string_lossy().as_bytes()).unwrap();
        // SAFETY: mkfifo(3) with a valid C string.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = read(&fifo, 10).unwrap_err().to_string();
        assert!(
            e.ends_with("fifo: not a regular file (a FIFO): not read"),
            "{e}"
        );
        let big = dir.join("big");
        std::fs::write(&big, [b'a'; 11]).unwrap();
        let e = read(&big, 10).unwrap_err().to_string();
        assert!(
            e.ends_with("big: larger than the 10 bytes allowed: not read"),
            "{e}"
        );
        assert_eq!(read(&big, 11).unwrap().len(), 11);
        std::fs::remove_dir_all(&dir).ok();
    }
}
