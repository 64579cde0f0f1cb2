//! The DYC process: steering command k (the trigger) and state k in, chassis demand k out.

use ddev_dyc::{Dyc, DycConfig, DycInput};
use ddev_plant::Scenario;
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::loading::{load, vehicle};
use ddev_runtime::{Flow, Input, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, Sub, create_node};
use ddev_types::{CHASSIS_DEMAND, ChassisDemand, STEERING_CMD, Stage, SteeringCmd, VehicleState};

/// Wire ↔ core, in one place.
pub mod convert {
    use ddev_dyc::{DycOutput, DycStatus, LqrGains};
    use ddev_types::ChassisDemand;

    /// What the chassis demand carries of the step's output (gains and the unlimited φ̇_d
    /// stay in the process; they are zero here).
    pub fn from_wire(d: &ChassisDemand) -> DycOutput {
        DycOutput {
            fx_n: d.fx_n,
            mz_nm: d.mz_nm,
            mz_lqr_nm: 0.0,
            active: d.dyc_active == 1,
            ramp: 0.0,
            yaw_rate_ref_radps: d.yaw_rate_ref_radps,
            yaw_rate_d_radps: 0.0,
            yaw_rate_max_radps: 0.0,
            yaw_rate_error_radps: 0.0,
            phase_plane: d.phase_plane,
            gains: LqrGains {
                k: [0.0; 2],
                g_ref: [0.0; 2],
                g_delta: 0.0,
            },
            k_ff: 0.0,
            status: DycStatus::Ok,
        }
    }
}

pub fn run(spec: &RunSpec) -> anyhow::Result<()> {
    ddev_runtime::telemetry::init_tracing();
    let params = vehicle(spec)?;
    let scenario: Scenario = load(&spec.scenario)?;
    let cfg: DycConfig = load(&spec.dyc)?;
    let mut dyc = Dyc::new(&params, cfg, spec.period_s())?;
    let node = create_node("dyc", &spec.prefix)?;
    let state = Sub::<VehicleState>::open(&node, &spec.state_topic())?;
    let steering = Sub::<SteeringCmd>::open(&node, &STEERING_CMD)?;
    let out = Pub::<ChassisDemand>::open(&node, &CHASSIS_DEMAND)?;
    let mut mon = Monitor::open(&node, "dyc", spec)?;
    ddev_runtime::ready("dyc");
    out.wait_for_subscribers(spec.subscribers(1), LOCKSTEP_TIMEOUT)?;
    mon.run(&steering, Stage::DycReceived, |mon, input| {
        let Input::Sample(c) = input else {
            return Ok(Flow::Continue);
        };
        let mut header = c.header;
        let Some(s) = mon.side(&state, header.seq)? else {
            return Ok(Flow::Continue);
        };
        let s = s.state();
        let input = DycInput::from_state(&s, &scenario.speed, spec.period_s(), spec.dyc_enabled);
        let o = dyc.step_on(&input, s.validity.speed_ok());
        header.trace.stamp(Stage::DycPublished, monotonic_ns());
        out.send(ChassisDemand {
            header,
            fx_n: o.fx_n,
            mz_nm: o.mz_nm,
            delta_rad: c.delta_rad,
            yaw_rate_ref_radps: o.yaw_rate_ref_radps,
            phase_plane: o.phase_plane,
            dyc_active: u8::from(o.active),
            _pad: [0; 7],
        })?;
        mon.publish_health(&header)?;
        Ok(spec.flow_after(header.seq))
    })?;
    mon.report(&[]);
    Ok(())
}
