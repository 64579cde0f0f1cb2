//! The CAN backends, chosen in the topology: the virtual bus over iceoryx2 (simulation: the
//! plant's emulated ECUs read it) and SocketCAN (the vehicle computer; `vcan0` on a bench).
//! Both carry the same 8-byte frames; the virtual bus adds the tick's header, so lockstep can
//! match frames to ticks. The candump log is written beside either (see the bridge node).

use std::time::Duration;

use ddev_can::Frame;
use ddev_types::{CanFrame, Header, Topic};
use socketcan::{CanSocket, EmbeddedFrame, ExtendedId, Id, Socket, StandardId};

use ddev_runtime::{Pub, RuntimeError, Sub};
use ddev_stack::spec::{CanBackend, CanSpec};

fn can_err(iface: &str, what: &str, e: &dyn std::fmt::Display) -> RuntimeError {
    RuntimeError::Can {
        interface: iface.to_string(),
        reason: format!("{what}: {e}"),
    }
}

fn open_socket(spec: &CanSpec) -> Result<CanSocket, RuntimeError> {
    CanSocket::open(&spec.interface).map_err(|e| {
        can_err(
            &spec.interface,
            "cannot open the SocketCAN interface (is it up? `ip link show`; this kernel may \
             lack CAN: see docs/can-and-sensors.md, The HIL bench)",
            &e,
        )
    })
}

fn to_socketcan(f: &Frame) -> Option<socketcan::CanFrame> {
    let id: Id = if f.extended {
        ExtendedId::new(f.id)?.into()
    } else {
        StandardId::new(u16::try_from(f.id).ok()?)?.into()
    };
    socketcan::CanFrame::new(id, &f.data)
}

/// Every message of the DBC is 8 bytes long; a frame of another length is dropped and counted
/// at the port, before any decoder sees it.
const DLC: usize = 8;

/// A data frame of 8 bytes, or `Err(len)`; remote and error frames are `Err(0)`.
#[cfg(test)]
fn from_socketcan(f: &socketcan::CanFrame) -> Result<Frame, usize> {
    from_socketcan_with_id(f).map_err(|w| w.len)
}

/// A data frame that is not 8 bytes long (`len` 0: a remote or error frame, `id` 0 then).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WrongLength {
    pub id: u32,
    pub len: usize,
}

fn from_socketcan_with_id(f: &socketcan::CanFrame) -> Result<Frame, WrongLength> {
    let socketcan::CanFrame::Data(d) = f else {
        return Err(WrongLength { id: 0, len: 0 });
    };
    let (id, extended) = match d.id() {
        Id::Standard(s) => (u32::from(s.as_raw()), false),
        Id::Extended(e) => (e.as_raw(), true),
    };
    let len = d.data().len();
    let data: [u8; DLC] = d.data().try_into().map_err(|_| WrongLength { id, len })?;
    Ok(Frame { id, extended, data })
}

/// A sending side: the bridge's commands (`CAN_BUS`), or the emulated ECUs' feedback
/// (`CAN_FEEDBACK`) on the virtual bus; on SocketCAN both share the interface.
pub enum CanTx {
    Virtual(Box<Pub<CanFrame>>),
    Socketcan {
        socket: CanSocket,
        interface: String,
    },
}

impl CanTx {
    pub fn open(
        node: &ddev_runtime::IoxNode,
        spec: &CanSpec,
        topic: &Topic<CanFrame>,
    ) -> Result<Self, RuntimeError> {
        Ok(match spec.backend {
            CanBackend::Virtual => CanTx::Virtual(Box::new(Pub::open(node, topic)?)),
            CanBackend::Socketcan => CanTx::Socketcan {
                socket: open_socket(spec)?,
                interface: spec.interface.clone(),
            },
        })
    }

    /// Lockstep start-up: wait for `n` receivers (the virtual bus only).
    pub fn wait_for_receivers(&self, n: usize, timeout: Duration) -> Result<(), RuntimeError> {
        match self {
            CanTx::Virtual(p) => p.wait_for_subscribers(n, timeout),
            CanTx::Socketcan { .. } => Ok(()),
        }
    }

    /// One frame of tick `header.seq`.
    pub fn send(&self, header: Header, f: &Frame) -> Result<(), RuntimeError> {
        match self {
            CanTx::Virtual(p) => p
                .send(CanFrame {
                    header,
                    id: f.id,
                    len: 8,
                    extended: u8::from(f.extended),
                    _pad: [0; 2],
                    data: f.data,
                })
                .map(|_| ()),
            CanTx::Socketcan { socket, interface } => {
                let frame = to_socketcan(f).ok_or_else(|| {
                    can_err(interface, "frame", &format!("id {:#x} out of range", f.id))
                })?;
                socket
                    .write_frame(&frame)
                    .map_err(|e| can_err(interface, "write", &e))
            }
        }
    }
}

/// A receiving side: the emulated ECUs read the commands (`CAN_BUS`), the bridge reads the
/// feedback (`CAN_FEEDBACK`). Frames that are not 8-byte data frames, or fail the virtual
/// frame's own check, are dropped and counted ([`CanRx::malformed`]).
pub struct CanRx {
    port: RxPort,
    malformed: std::cell::Cell<u64>,
}

enum RxPort {
    Virtual(Box<Sub<CanFrame>>),
    Socketcan {
        socket: CanSocket,
        interface: String,
    },
}

impl CanRx {
    pub fn open(
        node: &ddev_runtime::IoxNode,
        spec: &CanSpec,
        topic: &Topic<CanFrame>,
    ) -> Result<Self, RuntimeError> {
        let port = match spec.backend {
            // the most a subscriber may hold: a burst (a late wake-up, a flood) loses the
            // fewest frames
            CanBackend::Virtual => RxPort::Virtual(Box::new(Sub::open_buffered(node, topic, 64)?)),
            CanBackend::Socketcan => {
                let socket = open_socket(spec)?;
                socket
                    .set_nonblocking(true)
                    .map_err(|e| can_err(&spec.interface, "non-blocking", &e))?;
                RxPort::Socketcan {
                    socket,
                    interface: spec.interface.clone(),
                }
            }
        };
        Ok(Self {
            port,
            malformed: std::cell::Cell::new(0),
        })
    }

    /// Frames dropped so far: wrong length, remote or error frames, bad virtual frames.
    pub fn malformed(&self) -> u64 {
        self.malformed.get()
    }

    fn reject(&self) {
        self.malformed.set(self.malformed.get() + 1);
    }

    /// Every frame waiting, oldest first, with its tick when the bus carries one.
    pub fn drain(&self, mut f: impl FnMut(Option<u64>, Frame)) -> Result<usize, RuntimeError> {
        self.drain_checked(|h, r| match r {
            Ok(frame) => f(h.map(|h| h.seq), frame),
            Err(_) => self.reject(),
        })
    }

    /// Every frame waiting, oldest first, with its tick's header when the bus carries one
    /// (the virtual bus); a frame not 8 bytes long comes as its id and length (it is not
    /// counted as malformed here: the caller counts it for its message). Frames that fail the
    /// virtual frame's own check are dropped and counted.
    pub fn drain_checked(
        &self,
        mut f: impl FnMut(Option<Header>, Result<Frame, WrongLength>),
    ) -> Result<usize, RuntimeError> {
        match &self.port {
            RxPort::Virtual(sub) => sub.drain(|c| {
                if c.validate().is_err() {
                    return self.reject();
                }
                let len = usize::from(c.len);
                f(
                    Some(c.header),
                    match len == DLC {
                        true => Ok(Frame {
                            id: c.id,
                            extended: c.extended == 1,
                            data: c.data,
                        }),
                        false => Err(WrongLength { id: c.id, len }),
                    },
                )
            }),
            RxPort::Socketcan { socket, interface } => {
                let mut n = 0;
                loop {
                    match socket.read_frame() {
                        Ok(frame) => {
                            f(None, from_socketcan_with_id(&frame));
                            n += 1;
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(n),
                        Err(e) => return Err(can_err(interface, "read", &e)),
                    }
                }
            }
        }
    }

    /// Block until frames may be waiting, at most `timeout`.
    pub fn wait(&self, timeout: Duration) -> Result<(), RuntimeError> {
        match &self.port {
            RxPort::Virtual(sub) => sub.wait(timeout).map(|_| ()),
            RxPort::Socketcan { socket, .. } => {
                let mut fds = libc::pollfd {
                    fd: std::os::fd::AsRawFd::as_raw_fd(socket),
                    events: libc::POLLIN,
                    revents: 0,
                };
                // SAFETY: one pollfd we own, for an fd that lives as long as `socket`.
                unsafe { libc::poll(&mut fds, 1, timeout.as_millis() as libc::c_int) };
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_convert_to_socketcan_and_back() {
        for f in [
            Frame {
                id: 0x101,
                extended: false,
                data: [1, 2, 3, 4, 5, 6, 7, 8],
            },
            Frame {
                id: 0x18FF_0102,
                extended: true,
                data: [9; 8],
            },
        ] {
            let s = to_socketcan(&f).unwrap();
            assert_eq!(from_socketcan(&s), Ok(f));
        }
        // an 11-bit id cannot exceed 0x7FF
        let bad = Frame {
            id: 0x800,
            extended: false,
            data: [0; 8],
        };
        assert!(to_socketcan(&bad).is_none());
        // a 3-byte frame is not one of ours: its length is the error
        let short = socketcan::CanFrame::new(StandardId::new(0x200).unwrap(), &[1, 2, 3]).unwrap();
        assert_eq!(from_socketcan(&short), Err(3));
    }

    #[test]
    fn a_frame_of_the_wrong_length_on_the_virtual_bus_is_dropped_and_counted() {
        use ddev_types::CAN_FEEDBACK;
        let prefix = format!("ddevtest_len_{}_", std::process::id());
        let node = ddev_runtime::create_node("len_test", &prefix).unwrap();
        let spec = CanSpec {
            backend: CanBackend::Virtual,
            interface: "vcan0".into(),
            log: false,
            sensors: Default::default(),
        };
        let rx = CanRx::open(&node, &spec, &CAN_FEEDBACK).unwrap();
        let tx = Pub::<CanFrame>::open(&node, &CAN_FEEDBACK).unwrap();
        let frame = |len: u8, id: u32| CanFrame {
            header: Header::new(1, 0),
            id,
            len,
            data: [7; 8],
            ..CanFrame::default()
        };
        tx.send(frame(3, 0x200)).unwrap(); // too short for any message of the DBC
        tx.send(frame(8, 0x900)).unwrap(); // an 11-bit id cannot be 0x900
        tx.send(frame(8, 0x200)).unwrap(); // fine
        let mut got = Vec::new();
        rx.drain(|_, f| got.push(f)).unwrap();
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].id, 0x200);
        assert_eq!(rx.malformed(), 2);
    }

    #[test]
    fn socketcan_is_selectable_and_a_missing_interface_is_a_clear_error() {
        let spec = CanSpec {
            backend: CanBackend::Socketcan,
            interface: "ddevnocan0".into(),
            log: false,
            sensors: Default::default(),
        };
        let Err(e) = open_socket(&spec) else {
            panic!("no such interface on a test machine")
        };
        let msg = e.to_string();
        assert!(
            msg.contains("ddevnocan0") && msg.contains("SocketCAN"),
            "{msg}"
        );
    }
}
