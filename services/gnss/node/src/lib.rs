//! The GNSS ingest process (`ddev-gnss`): reads the receiver's NMEA 0183 off its serial line
//! (`[gnss] device`, raw at `baud`), checks it ([`GnssIngest`]: checksum, fix quality, age,
//! completeness; every refusal counted) and publishes each fix on `ddev/sensors/gnss`.
//!
//! In realtime a fix goes out as soon as its epoch is complete, and Health once a period
//! (the receiver may be silent: a lost fix is reported, not guessed). In lockstep the HIL
//! emulator marks each tick it wrote a fix in (`$PDDEV,TICK`): the node publishes that fix
//! with the tick's header, then acknowledges the tick on `ddev/gnss/read`, and the emulator
//! sends the tick's CAN frames only after it, so the estimator, woken by the IMU's frame,
//! finds the fix there. A run's last tick is marked in either clock; the node ends with it.

use std::path::Path;
use std::time::Duration;

use ddev_gnss::{Event, GnssIngest};
use ddev_runtime::clock::monotonic_ns;
use ddev_runtime::serial::SerialIn;
use ddev_runtime::{Flow, LOCKSTEP_TIMEOUT, Monitor, Pub, RunSpec, RuntimeError};
use ddev_types::{GNSS, GNSS_READ, GnssFix, Header, NodeId, NodeState};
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
}

pub fn run(spec: &RunSpec) -> Result<(), RuntimeError> {
    ddev_runtime::telemetry::init_tracing();
    let name = NodeId::Gnss.name();
    let node = spec.node(name)?;
    let cfg = &spec.topology.gnss;
    let lockstep = spec.lockstep();
    let mut ports = Ports {
        out: Pub::open(&node, &spec.sensor_topic(&GNSS))?,
        ack: lockstep.then(|| Pub::open(&node, &GNSS_READ)).transpose()?,
        published: 0,
        pending: None,
    };
    let mut mon = Monitor::open(&node, name, spec)?;
    let mut ingest = GnssIngest::new(cfg);
    ddev_runtime::ready(name);
    if lockstep {
        let n = spec.subscribers_of(&GNSS);
        ports.out.wait_for_subscribers(n, LOCKSTEP_TIMEOUT)?;
    }
    // on a HIL bench the emulator links its pseudo-terminal there once it starts
    let device_error = |e: std::io::Error| RuntimeError::Node {
        name: name.into(),
        reason: format!("gnss.device {}: {e}", cfg.device),
    };
    let device = Path::new(&cfg.device);
    let mut line = SerialIn::open(device, cfg.baud, LOCKSTEP_TIMEOUT).map_err(device_error)?;
    mon.set_state(NodeState::Running);
    let wait = Duration::from_millis(u64::from(spec.period_ms));
    let period_ns = u64::from(spec.period_ms) * 1_000_000;
    // realtime: Health once a period, whether the receiver sent or not
    let (mut beats, mut next_health_ns) = (0u64, monotonic_ns());
    let mut buf = [0u8; READ_BYTES];
    let mut ended: Result<Flow, RuntimeError> = Ok(Flow::Continue);
    while matches!(ended, Ok(Flow::Continue)) {
        if ddev_runtime::signals::termination_requested() {
            break; // SIGINT/SIGTERM
        }
        mon.beat();
        let n = match line.read(&mut buf, wait) {
            Ok(n) => n,
            Err(e) => {
                ended = Err(device_error(e));
                break;
            }
        };
        ingest.push(&buf[..n], &mut |e| {
            if matches!(ended, Ok(Flow::Continue)) {
                ended = ports.take(e, &mut mon, spec);
            }
        });
        if !lockstep && monotonic_ns() >= next_health_ns {
            let header = Header::new(beats, beats * period_ns);
            if let Err(e) = mon.publish_health(&header) {
                ended = Err(e);
            }
            beats += 1;
            next_health_ns = monotonic_ns() + period_ns;
        }
    }
    let counters = ingest.counters().named();
    mon.report(&counters);
    ended.map(|_| ())
}

impl Ports {
    /// One event off the line: publish a fix (realtime) or keep it for its tick's marker
    /// (lockstep); on a marker, publish the kept fix, Health and the acknowledgement.
    fn take(&mut self, e: Event, mon: &mut Monitor, spec: &RunSpec) -> Result<Flow, RuntimeError> {
        match e {
            Event::Fix(g) if spec.lockstep() => self.pending = Some(g),
            Event::Fix(g) => {
                let header = Header::new(self.published, (g.measured_s * 1e9).round() as u64);
                self.published += 1;
                self.out.send(GnssFix::new(header, &g))?;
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
