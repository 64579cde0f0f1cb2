//! Files the stack writes. A name in an output folder may have been made a FIFO (an open
//! for writing would wait for a reader for ever, deaf to signals), a device (`/dev/zero`
//! takes every byte and reports a size no writer expects) or a link by the time it is
//! written. A writer here opens without blocking and writes only to a regular file; anything
//! else is refused with what it is, and the caller names the file and goes on.

use std::fs::File;
use std::io::Write;
use std::path::Path;

/// How an existing file is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Open {
    /// Emptied first.
    Truncate,
    /// Written at its end.
    Append,
}

/// Open `path` for writing (created with `mode`, less the umask, if missing): never blocking
/// in `open`, and only a regular file.
pub fn create_with_mode(path: &Path, open: Open, mode: u32) -> std::io::Result<File> {
    let file = match write_options(open, mode).open(path) {
        Ok(f) => f,
        Err(e) if no_reader(&e) => {
            let kind = std::fs::metadata(path).map(|m| crate::bounded::kind_of(m.file_type()));
            return Err(std::io::Error::other(format!(
                "not a regular file ({}): not written",
                kind.unwrap_or("not a file")
            )));
        }
        Err(e) => return Err(e),
    };
    let kind = file.metadata()?.file_type();
    if !kind.is_file() {
        return Err(std::io::Error::other(format!(
            "not a regular file ({}): not written",
            crate::bounded::kind_of(kind)
        )));
    }
    if open == Open::Truncate {
        file.set_len(0)?;
    }
    blocking(&file);
    Ok(file)
}

/// Options to open for writing that never wait in `open`: on Unix without blocking, created
/// with `mode`. Windows (the FMU's library for it) has no FIFO in the file system and no
/// mode bits, so plain options are as safe there.
fn write_options(open: Open, mode: u32) -> std::fs::OpenOptions {
    let mut options = std::fs::OpenOptions::new();
    options
        .write(true)
        .create(true)
        .append(open == Open::Append);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        // a FIFO is not emptied: the caller's check refuses it first
        options.custom_flags(libc::O_NONBLOCK).mode(mode);
    }
    #[cfg(not(unix))]
    let _ = mode;
    options
}

/// Whether opening failed because the file is a FIFO no one reads (ENXIO without blocking).
#[cfg(unix)]
fn no_reader(e: &std::io::Error) -> bool {
    e.raw_os_error() == Some(libc::ENXIO)
}

/// Windows has no FIFO in the file system to fail on.
#[cfg(not(unix))]
fn no_reader(_: &std::io::Error) -> bool {
    false
}

/// Writes block as on any file from here on (a regular file never waits for a reader).
#[cfg(unix)]
fn blocking(file: &File) {
    use std::os::unix::io::AsRawFd;
    // SAFETY: fcntl(2) on a descriptor the caller owns.
    unsafe {
        let flags = libc::fcntl(file.as_raw_fd(), libc::F_GETFL);
        if flags >= 0 {
            libc::fcntl(file.as_raw_fd(), libc::F_SETFL, flags & !libc::O_NONBLOCK);
        }
    }
}

/// Windows opened the file blocking already.
#[cfg(not(unix))]
fn blocking(_: &File) {}

/// [`create_with_mode`] with mode 0666 less the umask.
pub fn create(path: &Path, open: Open) -> std::io::Result<File> {
    create_with_mode(path, open, 0o666)
}

/// The whole of `bytes` as the new content of `path` (a regular file).
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> std::io::Result<()> {
    create(path, Open::Truncate)?.write_all(bytes.as_ref())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fifo_or_a_device_is_refused_without_blocking_and_a_file_is_written() {
        use std::os::unix::fs::OpenOptionsExt;
        let dir = std::env::temp_dir().join(format!("ddev-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo(3) with a valid C string.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        // no reader: the open fails at once instead of waiting for one
        let e = write(&fifo, b"x").unwrap_err().to_string();
        assert!(e.contains("a FIFO"), "{e}");
        // a reader there: opened, then refused as a FIFO
        let reader = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(&fifo)
            .unwrap();
        let e = write(&fifo, b"x").unwrap_err().to_string();
        assert!(e.contains("a FIFO"), "{e}");
        drop(reader);
        let e = write(Path::new("/dev/zero"), b"x").unwrap_err().to_string();
        assert!(e.contains("a character device"), "{e}");
        let file = dir.join("file");
        write(&file, b"longer text").unwrap();
        write(&file, b"short").unwrap();
        create(&file, Open::Append)
            .unwrap()
            .write_all(b"+")
            .unwrap();
        assert_eq!(std::fs::read(&file).unwrap(), b"short+");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
