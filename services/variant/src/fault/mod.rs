//! `--fault <spec>`: the faults a user injects to reproduce a failure case, one grammar for
//! `ddev sim` and `ddev run` (repeatable):
//!
//! | spec | what | where |
//! |---|---|---|
//! | `motor:RL@1.0[..2.5]` | hub motor RL fails at t = 1.0 s (until 2.5 s): no torque, Fault = 1 in its feedback | sim, run |
//! | `silent:FR@1.0[..2.5]` | inverter FR sends no feedback frames | sim, run |
//! | `crc:FL@1.0[..1.5]` | FL's torque command frames arrive with a bad CRC | sim, run |
//! | `steering:stuck@1.0[..2.5]` | the steering actuator jams (`free`: castors freely; `silent`: its ECU falls silent) | sim, run |
//! | `solver:every=10` | every 10th AMPC QP ends at its iteration limit (fallback command) | sim, run |
//! | `kill:ampc@2.0` | SIGKILL the node 2.0 s after the run starts (the supervisor restarts it) | run, realtime |
//! | `stop:dyc@2.0+0.5` | SIGSTOP the node at 2.0 s, SIGCONT 0.5 s later | run, realtime |
//! | `garbage:ampc@1.0..1.5` | the AMPC publishes garbage (NaN, Inf, 1e300, unknown status, repeated seq) | run |
//! | `crash:ampc@200` | the node exits with a failure at tick 200, once | run, realtime |
//! | `delay:ampc=15@every 100` | the node's work on ticks 100, 200, … takes 15 ms longer | run |
//! | `sensor:imu=stop@2.0[..2.5]` | a sensor (imu, wheel_speed, steering, gnss) stops, sends NaN (`=nan`) or jumps (`=jump`, +5 on its main channel) | sim, run |

mod apply;

pub use apply::{Signal, apply_to_setup, apply_to_spec, scenario_tables, signal_schedule};
#[cfg(test)]
use apply::{sensor_to_toml, to_toml};
use ddev_plant::{FaultKind, FaultSpec, SensorFault, SensorFaultKind, SensorKind, Wheel};
use ddev_stack::spec::{Crash, Delay};
use ddev_types::NodeId;

/// One injected fault.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// A fault of the emulated vehicle side (scenario `[[faults]]`).
    Actuator(FaultSpec),
    /// Every n-th AMPC QP ends at its iteration limit.
    Solver {
        every: u64,
    },
    /// SIGKILL a node at a time after the start.
    Kill {
        node: NodeId,
        at_s: f64,
    },
    /// SIGSTOP a node at a time, SIGCONT after a while.
    Stop {
        node: NodeId,
        at_s: f64,
        for_s: f64,
    },
    /// The AMPC publishes garbage between two times.
    Garbage {
        from_s: f64,
        to_s: f64,
    },
    Crash(Crash),
    Delay(Delay),
    /// A sensor stops, sends NaN or jumps (scenario `[[sensor_faults]]`).
    Sensor(SensorFault),
}

/// Every kind of fault, one place for the error messages and the `--fault` help.
macro_rules! usage {
    () => {
        "motor:WHEEL@T[..T2], silent:WHEEL@T[..T2], crc:WHEEL@T[..T2], \
         steering:stuck|free|silent@T[..T2], solver:every=N, \
         sensor:SENSOR=stop|nan|jump@T[..T2]; with `ddev run` also kill:NODE@T, stop:NODE@T+D, \
         garbage:ampc@T..T2, crash:NODE@TICK, delay:NODE=MS[@every N]"
    };
}
const USAGE: &str = usage!();

/// The help line of `--fault`.
pub const HELP: &str = concat!(
    "Inject a fault (repeatable), e.g. motor:RL@1.0..2.5; every kind: ",
    usage!()
);

fn seconds(s: &str, what: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim_end_matches('s')
        .parse()
        .map_err(|_| format!("{what} {s:?}: not a number of seconds"))?;
    if !(v.is_finite() && (0.0..=86_400.0).contains(&v)) {
        return Err(format!("{what} {s:?}: allowed [0, 86400] s"));
    }
    Ok(v)
}

fn node(s: &str) -> Result<NodeId, String> {
    s.parse().map_err(|e: ddev_types::NotANode| e.to_string())
}

/// `T[..T2]`: from T (to T2).
fn window(times: &str) -> Result<(f64, Option<f64>), String> {
    let (at, until) = match times.split_once("..") {
        Some((a, u)) => (seconds(a, "start")?, Some(seconds(u, "end")?)),
        None => (seconds(times, "start")?, None),
    };
    if until.is_some_and(|u| u <= at) {
        return Err(format!("{times:?}: the end must come after the start"));
    }
    Ok((at, until))
}

fn sensor(rest: &str) -> Result<Fault, String> {
    let usage = || format!("{rest:?}: expected SENSOR=stop|nan|jump@T[..T2], e.g. imu=stop@2.0");
    let (what, times) = rest.split_once('@').ok_or_else(usage)?;
    let (name, kind) = what.split_once('=').ok_or_else(usage)?;
    let sensor = SensorKind::parse(name).ok_or_else(|| {
        let names: Vec<_> = SensorKind::ALL.iter().map(|k| k.name()).collect();
        format!("{name:?}: not a sensor ({})", names.join(", "))
    })?;
    let kind = match kind {
        "stop" => SensorFaultKind::Stop,
        "nan" => SensorFaultKind::Nan,
        "jump" => SensorFaultKind::Jump,
        _ => return Err(usage()),
    };
    let (at_s, until_s) = window(times)?;
    Ok(Fault::Sensor(SensorFault {
        sensor,
        kind,
        at_s,
        until_s,
        offset: 5.0,
    }))
}

fn actuator(kind: FaultKind, rest: &str) -> Result<Fault, String> {
    let (wheel, times) = rest
        .split_once('@')
        .ok_or_else(|| format!("{rest:?}: expected WHEEL@T[..T2], e.g. RL@1.0"))?;
    let wheel = Wheel::parse(wheel).ok_or_else(|| format!("{wheel:?}: not FL, FR, RL or RR"))?;
    let (at, until) = window(times)?;
    Ok(Fault::Actuator(FaultSpec {
        kind,
        wheel: Some(wheel),
        at_s: at,
        until_s: until,
    }))
}

fn steering(rest: &str) -> Result<Fault, String> {
    let usage = || format!("{rest:?}: expected stuck|free|silent@T[..T2], e.g. stuck@1.0");
    let (how, times) = rest.split_once('@').ok_or_else(usage)?;
    let kind = match how {
        "stuck" => FaultKind::SteeringStuck,
        "free" => FaultKind::SteeringFree,
        "silent" => FaultKind::SteeringSilent,
        _ => return Err(usage()),
    };
    let (at_s, until_s) = window(times)?;
    Ok(Fault::Actuator(FaultSpec {
        kind,
        wheel: None,
        at_s,
        until_s,
    }))
}

impl std::str::FromStr for Fault {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| format!("{s:?}: expected KIND:ARGS, one of {USAGE}"))?;
        match kind {
            "motor" => actuator(FaultKind::Motor, rest),
            "silent" => actuator(FaultKind::SilentInverter, rest),
            "crc" => actuator(FaultKind::BadCrc, rest),
            "steering" => steering(rest),
            "solver" => {
                let n = rest
                    .strip_prefix("every=")
                    .and_then(|n| n.parse::<u64>().ok())
                    .filter(|n| *n >= 1)
                    .ok_or_else(|| format!("{rest:?}: expected every=N with N >= 1"))?;
                Ok(Fault::Solver { every: n })
            }
            "kill" => {
                let (n, at) = rest
                    .split_once('@')
                    .ok_or_else(|| format!("{rest:?}: expected NODE@T, e.g. ampc@2.0"))?;
                Ok(Fault::Kill {
                    node: node(n)?,
                    at_s: seconds(at, "time")?,
                })
            }
            "stop" => {
                let (n, times) = rest
                    .split_once('@')
                    .ok_or_else(|| format!("{rest:?}: expected NODE@T+D, e.g. dyc@2.0+0.5"))?;
                let (at, d) = times
                    .split_once('+')
                    .ok_or_else(|| format!("{times:?}: expected T+D, e.g. 2.0+0.5"))?;
                Ok(Fault::Stop {
                    node: node(n)?,
                    at_s: seconds(at, "time")?,
                    for_s: seconds(d, "duration")?,
                })
            }
            "garbage" => {
                let (from, to) = rest
                    .strip_prefix("ampc@")
                    .and_then(|t| t.split_once(".."))
                    .ok_or_else(|| format!("{rest:?}: expected ampc@T..T2 (the AMPC only)"))?;
                let (from_s, to_s) = (seconds(from, "start")?, seconds(to, "end")?);
                if to_s <= from_s {
                    return Err(format!("{rest:?}: the end must come after the start"));
                }
                Ok(Fault::Garbage { from_s, to_s })
            }
            "crash" => rest.parse().map(Fault::Crash),
            "delay" => rest.parse().map(Fault::Delay),
            "sensor" => sensor(rest),
            _ => Err(format!("{kind:?}: unknown fault; one of {USAGE}")),
        }
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::Actuator(a) => {
                let what = match a.kind {
                    FaultKind::Motor => "hub motor fails",
                    FaultKind::SilentInverter => "inverter silent",
                    FaultKind::BadCrc => "command frames with a bad CRC",
                    FaultKind::SteeringStuck => "steering stuck",
                    FaultKind::SteeringFree => "steering free (no actuator torque)",
                    FaultKind::SteeringSilent => "steering ECU silent",
                };
                match a.wheel {
                    Some(w) => write!(f, "{} {what}", ["FL", "FR", "RL", "RR"][w.index()])?,
                    None => write!(f, "{what}")?,
                }
                write!(f, " from t = {} s", a.at_s)?;
                match a.until_s {
                    Some(u) => write!(f, " to {u} s"),
                    None => Ok(()),
                }
            }
            Fault::Solver { every } => write!(f, "every {every}th AMPC QP at its iteration limit"),
            Fault::Kill { node, at_s } => write!(f, "SIGKILL {node} at {at_s} s"),
            Fault::Stop { node, at_s, for_s } => {
                write!(f, "SIGSTOP {node} at {at_s} s for {for_s} s")
            }
            Fault::Garbage { from_s, to_s } => {
                write!(f, "the AMPC publishes garbage from {from_s} s to {to_s} s")
            }
            Fault::Crash(c) => write!(f, "{} exits with a failure at tick {}", c.node, c.tick),
            Fault::Delay(d) => write!(f, "{} {} ms slower every {} ticks", d.node, d.ms, d.every),
            Fault::Sensor(s) => {
                let what = match s.kind {
                    SensorFaultKind::Stop => "stops".to_string(),
                    SensorFaultKind::Nan => "sends NaN".to_string(),
                    SensorFaultKind::Jump => format!("jumps by {}", s.offset),
                };
                write!(f, "sensor {} {what} from t = {} s", s.sensor.name(), s.at_s)?;
                match s.until_s {
                    Some(u) => write!(f, " to {u} s"),
                    None => Ok(()),
                }
            }
        }
    }
}

impl Fault {
    /// Whether only a multi-process run can inject it.
    pub fn needs_processes(&self) -> bool {
        matches!(
            self,
            Fault::Kill { .. }
                | Fault::Stop { .. }
                | Fault::Garbage { .. }
                | Fault::Crash(_)
                | Fault::Delay(_)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fault_kind_parses_and_bad_ones_say_why() {
        assert_eq!(
            "motor:RL@1.0..2.5".parse::<Fault>(),
            Ok(Fault::Actuator(FaultSpec {
                kind: FaultKind::Motor,
                wheel: Some(Wheel::RL),
                at_s: 1.0,
                until_s: Some(2.5)
            }))
        );
        assert!(matches!(
            "silent:fr@3".parse::<Fault>(),
            Ok(Fault::Actuator(FaultSpec {
                kind: FaultKind::SilentInverter,
                wheel: Some(Wheel::FR),
                ..
            }))
        ));
        assert_eq!(
            "steering:free@1..2".parse::<Fault>(),
            Ok(Fault::Actuator(FaultSpec {
                kind: FaultKind::SteeringFree,
                wheel: None,
                at_s: 1.0,
                until_s: Some(2.0)
            }))
        );
        assert_eq!(
            "solver:every=10".parse::<Fault>(),
            Ok(Fault::Solver { every: 10 })
        );
        assert_eq!(
            "stop:dyc@2.0+0.5".parse::<Fault>(),
            Ok(Fault::Stop {
                node: NodeId::Dyc,
                at_s: 2.0,
                for_s: 0.5
            })
        );
        assert!(matches!(
            "kill:plant@1".parse::<Fault>(),
            Ok(Fault::Kill { .. })
        ));
        assert!(matches!(
            "crash:ampc@100".parse::<Fault>(),
            Ok(Fault::Crash(_))
        ));
        for (bad, says) in [
            ("motor:XX@1", "not FL, FR, RL or RR"),
            ("motor:RL@2..1", "end must come after"),
            ("motor:RL", "expected WHEEL@T"),
            ("solver:every=0", "N >= 1"),
            ("kill:brake@1", "not a node"),
            ("stop:dyc@2", "expected T+D"),
            ("flood:x", "unknown fault"),
            ("garbage:dyc@1..2", "the AMPC only"),
            ("motor:RL@-1", "allowed [0, 86400]"),
            ("steering:bent@1", "expected stuck|free|silent"),
            ("steering:stuck", "expected stuck|free|silent"),
        ] {
            let e = bad.parse::<Fault>().unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn an_actuator_fault_round_trips_through_a_scenario_table() {
        let Ok(Fault::Actuator(f)) = "motor:RL@1.25..4".parse::<Fault>() else {
            panic!()
        };
        let text = format!(
            "name = \"x\"\nduration_s = 8.0\n[path]\nkind = \"double_lane_change\"\nlength_m = \
             250.0\n[speed]\nkind = \"constant\"\nspeed_kmh = 62.0\n[friction]\nkind = \
             \"uniform\"\nmu = 0.6\n{}",
            to_toml(&f)
        );
        let s: ddev_plant::Scenario =
            ddev_vehicle::config::parse_toml(&text, std::path::Path::new("s.toml")).unwrap();
        assert_eq!(s.faults, vec![f]);
        let Ok(Fault::Actuator(st)) = "steering:silent@1.5".parse::<Fault>() else {
            panic!()
        };
        let s: ddev_plant::Scenario = ddev_vehicle::config::parse_toml(
            &format!("{text}{}", to_toml(&st)),
            std::path::Path::new("s.toml"),
        )
        .unwrap();
        assert_eq!(s.faults, vec![f, st]);
        let Ok(Fault::Sensor(g)) = "sensor:gnss=jump@2..3.5".parse::<Fault>() else {
            panic!()
        };
        let s: ddev_plant::Scenario = ddev_vehicle::config::parse_toml(
            &format!("{text}{}", sensor_to_toml(&g)),
            std::path::Path::new("s.toml"),
        )
        .unwrap();
        assert_eq!(s.sensor_faults, vec![g]);
        for (bad, says) in [
            ("sensor:lidar=stop@1", "not a sensor"),
            ("sensor:imu=melt@1", "expected SENSOR="),
            ("sensor:imu=stop@3..2", "end must come after"),
        ] {
            let e = bad.parse::<Fault>().unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
