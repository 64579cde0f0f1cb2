//! The stack's SIGINT/SIGTERM handling (`ddev_runtime::signals`), in a process of its own (a
//! signal here would end every other test of a shared binary).
#![allow(clippy::unwrap_used)]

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
}
