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
