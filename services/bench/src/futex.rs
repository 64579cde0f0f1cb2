//! The physical floor of a hop between processes: a message written in place into a shared
//! memory segment and a raw futex wake (no library), which no transport can beat. The
//! segment: a futex word (the sequence number), the publish stamp, then the payload. Used by
//! `ddev bench hop` (one hop, fan-out) and by `ddev bench latency` (a hop of the pipeline).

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

    /// Fill the payload with `fill` (the producer writing its data in place).
    pub fn fill(&self, fill: u8) {
        // SAFETY: the payload part of the mapping.
        unsafe { std::ptr::write_bytes(self.ptr.add(PAYLOAD), fill, self.len - PAYLOAD) };
    }

    /// Bump the sequence and wake up to `n` waiters.
    fn bump_and_wake(&self, n: i32) {
        self.seq().fetch_add(1, Ordering::Release);
        // SAFETY: FUTEX_WAKE on our futex word; no other arguments are read.
        unsafe { libc::syscall(libc::SYS_futex, self.seq().as_ptr(), libc::FUTEX_WAKE, n) };
    }

    /// Block until the sequence moves past `seen` (the new sequence) or `timeout` passes
    /// (None; no timeout: wait for ever).
    fn wait_past(&self, seen: u32, timeout: Option<std::time::Duration>) -> Option<u32> {
        let start = std::time::Instant::now();
        loop {
            let now = self.seq().load(Ordering::Acquire);
            if now != seen {
                return Some(now);
            }
            let ts = match timeout {
                Some(t) => {
                    let left = t.saturating_sub(start.elapsed());
                    if left.is_zero() {
                        return None;
                    }
                    Some(libc::timespec {
                        tv_sec: left.as_secs() as libc::time_t,
                        tv_nsec: left.subsec_nanos() as libc::c_long,
                    })
                }
                None => None,
            };
            let ts_ptr = ts
                .as_ref()
                .map_or(std::ptr::null(), |t| t as *const libc::timespec);
            // SAFETY: FUTEX_WAIT on our futex word while it still holds `seen`; a relative
            // timeout or none.
            unsafe {
                libc::syscall(
                    libc::SYS_futex,
                    self.seq().as_ptr(),
                    libc::FUTEX_WAIT,
                    seen,
                    ts_ptr,
                )
            };
        }
    }

    /// Write the stamps (`ready_ns` into the payload's first 8 bytes), bump the sequence, wake
    /// every waiter.
    pub fn publish(&self, stamp_ns: u64, ready_ns: u64) {
        // SAFETY: within the mapping (len ≥ PAYLOAD + 8, checked by the caller's payload
        // limits); the readers read the stamps only after the seq moved.
        unsafe {
            std::ptr::write_volatile(self.ptr.add(STAMP).cast::<u64>(), stamp_ns);
            std::ptr::write_unaligned(self.ptr.add(PAYLOAD).cast::<u64>(), ready_ns);
        }
        self.bump_and_wake(i32::MAX);
    }

    /// The pipeline's hop: copy `msg` in after the header words, bump the sequence, wake.
    pub fn publish_bytes(&self, msg: &[u8]) {
        assert!(
            PAYLOAD + msg.len() <= self.len,
            "message larger than the segment"
        );
        // SAFETY: within the mapping (checked above); the reader copies only after the seq
        // moved, and the pipeline has one message in flight per hop.
        unsafe { std::ptr::copy_nonoverlapping(msg.as_ptr(), self.ptr.add(PAYLOAD), msg.len()) };
        self.bump_and_wake(1);
    }

    /// Block until the sequence moves past `*seen` or `timeout` passes; on a new message copy
    /// it into `out`, move `*seen` and return true.
    pub fn wait_bytes(&self, seen: &mut u32, out: &mut [u8], timeout: std::time::Duration) -> bool {
        assert!(
            PAYLOAD + out.len() <= self.len,
            "message larger than the segment"
        );
        let Some(now) = self.wait_past(*seen, Some(timeout)) else {
            return false;
        };
        // SAFETY: within the mapping (checked above), written before the seq moved.
        unsafe {
            std::ptr::copy_nonoverlapping(self.ptr.add(PAYLOAD), out.as_mut_ptr(), out.len())
        };
        *seen = now;
        true
    }

    /// Block until the sequence moves past `seen`; return the new sequence and the two
    /// stamps of [`Segment::publish`].
    pub fn wait(&self, seen: u32) -> (u32, u64, u64) {
        let now = self.wait_past(seen, None).unwrap_or(seen);
        // SAFETY: within the mapping, written before the seq moved.
        let (stamp, ready) = unsafe {
            (
                std::ptr::read_volatile(self.ptr.add(STAMP).cast::<u64>()),
                std::ptr::read_unaligned(self.ptr.add(PAYLOAD).cast::<u64>()),
            )
        };
        (now, stamp, ready)
    }
}

impl Drop for Segment {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `map`.
        unsafe { libc::munmap(self.ptr.cast(), self.len) };
    }
}
