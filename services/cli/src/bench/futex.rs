//! The physical floor of a hop between processes: a message written in place into a shared
//! memory segment and a raw futex wake (no library), which no transport can beat. The
//! segment: a futex word (the sequence number), the publish stamp, then the payload.

use std::sync::atomic::{AtomicU32, Ordering};

/// A shared-memory segment of `/dev/shm/<name>`, mapped.
pub struct Segment {
    ptr: *mut u8,
    len: usize,
}

/// Byte offsets in the segment.
const SEQ: usize = 0;
const STAMP: usize = 8;
pub const PAYLOAD: usize = 16;

impl Segment {
    /// Create (`create`) or open `/dev/shm/<name>` of `len` bytes, mapped read-write.
    pub fn map(name: &str, len: usize, create: bool) -> anyhow::Result<Self> {
        use std::os::fd::AsRawFd;
        let path = std::path::Path::new("/dev/shm").join(name);
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(create)
            .truncate(create)
            .open(&path)?;
        if create {
            file.set_len(len as u64)?;
        }
        // SAFETY: a shared mapping of a file we opened, of the length we set; unmapped in Drop.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        anyhow::ensure!(ptr != libc::MAP_FAILED, "mmap {}", path.display());
        Ok(Self {
            ptr: ptr.cast(),
            len,
        })
    }

    fn seq(&self) -> &AtomicU32 {
        // SAFETY: offset 0 of a page-aligned mapping, 4 bytes, only used atomically.
        unsafe { &*self.ptr.add(SEQ).cast::<AtomicU32>() }
    }

    /// Write the payload and the stamp, bump the sequence, wake every waiter.
    pub fn publish(&self, stamp_ns: u64, fill: u8) {
        // SAFETY: within the mapping; the readers read the stamp only after the seq moved.
        unsafe {
            std::ptr::write_bytes(self.ptr.add(PAYLOAD), fill, self.len - PAYLOAD);
            std::ptr::write_volatile(self.ptr.add(STAMP).cast::<u64>(), stamp_ns);
        }
        self.seq().fetch_add(1, Ordering::Release);
        // SAFETY: FUTEX_WAKE on our futex word; no other arguments are read.
        unsafe {
            libc::syscall(
                libc::SYS_futex,
                self.seq().as_ptr(),
                libc::FUTEX_WAKE,
                i32::MAX,
            );
        }
    }

    /// Block until the sequence moves past `seen`; return the new sequence and the stamp.
    pub fn wait(&self, seen: u32) -> (u32, u64) {
        loop {
            let now = self.seq().load(Ordering::Acquire);
            if now != seen {
                // SAFETY: within the mapping, written before the seq moved.
                let stamp = unsafe { std::ptr::read_volatile(self.ptr.add(STAMP).cast::<u64>()) };
                return (now, stamp);
            }
            // SAFETY: FUTEX_WAIT on our futex word while it still holds `seen`.
            unsafe {
                libc::syscall(
                    libc::SYS_futex,
                    self.seq().as_ptr(),
                    libc::FUTEX_WAIT,
                    seen,
                    std::ptr::null::<libc::timespec>(),
                );
            }
        }
    }
}

impl Drop for Segment {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `map`.
        unsafe { libc::munmap(self.ptr.cast(), self.len) };
    }
}
