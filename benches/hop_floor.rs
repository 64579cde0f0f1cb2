//! The floor of one iceoryx2 hop between two processes on this machine: a ping process
//! publishes a stamped header and notifies, a pong process wakes on its listener, stamps the
//! receipt and answers. One-way latency = receipt stamp − send stamp (CLOCK_MONOTONIC, same
//! machine). Three ways of waiting, each 2000 round trips:
//! - back to back (the next ping right after the pong): both CPUs stay busy;
//! - paced at 100 Hz (10 ms between pings), as the control loop is: CPUs go idle in between;
//! - paced at 100 Hz with the receiver spinning on its subscriber instead of sleeping.
//!
//! `cargo run --release -p ddev-benches --bin hop_floor`

use std::time::Duration;

use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::{Pub, Sub, create_node};
use ddev_types::{Header, Stamp, Topic, TopicInfo};

const PING: Topic<Header> = Topic::new(TopicInfo {
    name: "bench/ping",
    type_name: "ddev.Header.v1",
    producer: ddev_types::NodeId::Bench,
    readers: &[],
    recorded: false,
});
const PONG: Topic<Header> = Topic::new(TopicInfo {
    name: "bench/pong",
    type_name: "ddev.Header.v1",
    producer: ddev_types::NodeId::Bench,
    readers: &[],
    recorded: false,
});
const N: usize = 2000;
/// seq marks how the pong process is to wait for the next ping.
const SPIN_FROM: u64 = 2 * N as u64;

fn pong(prefix: &str) -> anyhow::Result<()> {
    let node = create_node("pong", prefix)?;
    let ping = Sub::<Header>::open(&node, &PING)?;
    let out = Pub::<Header>::open(&node, &PONG)?;
    out.wait_for_subscribers(1, Duration::from_secs(10))?;
    let mut spin = false;
    loop {
        if !spin {
            ping.wait(Duration::from_secs(2))?;
        }
        let Some(mut h) = ping.latest()? else {
            continue;
        };
        h.trace.stamp(Stamp::AmpcReceived, monotonic_ns());
        if h.seq == u64::MAX {
            return Ok(());
        }
        spin = h.seq + 1 >= SPIN_FROM;
        out.send(h)?;
    }
}

fn percentiles(mut v: Vec<u64>) -> String {
    v.sort_unstable();
    let q = |p: f64| v[((v.len() - 1) as f64 * p) as usize] as f64 * 1e-3;
    format!(
        "p50 {:7.1} µs   p99 {:7.1} µs   p99.9 {:7.1} µs   max {:8.1} µs",
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0)
    )
}

fn main() -> anyhow::Result<()> {
    let prefix = format!("ddevbench_hop_{}_", std::process::id());
    if std::env::args().nth(1).as_deref() == Some("pong") {
        return pong(&std::env::args().nth(2).unwrap_or_default());
    }
    let node = create_node("ping", &prefix)?;
    let out = Pub::<Header>::open(&node, &PING)?;
    let back = Sub::<Header>::open(&node, &PONG)?;
    let mut child = std::process::Command::new(std::env::current_exe()?)
        .args(["pong", &prefix])
        .spawn()?;
    out.wait_for_subscribers(1, Duration::from_secs(10))?;
    println!(
        "one iceoryx2 hop between two processes (publish + notify → listener wakes), n = {N} each:"
    );
    for (name, first, pause) in [
        ("back to back           ", 0u64, Duration::ZERO),
        (
            "paced 100 Hz, sleeping ",
            N as u64,
            Duration::from_millis(10),
        ),
        (
            "paced 100 Hz, spinning ",
            SPIN_FROM,
            Duration::from_millis(10),
        ),
    ] {
        let mut one_way = Vec::with_capacity(N);
        let mut send_cost = Vec::with_capacity(N);
        for i in 0..N as u64 {
            let mut h = Header::new(first + i, 0);
            let t0 = monotonic_ns();
            h.trace.stamp(Stamp::StatePublished, t0);
            out.send(h)?;
            send_cost.push(monotonic_ns() - t0);
            let r = back.wait_for(Duration::from_secs(2), |r| r.seq == first + i)?;
            if let Some(ns) = r.trace.span_ns(Stamp::StatePublished, Stamp::AmpcReceived) {
                one_way.push(ns);
            }
            std::thread::sleep(pause);
        }
        println!("  {name} {}", percentiles(one_way));
        println!("    the send call itself   {}", percentiles(send_cost));
    }
    out.send(Header::new(u64::MAX, 0))?;
    child.wait()?;
    Ok(())
}
