//! Serial lines: the GNSS receiver's device opened raw at its baud rate (the `gnss` node),
//! and the pseudo-terminal a HIL emulator writes the receiver's sentences on, its other end
//! linked where the stack expects the device (as `socat PTY,link=…` does).

use std::fs::File;
use std::io::{self, Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Raw mode (no echo, no line editing, no CR/LF translation, 8N1) at `baud` on a terminal.
fn set_raw(fd: &impl AsRawFd, baud: u32) -> io::Result<()> {
    let speed = match baud {
        4800 => libc::B4800,
        9600 => libc::B9600,
        19_200 => libc::B19200,
        38_400 => libc::B38400,
        57_600 => libc::B57600,
        115_200 => libc::B115200,
        230_400 => libc::B230400,
        460_800 => libc::B460800,
        921_600 => libc::B921600,
        _ => return Err(io::Error::other(format!("{baud} baud: not a line speed"))),
    };
    // SAFETY: a zeroed termios is a valid out-parameter; fd is an open descriptor.
    let mut t: libc::termios = unsafe { std::mem::zeroed() };
    if unsafe { libc::tcgetattr(fd.as_raw_fd(), &mut t) } != 0 {
        return Err(io::Error::last_os_error());
    }
    unsafe {
        libc::cfmakeraw(&mut t);
        libc::cfsetispeed(&mut t, speed);
        libc::cfsetospeed(&mut t, speed);
    }
    t.c_cflag |= libc::CLOCAL | libc::CREAD;
    if unsafe { libc::tcsetattr(fd.as_raw_fd(), libc::TCSANOW, &t) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// The receiver's line, read side: the device opened raw, non-blocking, at `baud`.
pub struct SerialIn {
    file: File,
}

impl SerialIn {
    /// Open `device`; a device not there yet (a HIL emulator's link made after the stack
    /// started) is waited for, up to `wait`.
    pub fn open(device: &Path, baud: u32, wait: Duration) -> io::Result<Self> {
        let start = std::time::Instant::now();
        let file = loop {
            match nonblocking().read(true).open(device) {
                Ok(f) => break f,
                Err(e) if e.kind() == io::ErrorKind::NotFound && start.elapsed() < wait => {
                    std::thread::sleep(Duration::from_millis(10));
                }
                Err(e) => return Err(e),
            }
        };
        set_raw(&file, baud)?;
        Ok(Self { file })
    }

    /// Wait up to `timeout` for bytes, then read what is there (0: none came).
    pub fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        let mut pfd = libc::pollfd {
            fd: self.file.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let ms = i32::try_from(timeout.as_millis()).unwrap_or(i32::MAX);
        // SAFETY: one valid pollfd.
        let r = unsafe { libc::poll(&mut pfd, 1, ms) };
        if r < 0 {
            let e = io::Error::last_os_error();
            return match e.kind() {
                io::ErrorKind::Interrupted => Ok(0),
                _ => Err(e),
            };
        }
        if r == 0 {
            return Ok(0);
        }
        match self.file.read(buf) {
            Ok(n) => Ok(n),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(0),
            // the writer's end closed (a pseudo-terminal whose emulator stopped): nothing came
            Err(e) if e.raw_os_error() == Some(libc::EIO) => {
                std::thread::sleep(timeout);
                Ok(0)
            }
            Err(e) => Err(e),
        }
    }
}

/// Open options with `O_NONBLOCK` and `O_NOCTTY` (a terminal never becomes ours).
fn nonblocking() -> std::fs::OpenOptions {
    use std::os::unix::fs::OpenOptionsExt;
    let mut o = std::fs::OpenOptions::new();
    o.custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY);
    o
}

/// The emulator's end of a pseudo-terminal, its other end linked at `link`.
pub struct PtyOut {
    master: File,
    /// The other end, held open so that nothing written is lost before the reader opens it.
    _slave: OwnedFd,
    link: PathBuf,
    /// Bytes not written because the reader fell behind (the terminal's buffer was full).
    pub dropped_bytes: u64,
}

impl PtyOut {
    /// A new pseudo-terminal (raw), its other end linked at `link`. An earlier run's link
    /// is replaced; anything else at `link` (a real device) is refused.
    pub fn open(link: &Path) -> io::Result<Self> {
        if let Ok(m) = std::fs::symlink_metadata(link) {
            if !m.file_type().is_symlink() {
                return Err(io::Error::other(format!(
                    "{}: exists and is not a link (a real device?): not replaced",
                    link.display()
                )));
            }
            std::fs::remove_file(link)?;
        }
        // SAFETY: posix_openpt returns a new descriptor or −1.
        let fd = unsafe { libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK) };
        if fd < 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: fd is ours, open, and owned by nothing else.
        let master = unsafe { File::from_raw_fd(fd) };
        if unsafe { libc::grantpt(fd) } != 0 || unsafe { libc::unlockpt(fd) } != 0 {
            return Err(io::Error::last_os_error());
        }
        let mut name = [0 as libc::c_char; 128];
        if unsafe { libc::ptsname_r(fd, name.as_mut_ptr(), name.len()) } != 0 {
            return Err(io::Error::last_os_error());
        }
        // SAFETY: ptsname_r wrote a NUL-terminated path into name.
        let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
            .to_string_lossy()
            .into_owned();
        let slave: OwnedFd = nonblocking().read(true).write(true).open(&path)?.into();
        set_raw(&slave, 115_200)?;
        std::os::unix::fs::symlink(&path, link)?;
        Ok(Self {
            master,
            _slave: slave,
            link: link.to_path_buf(),
            dropped_bytes: 0,
        })
    }

    /// Write what the terminal's buffer takes; the rest is counted, never waited for.
    pub fn write(&mut self, bytes: &[u8]) -> io::Result<()> {
        let mut rest = bytes;
        while !rest.is_empty() {
            match self.master.write(rest) {
                Ok(0) => break,
                Ok(n) => rest = &rest[n..],
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        self.dropped_bytes += rest.len() as u64;
        Ok(())
    }
}

impl Drop for PtyOut {
    fn drop(&mut self) {
        // the link goes with the terminal (only if it is still ours)
        if std::fs::read_link(&self.link).is_ok() {
            std::fs::remove_file(&self.link).ok();
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ddev-serial-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn what_the_emulator_writes_the_reader_reads_whole_and_raw() {
        let d = dir("line");
        let link = d.join("gnss.tty");
        let mut out = PtyOut::open(&link).unwrap();
        // written before the reader opens it: kept (the emulator holds the other end)
        out.write(b"$GNHDT,1.000,T*00\r\n").unwrap();
        let mut line = SerialIn::open(&link, 115_200, Duration::from_secs(1)).unwrap();
        out.write(b"second\r\n").unwrap();
        let mut got = Vec::new();
        let mut buf = [0u8; 64];
        for _ in 0..100 {
            let n = line.read(&mut buf, Duration::from_millis(10)).unwrap();
            got.extend_from_slice(&buf[..n]);
            if got.ends_with(b"second\r\n") {
                break;
            }
        }
        // raw: no CR/LF translation, no echo
        assert_eq!(got, b"$GNHDT,1.000,T*00\r\nsecond\r\n");
        assert_eq!(out.dropped_bytes, 0);
        // nothing more: a read waits its timeout and returns 0
        assert_eq!(line.read(&mut buf, Duration::from_millis(20)).unwrap(), 0);
        drop(out);
        assert!(
            std::fs::symlink_metadata(&link).is_err(),
            "the link outlived the emulator"
        );
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_device_is_never_replaced_and_the_link_goes_with_the_emulator() {
        let d = dir("device");
        let device = d.join("ttyUSB0");
        std::fs::write(&device, "a real device").unwrap();
        let e = PtyOut::open(&device).err().unwrap();
        assert!(e.to_string().contains("not a link"), "{e}");
        assert_eq!(std::fs::read_to_string(&device).unwrap(), "a real device");
        // an earlier run's dangling link is replaced
        let link = d.join("gnss.tty");
        std::os::unix::fs::symlink("/dev/pts/nonexistent", &link).unwrap();
        let out = PtyOut::open(&link).unwrap();
        assert!(std::fs::read_link(&link).unwrap().starts_with("/dev/pts/"));
        drop(out);
        // a device that never appears: the reader gives up after its wait
        let missing = SerialIn::open(&d.join("none"), 115_200, Duration::from_millis(30));
        assert!(missing.is_err());
        std::fs::remove_dir_all(&d).ok();
    }
}
