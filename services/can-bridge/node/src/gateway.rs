//! The bridge's sensor gateway (`[can] sensors = "bus"` on estimated state): a thread of the
//! bridge process beside its command loop, on its own iceoryx2 node. It reads the vehicle's
//! frames, gives those of one tick to [`SensorGateway`] (E2E, range and status checks, per
//! message counters) and publishes what passed on the sensor topics for the estimator: the
//! wheel speeds and the steering angle, then the IMU (the estimator's trigger).
//!
//! A tick ends with its IMU frame (the vehicle sends it last), or when a frame of a later
//! tick arrives (the IMU fell silent in real time). A frame of a tick already ended is late:
//! counted, not used. On SocketCAN, which carries no tick, the gateway counts its own ticks
//! and ends each on the IMU frame.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use ddev_can::sensors::{SENSOR_MESSAGES, tick_time_s};
use ddev_can::{Frame, SensorCodec, SensorGateway, VehicleCodec};
use ddev_can_port::CanRx;
use ddev_runtime::rt::RtSettings;
use ddev_runtime::{Flow, RuntimeError};
use ddev_stack::RunSpec;
use ddev_stack::sensors::{SensorPorts, SensorPublisher};
use ddev_types::{CAN_FEEDBACK, Header, NodeId};
use ddev_vehicle::SensorFrame;

/// The gateway's iceoryx2 node.
const NODE: &str = "can-bridge-gateway";
/// Frames taken per wake-up, and kept for one tick (seven a tick; more only after a late
/// wake-up, or from a flood).
const MAX_FRAMES: usize = 64;

/// The running gateway thread.
pub struct GatewayThread {
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Result<Vec<(String, u64)>, RuntimeError>>,
}

impl GatewayThread {
    /// Start the gateway when the spec puts the sensors on the bus; returns once its ports
    /// are open (an error then is the bridge's start-up error).
    pub fn start(spec: &RunSpec, timeout_ticks: u32) -> Result<Option<Self>, RuntimeError> {
        if !spec.sensors_over_bus() {
            return Ok(None);
        }
        let (opened, is_open) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let (spec, stopped) = (spec.clone(), stop.clone());
        let handle = std::thread::Builder::new()
            .name("sensor-gateway".into())
            .spawn(move || run(&spec, timeout_ticks, &stopped, &opened))
            .map_err(RuntimeError::build("sensor gateway thread"))?;
        match is_open.recv() {
            Ok(Ok(())) => Ok(Some(Self { stop, handle })),
            Ok(Err(reason)) => Err(RuntimeError::Node {
                name: NODE.into(),
                reason,
            }),
            Err(_) => Err(RuntimeError::Node {
                name: NODE.into(),
                reason: "the gateway thread ended before its ports were open".into(),
            }),
        }
    }

    /// Stop the thread (it ends within one wait) and take its counters for the exit report.
    pub fn finish(self) -> Result<Vec<(String, u64)>, String> {
        self.stop.store(true, Ordering::Relaxed);
        match self.handle.join() {
            Ok(Ok(counters)) => Ok(counters),
            Ok(Err(e)) => Err(format!("sensor gateway: {e}")),
            Err(_) => Err("sensor gateway: the thread panicked".into()),
        }
    }
}

fn run(
    spec: &RunSpec,
    timeout_ticks: u32,
    stop: &AtomicBool,
    opened: &mpsc::Sender<Result<(), String>>,
) -> Result<Vec<(String, u64)>, RuntimeError> {
    let open = || -> Result<_, RuntimeError> {
        let node = spec.node(NODE)?;
        let ports = SensorPorts::open(&node, spec, SensorPublisher::Gateway)?;
        let bus = CanRx::open(&node, &spec.topology.can, &CAN_FEEDBACK)?;
        let vehicle = VehicleCodec::ddev().map_err(RuntimeError::build("CAN layout"))?;
        let sensors = SensorCodec::ddev().map_err(RuntimeError::build("CAN layout"))?;
        Ok((
            node,
            ports,
            bus,
            SensorGateway::new(vehicle, sensors, timeout_ticks),
        ))
    };
    let (_node, ports, bus, gateway) = match open() {
        Ok(opened_ports) => {
            opened.send(Ok(())).ok();
            opened_ports
        }
        Err(e) => {
            opened.send(Err(e.to_string())).ok();
            return Ok(Vec::new());
        }
    };
    // the bridge's real-time settings for this thread too: its priority and CPUs (the memory
    // lock is the process's, taken by the command loop)
    if let Some(rt) = spec.topology.rt.get(&NodeId::CanBridge) {
        let own = RtSettings {
            lock_memory: false,
            ..rt.clone()
        };
        ddev_runtime::rt::apply(NODE, &own);
    }
    if spec.lockstep() {
        ports.wait_for_readers(spec)?;
    }
    let mut ticks = Ticks {
        gateway,
        frames: Vec::with_capacity(MAX_FRAMES),
        current: None,
        ended: None,
        own_tick: 0,
        period_ns: u64::from(spec.period_ms) * 1_000_000,
        dropped: 0,
    };
    let mut taken: Vec<(Option<Header>, Frame)> = Vec::with_capacity(MAX_FRAMES);
    let wait = Duration::from_millis(u64::from(spec.period_ms));
    'run: while !stop.load(Ordering::Relaxed) {
        bus.wait(wait)?;
        taken.clear();
        let gw = &mut ticks.gateway;
        // a frame whose CRC fails is counted and dropped here: a flood of garbage cannot
        // crowd out the real frames, nor end a tick with an IMU id of its own
        bus.drain_checked(|h, frame| match frame {
            Ok(f) if gw.reads(f.id) && gw.screen(&f) && taken.len() < MAX_FRAMES => {
                taken.push((h, f))
            }
            Ok(_) => {}
            Err(w) => gw.wrong_length(w.id),
        })?;
        for (h, f) in &taken {
            for (header, readings) in ticks.take(*h, f).into_iter().flatten() {
                ports.send(header, &readings, spec.lockstep())?;
                if spec.flow_after(header.seq) == Flow::Done {
                    break 'run;
                }
            }
        }
        if ddev_runtime::signals::termination_requested() {
            break; // SIGINT/SIGTERM
        }
    }
    Ok(report(&ticks.gateway, ticks.dropped))
}

/// The frames of the tick being read, and where the ticks stand.
struct Ticks {
    gateway: SensorGateway,
    frames: Vec<Frame>,
    current: Option<Header>,
    ended: Option<u64>,
    own_tick: u64,
    period_ns: u64,
    /// Frames beyond [`MAX_FRAMES`] in one tick, not used.
    dropped: u64,
}

impl Ticks {
    /// Take one frame; returns the ticks that ended with it, oldest first (the one being
    /// read, when `f` is of a later tick; `f`'s own, when it is the IMU's).
    fn take(&mut self, h: Option<Header>, f: &Frame) -> [Option<(Header, SensorFrame)>; 2] {
        let h = h.unwrap_or_else(|| Header::new(self.own_tick, self.own_tick * self.period_ns));
        if self.ended.is_some_and(|e| h.seq <= e) {
            self.gateway.late(f.id);
            return [None, None];
        }
        // a frame of a later tick: the one being read ended without its IMU frame
        let ended = match self.current {
            Some(c) if c.seq < h.seq => Some(self.end(c)),
            _ => None,
        };
        self.current = Some(h);
        match self.frames.len() < MAX_FRAMES {
            true => self.frames.push(*f),
            false => self.dropped += 1, // a flood of one tick: bounded, counted
        }
        let own = self.gateway.is_imu(f.id).then(|| self.end(h));
        [ended, own]
    }

    fn end(&mut self, h: Header) -> (Header, SensorFrame) {
        let frame = SensorFrame {
            t_s: tick_time_s(h.sim_time_ns),
            ..self.gateway.receive(&self.frames)
        };
        self.frames.clear();
        self.current = None;
        self.ended = Some(h.seq);
        self.own_tick = h.seq + 1;
        (h, frame)
    }
}

/// The exit report: the frames accepted, and every refusal by message and class.
fn report(gateway: &SensorGateway, dropped: u64) -> Vec<(String, u64)> {
    let c = gateway.counters();
    let mut out = vec![(
        "sensor_frames_accepted".to_string(),
        c.iter().map(|m| m.accepted).sum(),
    )];
    if dropped > 0 {
        out.push(("sensor_frames_dropped".to_string(), dropped));
    }
    for (name, m) in SENSOR_MESSAGES.iter().zip(c) {
        let name = name.to_lowercase();
        for (what, n) in [
            ("crc_errors", m.crc_errors),
            ("counter_errors", m.counter_errors),
            ("wrong_length", m.wrong_length),
            ("late", m.late),
            ("out_of_range", m.out_of_range),
            ("not_valid", m.not_valid),
            ("timeouts", m.timeouts),
        ] {
            if n > 0 {
                out.push((format!("{name}_{what}"), n));
            }
        }
    }
    out
}
