//! The GNSS ingest process (`ddev-gnss`): reads the receiver's NMEA 0183 off its serial line
//! (`[gnss] device`, raw at `baud`), checks it ([`GnssIngest`]: checksum, fix quality, age,
//! completeness; every refusal counted) and publishes each fix on `ddev/sensors/gnss`.
//!
//! In realtime a fix goes out as soon as its epoch is complete, dated on the stack's time:
//! its age on the wall clock (CLOCK_REALTIME, which a vehicle computer keeps synchronised:
//! chrony or the receiver's PPS) back from when it was read, on the IMU's tick time as seen
//! arriving here ([`StackClock`]); and Health once a period (the receiver may be silent: a
//! lost fix is reported, not guessed). In lockstep the HIL
//! emulator marks each tick it wrote a fix in (`$PDDEV,TICK`): the node publishes that fix
//! with the tick's header, then acknowledges the tick on `ddev/gnss/read`, and the emulator
//! sends the tick's CAN frames only after it, so the estimator, woken by the IMU's frame,
//! finds the fix there. A run's last tick is marked in either clock; the node ends with it.

use std::path::Path;
use std::time::Duration;

use ddev_gnss::{Event, GnssIngest, StackClock};
use ddev_runtime::clock::{monotonic_ns, utc_since_s};
use ddev_runtime::serial::SerialIn;
use ddev_runtime::{Flow, LOCKSTEP_TIMEOUT, Monitor, Pub, RuntimeError, StageSpec, Sub};
use ddev_stack::RunSpec;
use ddev_types::{GNSS, GNSS_READ, GnssFix, Header, IMU, ImuSample, NodeId, NodeState};
use ddev_vehicle::GnssReading;

/// Bytes taken per read (a tick's sentences are about 250).
const READ_BYTES: usize = 1024;

struct Ports {
    out: Pub<GnssFix>,
    ack: Option<Pub<Header>>,
    /// Realtime: fixes published (their header's seq).
    published: u64,
    /// Lockstep: the fix read before its tick's marker.
    pending: Option<GnssReading>,
    /// Realtime: where the stack's time stands on the monotonic clock.
    stack: StackClock,
    /// Realtime: when the bytes being pushed arrived, (monotonic, UTC since the epoch date), s.
    read_at: (f64, f64),
    /// Realtime: fixes read before the first IMU sample (the stack's time not yet known).
    before_imu: u64,
}

/// The GNSS ingest process; its node gone, the run's prefix is released if no other node
/// uses it.
pub fn run(spec: &RunSpec) -> Result<(), RuntimeError> {
    let r = run_ingest(spec);
    spec.release();
    r
}

/// The node's ports, the checks and the receiver's line, opened and ready to read.
struct Ingest {
    /// The iceoryx2 node the ports live on (kept for the node's life).
    _node: ddev_runtime::IoxNode,
    ports: Ports,
    imu: Sub<ImuSample>,
    mon: Monitor,
    ingest: GnssIngest,
    line: SerialIn,
}

fn run_ingest(spec: &RunSpec) -> Result<(), RuntimeError> {
    ddev_runtime::telemetry::init_tracing();
    let Ingest {
        _node,
        mut ports,
        imu,
        mut mon,
        mut ingest,
        mut line,
    } = open(spec)?;
    let lockstep = spec.lockstep();
    let wait = Duration::from_millis(u64::from(spec.period_ms));
    let mut health = HealthBeat::new(spec);
    let mut buf = [0u8; READ_BYTES];
    let mut ended: Result<Flow, RuntimeError> = Ok(Flow::Continue);
    while matches!(ended, Ok(Flow::Continue)) {
        if ddev_runtime::signals::termination_requested() {
            break; // SIGINT/SIGTERM
        }
        mon.beat();
        // realtime: woken by the IMU's tick (its arrival is the stack's time here), then the
        // line's bytes so far; lockstep: the line (the IMU's samples only drained)
        let line_wait = match lockstep {
            true => wait,
            false => match imu.wait(wait) {
                Ok(_) => Duration::ZERO,
                Err(_) if ddev_runtime::signals::termination_requested() => break,
                Err(e) => return Err(e),
            },
        };
        let arrived_s = monotonic_ns() as f64 * 1e-9;
        imu.drain(|s| ports.stack.sample(s.t_s, arrived_s))?;
        let n = match line.read(&mut buf, line_wait) {
            Ok(n) => n,
            Err(e) => {
                ended = Err(device_error(spec, e));
                break;
            }
        };
        if !lockstep {
            let utc_s = utc_since_s(ddev_vehicle::SIM_EPOCH_UNIX_S);
            ports.read_at = (monotonic_ns() as f64 * 1e-9, utc_s);
            ingest.set_wall_clock(utc_s);
        }
        ingest.push(&buf[..n], &mut |e| {
            if matches!(ended, Ok(Flow::Continue)) {
                ended = ports.take(e, &mut mon, spec);
            }
        });
        if !lockstep && let Err(e) = health.publish_when_due(&mut mon) {
            ended = Err(e);
        }
    }
    let mut counters = ingest.counters().named().to_vec();
    if !lockstep {
        counters.push(("gnss_before_imu", ports.before_imu));
    }
    mon.report(&counters);
    ended.map(|_| ())
}

/// Open the ports, tell the supervisor the node is ready, wait (lockstep) for the fixes'
/// readers, then open the receiver's line.
fn open(spec: &RunSpec) -> Result<Ingest, RuntimeError> {
    let name = NodeId::Gnss.name();
    let node = spec.node(name)?;
    let cfg = &spec.topology.gnss;
    let lockstep = spec.lockstep();
    let ports = Ports {
        out: Pub::open(&node, &spec.sensor_topic(&GNSS))?,
        ack: lockstep.then(|| Pub::open(&node, &GNSS_READ)).transpose()?,
        published: 0,
        pending: None,
        stack: StackClock::default(),
        read_at: (0.0, 0.0),
        before_imu: 0,
    };
    let imu = Sub::<ImuSample>::open(&node, &spec.sensor_topic(&IMU))?;
    let mut mon = Monitor::open(&node, name, &spec.frame(NodeId::Gnss))?;
    let ingest = GnssIngest::new(cfg);
    ddev_runtime::ready(name);
    if lockstep {
        let n = spec.subscribers_of(&GNSS);
        ports.out.wait_for_subscribers(n, LOCKSTEP_TIMEOUT)?;
    }
    // on a HIL bench the emulator links its pseudo-terminal there once it starts
    let device = Path::new(&cfg.device);
    let line =
        SerialIn::open(device, cfg.baud, LOCKSTEP_TIMEOUT).map_err(|e| device_error(spec, e))?;
    mon.set_state(NodeState::Running);
    Ok(Ingest {
        _node: node,
        ports,
        imu,
        mon,
        ingest,
        line,
    })
}

/// The receiver's line failed (to open, or to be read).
fn device_error(spec: &RunSpec, e: std::io::Error) -> RuntimeError {
    RuntimeError::Node {
        name: NodeId::Gnss.name().into(),
        reason: format!("gnss.device {}: {e}", spec.topology.gnss.device),
    }
}

/// Realtime: Health once a period, whether the receiver sent or not.
struct HealthBeat {
    beats: u64,
    next_ns: u64,
    period_ns: u64,
}

impl HealthBeat {
    fn new(spec: &RunSpec) -> Self {
        Self {
            beats: 0,
            next_ns: monotonic_ns(),
            period_ns: u64::from(spec.period_ms) * 1_000_000,
        }
    }

    /// Publish Health when its period is due; the next one is due a period later.
    fn publish_when_due(&mut self, mon: &mut Monitor) -> Result<(), RuntimeError> {
        if monotonic_ns() < self.next_ns {
            return Ok(());
        }
        let period_ns = self.period_ns;
        let header = Header::new(self.beats, self.beats * period_ns);
        let published = mon.publish_health(&header);
        self.beats += 1;
        // on the period's grid (a wake-up a little early is not a period lost), never
        // a burst to catch up after a stall
        self.next_ns = (self.next_ns + period_ns).max(monotonic_ns().saturating_sub(period_ns));
        published
    }
}

impl Ports {
    /// One event off the line: publish a fix (realtime) or keep it for its tick's marker
    /// (lockstep); on a marker, publish the kept fix, Health and the acknowledgement.
    fn take(&mut self, e: Event, mon: &mut Monitor, spec: &RunSpec) -> Result<Flow, RuntimeError> {
        match e {
            Event::Fix(g) if spec.lockstep() => self.pending = Some(g),
            Event::Fix(g) => {
                let Some(measured_s) = self.stack.place_fix(g.measured_s, self.read_at) else {
                    self.before_imu += 1;
                    return Ok(Flow::Continue);
                };
                let header = Header::new(self.published, (measured_s.max(0.0) * 1e9) as u64);
                self.published += 1;
                self.out
                    .send(GnssFix::new(header, &GnssReading { measured_s, ..g }))?;
            }
            Event::Tick { seq, sim_time_ns } => {
                let header = Header::new(seq, sim_time_ns);
                if let Some(g) = self.pending.take() {
                    self.out.send(GnssFix::new(header, &g))?;
                }
                if let Some(ack) = &self.ack {
                    mon.publish_health(&header)?;
                    ack.send(header)?;
                }
                return Ok(spec.flow_after(seq));
            }
        }
        Ok(Flow::Continue)
    }
}
