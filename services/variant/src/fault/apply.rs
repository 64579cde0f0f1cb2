//! Where each `--fault` goes: the emulated vehicle's faults into the scenario (`ddev sim`'s
//! set-up, or `[[faults]]` tables appended to `ddev run`'s scenario file), the node faults
//! into the run spec, the signals into `ddev run`'s schedule. The one place a fault kind is
//! matched after parsing.

use ddev_types::NodeId;
use std::time::Duration;

use ddev_plant::{FaultKind, FaultSpec, SensorFault, SensorFaultKind};
use ddev_sim::SimSetup;
use ddev_stack::RunSpec;

use super::Fault;

/// `ddev sim`'s set-up: actuator and sensor faults join the scenario; `solver:` sets the
/// solver fault period. Returns the faults a single process cannot inject.
pub fn apply_to_setup(faults: &[Fault], setup: &mut SimSetup) {
    for f in faults {
        match f {
            Fault::Actuator(a) => setup.scenario.faults.push(*a),
            Fault::Sensor(s) => setup.scenario.sensor_faults.push(*s),
            Fault::Solver { every } => setup.solver_fault_every = *every,
            _ => {}
        }
    }
}

/// The vehicle side's faults as scenario tables (`ddev run` appends them to the plant's
/// scenario file); empty when there are none.
pub fn scenario_tables(faults: &[Fault]) -> Vec<String> {
    faults
        .iter()
        .filter_map(|f| match f {
            Fault::Actuator(a) => Some(to_toml(a)),
            Fault::Sensor(s) => Some(sensor_to_toml(s)),
            _ => None,
        })
        .collect()
}

/// The node faults of `ddev run`: solver faults, a crash, a delay, a garbage window (in
/// ticks of `period_s`).
pub fn apply_to_spec(faults: &[Fault], spec: &mut RunSpec, period_s: f64) {
    for f in faults {
        match f {
            Fault::Solver { every } => spec.solver_fault_every = *every,
            Fault::Crash(c) => spec.crash = Some(c.clone()),
            Fault::Delay(d) => spec.delay = Some(d.clone()),
            Fault::Garbage { from_s, to_s } => {
                let tick = |t: f64| (t / period_s).round() as u64;
                spec.ampc_garbage_ticks = Some((tick(*from_s), tick(*to_s)));
            }
            _ => {}
        }
    }
}

/// A signal `--fault kill:`/`stop:` sends, `at` after the plant started.
pub struct Signal {
    pub at: Duration,
    pub node: NodeId,
    pub signal: libc::c_int,
    pub what: &'static str,
}

/// The signals of `kill:` and `stop:` faults, in time order.
pub fn signal_schedule(faults: &[Fault]) -> Vec<Signal> {
    let at = Duration::from_secs_f64;
    let mut s = Vec::new();
    for f in faults {
        match f {
            Fault::Kill { node, at_s } => s.push(Signal {
                at: at(*at_s),
                node: *node,
                signal: libc::SIGKILL,
                what: "SIGKILL",
            }),
            Fault::Stop { node, at_s, for_s } => {
                s.push(Signal {
                    at: at(*at_s),
                    node: *node,
                    signal: libc::SIGSTOP,
                    what: "SIGSTOP",
                });
                s.push(Signal {
                    at: at(at_s + for_s),
                    node: *node,
                    signal: libc::SIGCONT,
                    what: "SIGCONT",
                });
            }
            _ => {}
        }
    }
    s.sort_by_key(|x| x.at);
    s
}

/// A fault as a scenario's `[[faults]]` table (appended to the run's scenario file).
pub fn to_toml(f: &FaultSpec) -> String {
    let kind = match f.kind {
        FaultKind::Motor => "motor",
        FaultKind::SilentInverter => "silent_inverter",
        FaultKind::BadCrc => "bad_crc",
        FaultKind::SteeringStuck => "steering_stuck",
        FaultKind::SteeringFree => "steering_free",
        FaultKind::SteeringSilent => "steering_silent",
    };
    let mut t = format!("\n[[faults]]\nkind = \"{kind}\"\n");
    if let Some(w) = f.wheel {
        t.push_str(&format!(
            "wheel = \"{}\"\n",
            ["FL", "FR", "RL", "RR"][w.index()]
        ));
    }
    t.push_str(&format!("at_s = {:?}\n", f.at_s));
    if let Some(u) = f.until_s {
        t.push_str(&format!("until_s = {u:?}\n"));
    }
    t
}

/// A sensor fault as a scenario's `[[sensor_faults]]` table.
pub fn sensor_to_toml(f: &SensorFault) -> String {
    let kind = match f.kind {
        SensorFaultKind::Stop => "stop",
        SensorFaultKind::Nan => "nan",
        SensorFaultKind::Jump => "jump",
    };
    let mut t = format!(
        "\n[[sensor_faults]]\nsensor = \"{}\"\nkind = \"{kind}\"\nat_s = {:?}\noffset = {:?}\n",
        f.sensor.name(),
        f.at_s,
        f.offset
    );
    if let Some(u) = f.until_s {
        t.push_str(&format!("until_s = {u:?}\n"));
    }
    t
}
