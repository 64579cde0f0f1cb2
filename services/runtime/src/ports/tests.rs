use super::*;
use ddev_types::{VEHICLE_STATE, VehicleState};

/// One prefix per test: tests run as threads of one process and must not share ports.
/// (iceoryx2 leaves one 16-byte management file per prefix in /dev/shm by design.)
fn prefix(tag: &str) -> String {
    format!("ddevtest_{tag}_")
}

#[test]
fn an_iceoryx2_error_keeps_its_type_as_the_source() {
    let Err(e) = create_node("test_node", "bad/prefix") else {
        panic!("a prefix with a slash is not a file name")
    };
    assert!(
        matches!(&e, RuntimeError::Iceoryx2 { op: "prefix", .. }),
        "{e:?}"
    );
    let source = std::error::Error::source(&e).expect("iceoryx2's error is kept");
    assert!(!source.to_string().is_empty());
    assert_eq!(e.to_string(), "node test_node: iceoryx2 prefix");
}

#[test]
fn a_sample_crosses_and_latest_value_wins() {
    for events in [EventKind::Socket, EventKind::Semaphore] {
        sample_crosses(events);
    }
}

fn sample_crosses(events: EventKind) {
    let tag = format!("latest_{}", events.name());
    let node = create_node_with("test_node", &prefix(&tag), events).unwrap();
    let publ = Pub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
    let sub = Sub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
    // every field of the state a different value, so a layout slip would show
    let mut state = ddev_vehicle::State::at(1.5, -2.25, 0.125, 20.0, -0.5, 0.0625);
    state.t_s = 3.0;
    state.beta_rad = -0.02;
    state.beta_rate_radps = 0.03;
    state.ax_mps2 = 0.4;
    state.ay_mps2 = -0.6;
    state.delta_rad = 0.07;
    state.wheel_speed_radps = [60.0, 61.0, 62.0, 63.0];
    state.wheel_load_n = [4000.0, 4100.0, 4200.0, 4300.0];
    state.mu = 0.85;
    state.distance_m = 42.0;
    state.validity = ddev_vehicle::Validity(0b0101);
    state.sensors_lost = 0b1001;
    state.vx_std_mps = 0.1;
    state.beta_std_rad = 0.2;
    state.yaw_std_rad = 0.3;
    state.position_std_m = 0.4;
    for k in 1..=3 {
        let mut s = VehicleState::new(ddev_types::Header::new(k, k * 10), state);
        s.state.t_s += k as f64;
        publ.send(s).unwrap();
    }
    assert!(sub.wait(Duration::from_millis(100)).unwrap());
    let got = sub.latest().unwrap().unwrap();
    assert_eq!(got.header.seq, 3, "the buffer keeps the newest");
    let mut sent = state;
    sent.t_s += 3.0;
    assert_eq!(got.state, sent, "the state crosses the wire bit for bit");
    assert!(sub.latest().unwrap().is_none());
}

/// No rogue notifier: with its publisher up, no other notifier can be made on any topic's
/// event service, so nobody else can wake its listeners.
fn no_second_notifier<T: Debug + ZeroCopySend + Copy + 'static>(node: &IoxNode, t: &Topic<T>) {
    let _producer = Pub::<T>::open(node, t).unwrap();
    let second = BareNotifier::open(node, t);
    assert!(
        second.is_err(),
        "{}: a second notifier was admitted",
        t.name
    );
}

struct NoSecondNotifier<'a>(&'a IoxNode);
impl ddev_types::PayloadVisitor for NoSecondNotifier<'_> {
    type Out = ();
    fn visit<T: ddev_types::Message>(self, topic: Topic<T>) {
        no_second_notifier::<T>(self.0, &topic);
    }
}

#[test]
fn a_rogue_notifier_is_refused_on_every_topic() {
    for events in [EventKind::Socket, EventKind::Semaphore] {
        let tag = format!("notifiers_{}", events.name());
        let node = create_node_with("test_notifiers", &prefix(&tag), events).unwrap();
        let mut checked = 0;
        for t in ddev_types::all_topics() {
            ddev_types::visit_payload(t, NoSecondNotifier(&node)).unwrap();
            checked += 1;
        }
        assert_eq!(
            checked,
            ddev_types::TOPICS.len() + 1 + ddev_types::HEALTH.len()
        );
    }
}

/// Semaphore events: a wait ends at its due time with nothing sent (the wake timer), and
/// at once when a sample is sent.
#[test]
fn a_semaphore_wait_ends_at_its_due_time_or_on_a_sample() {
    let node = create_node_with("test_sem", &prefix("semwait"), EventKind::Semaphore).unwrap();
    let publ = Pub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
    let sub = Sub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
    assert!(sub.socket_listener().is_none());
    let start = crate::clock::monotonic_ns();
    let woke = sub.wait_until(start + 30_000_000).unwrap();
    let waited = crate::clock::monotonic_ns() - start;
    assert!(!woke);
    assert!(waited >= 30_000_000, "returned after {waited} ns");
    publ.send(VehicleState::default()).unwrap();
    let start = crate::clock::monotonic_ns();
    assert!(sub.wait_until(start + 5_000_000_000).unwrap());
    assert!(crate::clock::monotonic_ns() - start < 1_000_000_000);
    assert!(sub.latest().unwrap().is_some());
}

#[test]
fn a_second_publisher_on_a_command_topic_is_refused() {
    let node = create_node("test_node2", &prefix("rogue")).unwrap();
    let _first = Pub::<VehicleState>::open(&node, &VEHICLE_STATE).unwrap();
    let second = Pub::<VehicleState>::open(&node, &VEHICLE_STATE);
    let Err(e) = second else {
        panic!("a second publisher must be refused")
    };
    assert!(e.to_string().contains("ddev/plant/vehicle_state"), "{e}");
}
