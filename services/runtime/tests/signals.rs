//! The stack's SIGINT/SIGTERM handling (`ddev_runtime::signals`), in a process of its own (a
//! signal here would end every other test of a shared binary).
#![allow(clippy::unwrap_used)]

use std::sync::Arc;
use std::time::Duration;

use ddev_runtime::{Pub, create_node, signals};

/// Making a node installs the handler; a signal sets the sticky flag and still reaches
/// iceoryx2's own handler (a node's `wait` sees it, once); a publisher waiting for
/// subscribers that never come returns at once, naming the signal, not after its timeout.
#[test]
fn a_signal_is_seen_by_every_wait_and_stays_seen() {
    let prefix = format!("ddevtest_signals_{}_", std::process::id());
    let node = create_node("test_signals", &prefix).unwrap();
    assert!(!signals::termination_requested());
    // SAFETY: raise(3) on this process; its SIGINT handler is the stack's (installed above).
    unsafe { libc::raise(libc::SIGINT) };
    assert!(signals::termination_requested());
    assert!(
        node.wait(Duration::ZERO).is_err(),
        "iceoryx2 did not see it"
    );
    assert!(
        node.wait(Duration::ZERO).is_ok(),
        "iceoryx2 reports it once"
    );
    assert!(signals::termination_requested(), "ours stays set");

    let publisher = Pub::<ddev_types::Health>::open(&node, &ddev_types::HEALTH[0]).unwrap();
    let waiting = std::time::Instant::now();
    let e = publisher
        .wait_for_subscribers(1, Duration::from_secs(30))
        .unwrap_err();
    assert!(waiting.elapsed() < Duration::from_secs(5), "{e}");
    assert!(e.to_string().contains("signal"), "{e}");

    a_blocked_semaphore_wait_returns_on_a_signal();
}

/// A thread blocked in `sem_wait` (as a node on semaphore events is) returns EINTR when a
/// termination signal reaches it, rather than being resumed by the kernel (SA_RESTART) and
/// sleeping on until a wake-up that may never come.
fn a_blocked_semaphore_wait_returns_on_a_signal() {
    use std::os::unix::thread::JoinHandleExt;
    struct Sem(Box<std::cell::UnsafeCell<libc::sem_t>>);
    // SAFETY: a POSIX semaphore is made to be shared between threads.
    unsafe impl Sync for Sem {}
    unsafe impl Send for Sem {}
    // SAFETY: sem_init on a zeroed, boxed (never moved) sem_t, shared by threads only.
    let sem = Arc::new(Sem(Box::new(std::cell::UnsafeCell::new(unsafe {
        std::mem::zeroed()
    }))));
    assert_eq!(unsafe { libc::sem_init(sem.0.get(), 0, 0) }, 0);
    let (tx, rx) = std::sync::mpsc::channel();
    let waiter = {
        let sem = Arc::clone(&sem);
        std::thread::spawn(move || {
            // SAFETY: the semaphore was initialised above and outlives this thread.
            let r = unsafe { libc::sem_wait(sem.0.get()) };
            let errno = std::io::Error::last_os_error().raw_os_error();
            let _ = tx.send((r, errno));
        })
    };
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: the thread is alive (it is blocked in sem_wait); SIGTERM's handler is the stack's.
    unsafe { libc::pthread_kill(waiter.as_pthread_t(), libc::SIGTERM) };
    let woke = rx.recv_timeout(Duration::from_secs(3));
    if woke.is_err() {
        // SAFETY: as above; the post frees the waiter so that the test ends.
        unsafe { libc::sem_post(sem.0.get()) };
    }
    waiter.join().unwrap();
    assert_eq!(
        woke,
        Ok((-1, Some(libc::EINTR))),
        "sem_wait was not interrupted"
    );
}
