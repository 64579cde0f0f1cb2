use super::*;

fn state() -> VehicleState {
    let state = State {
        vx_mps: 20.0,
        wheel_load_n: [4960.0, 4960.0, 4163.0, 4163.0],
        mu: 0.6,
        ..Default::default()
    };
    VehicleState::new(Header::default(), state)
}

#[test]
fn a_plausible_state_validates() {
    assert_eq!(state().validate(), Ok(()));
}

#[test]
fn nan_and_inf_fail_with_the_field_named() {
    let mut s = state();
    s.state.yaw_rate_radps = f64::NAN;
    assert_eq!(
        s.validate(),
        Err(ValidationError::NotFinite {
            field: "yaw_rate_radps"
        })
    );
    let mut s = state();
    s.state.wheel_speed_radps[2] = f64::INFINITY;
    assert!(matches!(
        s.validate(),
        Err(ValidationError::NotFinite {
            field: "wheel_speed_radps"
        })
    ));
}

#[test]
fn out_of_range_fields_fail() {
    let mut s = state();
    s.state.vx_mps = 500.0;
    assert!(matches!(
        s.validate(),
        Err(ValidationError::OutOfRange {
            field: "vx_mps",
            ..
        })
    ));
    let mut s = state();
    s.state.wheel_load_n[0] = -1.0;
    assert!(s.validate().is_err());

    let cmd = SteeringCmd {
        delta_rad: 2.0,
        ..Default::default()
    };
    assert!(matches!(
        cmd.validate(),
        Err(ValidationError::OutOfRange {
            field: "delta_rad",
            ..
        })
    ));
    let cmd = SteeringCmd {
        status: 200,
        ..Default::default()
    };
    assert!(cmd.validate().is_err());

    let d = ChassisDemand {
        mz_nm: f64::NEG_INFINITY,
        ..Default::default()
    };
    assert!(d.validate().is_err());
}

#[test]
fn torque_on_an_unavailable_wheel_fails() {
    let mut c = WheelTorqueCmd {
        torque_nm: [10.0, 10.0, 10.0, 10.0],
        wheel_available_mask: 0x0F,
        ..Default::default()
    };
    assert_eq!(c.validate(), Ok(()));
    c.wheel_available_mask = 0x0E;
    assert!(c.validate().is_err());
    c.torque_nm[0] = 0.0;
    assert_eq!(c.validate(), Ok(()));
    c.torque_nm[3] = 1.0e4;
    assert!(c.validate().is_err());
}

#[test]
fn can_frames_check_length_and_id_width() {
    let mut f = CanFrame {
        id: 0x7FF,
        len: 8,
        ..Default::default()
    };
    assert_eq!(f.validate(), Ok(()));
    f.id = 0x800;
    assert!(f.validate().is_err());
    f.extended = 1;
    assert_eq!(f.validate(), Ok(()));
    f.len = 9;
    assert!(f.validate().is_err());
    assert_eq!(f.payload().len(), 8);
}

#[test]
fn solver_status_round_trips() {
    for code in 0..=9u8 {
        assert_eq!(SolverStatus::from_u8(code).map(|s| s as u8), Some(code));
    }
    assert_eq!(SolverStatus::from_u8(10), None);
    assert!(SolverStatus::AlmostSolved.is_usable());
    assert!(!SolverStatus::MaxTime.is_usable());
}

/// The schema (as JSON) and one default message serialised (as JSON) of a topic's type.
struct SchemaAndSample;
impl PayloadVisitor for SchemaAndSample {
    type Out = (serde_json::Value, serde_json::Value);
    fn visit<T: Message>(self, _: crate::Topic<T>) -> Self::Out {
        let schema = serde_json::to_value(schemars::schema_for!(T)).unwrap_or_default();
        // SAFETY: a zeroed message is a value: every wire type is plain data (its docs)
        let zero: T = unsafe { std::mem::zeroed() };
        (schema, serde_json::to_value(zero).unwrap_or_default())
    }
}

#[test]
fn every_topic_has_a_payload_type_with_a_schema_its_json_follows() {
    let mut n = 0;
    for topic in crate::all_topics() {
        let (schema, sample) = visit_payload(topic, SchemaAndSample)
            .unwrap_or_else(|| panic!("{}: no message type {}", topic.name, topic.type_name));
        let properties = schema["properties"].as_object().expect("an object schema");
        let fields = sample.as_object().expect("a JSON object");
        // the JSON has exactly the schema's top-level fields, the header first among them,
        // and no padding
        let mut a: Vec<_> = properties.keys().collect();
        let mut b: Vec<_> = fields.keys().collect();
        a.sort();
        b.sort();
        assert_eq!(a, b, "{}", topic.name);
        assert!(fields.contains_key("header"), "{}", topic.name);
        assert!(!fields.contains_key("_pad"), "{}", topic.name);
        n += 1;
    }
    assert_eq!(n, crate::TOPICS.len() + 1 + crate::HEALTH.len());
    assert!(crate::find_topic("ddev/health/ampc").is_some());
    assert!(crate::find_topic("ddev/nothing").is_none());
}
