//! How a topic's listeners are woken: iceoryx2's default events (a Unix datagram socket per
//! listener, which a WaitSet's epoll can wait on with a timeout) or semaphore events (an
//! unnamed process-shared semaphore in shared memory: a futex wake, no socket).
//!
//! iceoryx2 0.10's timed wait on a semaphore event polls (spin, yield, growing sleeps), so a
//! semaphore listener is only ever waited on without a timeout; the timeout comes from
//! [`WakeTimer`], a per-thread POSIX timer whose signal interrupts the semaphore wait
//! (`sem_wait` returns EINTR: the handler is installed without `SA_RESTART`).

use core::fmt::Debug;
use std::cell::Cell;
use std::sync::Once;

use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::*;
use serde::{Deserialize, Serialize};

/// The event mechanism of every service of a run (topology `events`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EventKind {
    /// [`SocketService`]: Unix datagram sockets, waited on in a WaitSet.
    #[default]
    Socket,
    /// [`SemService`]: a semaphore per listener, a blocking wait, [`WakeTimer`] deadlines.
    Semaphore,
}

impl EventKind {
    pub fn name(self) -> &'static str {
        match self {
            Self::Socket => "socket",
            Self::Semaphore => "semaphore",
        }
    }
}

impl std::str::FromStr for EventKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "socket" => Ok(Self::Socket),
            "semaphore" => Ok(Self::Semaphore),
            _ => Err(format!("events {s:?}: allowed: socket, semaphore")),
        }
    }
}

/// The service types of a run: `SocketService` (iceoryx2-0.10.0/src/service/ipc.rs) with
/// every shared-memory segment a file under the run's iceoryx2 root folder instead of a
/// POSIX shared-memory object in /dev/shm, and the event of `$event`. On tmpfs (the root is
/// always there: a run's folder in /dev/shm, or /run/ddev/iceoryx2) a file mapping is what a
/// POSIX shared-memory object is, so nothing on the data path changes; what changes is that
/// the files live in a folder only the stack's user may enter. In /dev/shm every name is
/// visible and any user may create one: a file with a predictable name (the management
/// segment of a prefix, a service's dynamic config) made by another user kept the stack from
/// starting.
macro_rules! service_in_root_folder {
    ($(#[$doc:meta])* $name:ident, $event:ty) => {
        $(#[$doc])*
        #[derive(Debug, Clone)]
        pub struct $name {}

        impl iceoryx2::service::Service for $name {
            type StaticStorage = static_storage::recommended::Ipc;
            type ConfigSerializer = serialize::recommended::Recommended;
            type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
                dynamic_storage::file::Storage<T>;
            type Bag = bag::recommended::Recommended;
            type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
                dynamic_storage::file::Storage<T>;
            type ServiceNameHasher = hash::recommended::Recommended;
            type SharedMemory = shared_memory::file::Memory<PoolAllocator>;
            type ResizableSharedMemory = resizable_shared_memory::dynamic::DynamicMemory<
                PoolAllocator,
                shared_memory::file::Memory<PoolAllocator>,
            >;
            type Connection = zero_copy_connection::file::Connection;
            type Event = $event;
            type Monitoring = monitoring::recommended::Ipc;
            type Reactor = reactor::recommended::Ipc;
            type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> =
                arc_sync_policy::single_threaded::SingleThreaded<T>;
            type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
                dynamic_storage::file::Storage<KeyType>;
            type BlackboardPayload = shared_memory::file::Memory<BumpAllocator>;
            type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
        }

        impl iceoryx2::service::internal::ServiceInternal<$name> for $name {}
    };
}

service_in_root_folder!(
    /// Socket events (iceoryx2's default): a Unix datagram socket per listener, which a
    /// WaitSet's epoll waits on with a timeout.
    SocketService,
    event::trigger::unix_datagram_socket::GenericUnixDatagramSocketTrigger<
        RelocatableCountingBitSet,
        dynamic_storage::file::Storage<event::trigger::State<RelocatableCountingBitSet, ()>>,
    >
);

service_in_root_folder!(
    /// Semaphore events: an unnamed process-shared semaphore per listener, a blocking wait,
    /// [`WakeTimer`] deadlines.
    SemService,
    event::trigger::semaphore::GenericSemaphoreTrigger<
        RelocatableCountingBitSet,
        dynamic_storage::file::Storage<
            event::trigger::State<RelocatableCountingBitSet, event::trigger::semaphore::SemaphoreMgmt>,
        >,
    >
);

/// The signal of the wake timers (one of the real-time signals, which nothing else here uses).
fn wake_signal() -> libc::c_int {
    libc::SIGRTMIN() + 3
}

extern "C" fn on_wake(_: libc::c_int) {}

/// After the due time the timer fires again every this long, until it is re-armed or
/// disarmed: a signal that lands just before the thread enters its wait is not lost for more
/// than this.
const REPEAT_NS: i64 = 500_000;

/// A POSIX timer on CLOCK_MONOTONIC that signals this thread (and only it) at an absolute
/// time, so that a blocking semaphore wait returns then. One per thread, made on first use.
pub struct WakeTimer {
    id: libc::timer_t,
}

thread_local! {
    static TIMER: Cell<Option<libc::timer_t>> = const { Cell::new(None) };
    /// Whether this thread's timer may still be armed (so a disarm is needed at all).
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

impl WakeTimer {
    /// This thread's timer.
    pub fn this_thread() -> std::io::Result<Self> {
        if let Some(id) = TIMER.get() {
            return Ok(Self { id });
        }
        static HANDLER: Once = Once::new();
        HANDLER.call_once(|| {
            // SAFETY: an empty handler is async-signal-safe; no SA_RESTART, so a semaphore
            // wait it interrupts returns EINTR.
            unsafe {
                let mut sa: libc::sigaction = std::mem::zeroed();
                sa.sa_sigaction = on_wake as *const () as usize;
                libc::sigemptyset(&mut sa.sa_mask);
                libc::sigaction(wake_signal(), &sa, std::ptr::null_mut());
            }
        });
        // SAFETY: a zeroed sigevent is valid; SIGEV_THREAD_ID targets this thread's tid.
        let id = unsafe {
            let mut ev: libc::sigevent = std::mem::zeroed();
            ev.sigev_notify = libc::SIGEV_THREAD_ID;
            ev.sigev_signo = wake_signal();
            ev.sigev_notify_thread_id = libc::gettid();
            let mut id: libc::timer_t = std::ptr::null_mut();
            if libc::timer_create(libc::CLOCK_MONOTONIC, &mut ev, &mut id) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            id
        };
        TIMER.set(Some(id));
        Ok(Self { id })
    }

    /// Signal this thread at `due_ns` (CLOCK_MONOTONIC) and every 0.5 ms after it.
    pub fn arm(&self, due_ns: u64) {
        let due_ns = due_ns.max(1);
        ARMED.set(true);
        self.set(
            libc::TIMER_ABSTIME,
            libc::timespec {
                tv_sec: (due_ns / 1_000_000_000) as libc::time_t,
                tv_nsec: (due_ns % 1_000_000_000) as libc::c_long,
            },
            REPEAT_NS,
        );
    }

    pub fn disarm(&self) {
        ARMED.set(false);
        self.set(
            0,
            libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            },
            0,
        );
    }

    /// Disarm this thread's timer if it may be armed (no syscall otherwise): what a node
    /// calls once it has acted on a wake-up of [`crate::Sub::wait_until_armed`].
    pub fn disarm_this_thread() {
        if let (true, Some(id)) = (ARMED.get(), TIMER.get()) {
            Self { id }.disarm();
        }
    }

    fn set(&self, flags: libc::c_int, value: libc::timespec, repeat_ns: i64) {
        let spec = libc::itimerspec {
            it_interval: libc::timespec {
                tv_sec: 0,
                tv_nsec: repeat_ns as libc::c_long,
            },
            it_value: value,
        };
        // SAFETY: `id` is this thread's live timer; the specs are plain values.
        unsafe { libc::timer_settime(self.id, flags, &spec, std::ptr::null_mut()) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::monotonic_ns;

    #[test]
    fn event_kinds_parse_by_name_and_refuse_others() {
        for k in [EventKind::Socket, EventKind::Semaphore] {
            assert_eq!(k.name().parse::<EventKind>(), Ok(k));
        }
        assert!("futex".parse::<EventKind>().unwrap_err().contains("socket"));
    }

    /// What a node does after a wake-up of `Sub::wait_until_armed`: `disarm_this_thread`
    /// leaves no signal behind to interrupt the thread's next blocking call.
    #[test]
    fn a_timer_disarmed_after_the_wake_up_signals_nothing_later() {
        std::thread::spawn(|| {
            let timer = WakeTimer::this_thread().unwrap();
            let mut fds = [0; 2];
            // SAFETY: plain pipe(2) on our own descriptors.
            assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
            let poll_60ms = || {
                let mut p = libc::pollfd {
                    fd: fds[0],
                    events: libc::POLLIN,
                    revents: 0,
                };
                // SAFETY: one valid pollfd; poll(2) is never restarted after a signal
                let r = unsafe { libc::poll(&mut p, 1, 60) };
                (r, std::io::Error::last_os_error().raw_os_error())
            };
            // left armed: the signal comes at the due time and ends the poll
            timer.arm(monotonic_ns() + 20_000_000);
            assert_eq!(poll_60ms(), (-1, Some(libc::EINTR)));
            // (it repeats every 0.5 ms past its due time until disarmed)
            WakeTimer::disarm_this_thread();
            std::thread::sleep(std::time::Duration::from_millis(2));
            // disarmed before the due time: the poll runs its 60 ms out
            timer.arm(monotonic_ns() + 20_000_000);
            WakeTimer::disarm_this_thread();
            assert_eq!(poll_60ms().0, 0);
            // disarming a disarmed timer is nothing
            WakeTimer::disarm_this_thread();
            assert_eq!(poll_60ms().0, 0);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn the_wake_timer_interrupts_a_blocking_wait_at_its_due_time() {
        std::thread::spawn(|| {
            let timer = WakeTimer::this_thread().unwrap();
            let start = monotonic_ns();
            timer.arm(start + 20_000_000);
            // a blocking read of a pipe nobody writes: only the signal ends it
            let mut fds = [0; 2];
            // SAFETY: plain pipe(2) and read(2) on our own descriptors.
            let r = unsafe {
                libc::pipe(fds.as_mut_ptr());
                let mut b = 0u8;
                libc::read(fds[0], (&mut b as *mut u8).cast(), 1)
            };
            let err = std::io::Error::last_os_error();
            timer.disarm();
            let waited = monotonic_ns() - start;
            assert_eq!(r, -1);
            assert_eq!(err.raw_os_error(), Some(libc::EINTR));
            assert!(waited >= 20_000_000, "woke after {waited} ns");
        })
        .join()
        .unwrap();
    }
}
