//! The topic table: every iceoryx2 publish-subscribe service of the stack, with its one
//! producer and its readers, in one place. The run spec's topology check, the subscriber
//! counts a publisher waits for, the publisher identity check and `ddev monitor`'s rows are
//! derived from it. Each topic has an event service of the same name for wake-ups and
//! deadlines (one notifier: its producer).

use std::marker::PhantomData;

use iceoryx2::prelude::ZeroCopySend;

use crate::NodeId::{self, Allocator, Ampc, CanBridge, Dyc, Estimator, Gnss, Plant, Recorder};
use crate::{
    ActuatorStatus, AmpcDebug, CanFrame, ChassisDemand, GnssFix, Header, Health, ImuSample,
    PlantCheckpoint, SteeringAngle, SteeringCmd, VehicleState, WheelSpeeds, WheelTorqueCmd,
};

/// One topic's row of the table: its name, the type on it, the one process allowed to publish
/// and the processes that read it, whatever its payload type ([`Topic`] carries that).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicInfo {
    pub name: &'static str,
    /// `#[type_name]` of the payload.
    pub type_name: &'static str,
    pub producer: NodeId,
    /// The stack's readers (not `ddev run`'s recorder, see [`Topic::recorded`]).
    pub readers: &'static [NodeId],
    /// Whether `ddev run`'s recorder reads it too (a lockstep publisher then waits for it).
    pub recorded: bool,
}

/// A topic with its payload type: a port opens on it only for that type, so a wrong payload
/// is a compile error. It derefs to its row of the table ([`TopicInfo`]).
pub struct Topic<T> {
    info: TopicInfo,
    payload: PhantomData<fn() -> T>,
}

impl<T> Topic<T> {
    /// The topic of `info` with payload `T`; the table below is the one place that pairs
    /// them (a test checks each type name against its payload's).
    pub const fn new(info: TopicInfo) -> Self {
        Self {
            info,
            payload: PhantomData,
        }
    }

    /// Its row of the table.
    pub const fn info(&self) -> TopicInfo {
        self.info
    }

    /// The topic with its producer under a sensor link ([`TopicInfo::as_published`]).
    pub fn as_published(self, sensors_on_bus: bool) -> Self {
        Self::new(self.info.as_published(sensors_on_bus))
    }
}

impl<T: ZeroCopySend> Topic<T> {
    /// The topic of `info` if its type name is `T`'s (a topic found by name at run time).
    pub fn checked(info: TopicInfo) -> Option<Self> {
        // SAFETY: `type_name` only returns the `#[type_name]` string; it is `unsafe` to
        // implement (the layout promise), not to call.
        (info.type_name == unsafe { <T as ZeroCopySend>::type_name() }).then(|| Self::new(info))
    }
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Topic<T> {}

impl<T> PartialEq for Topic<T> {
    fn eq(&self, other: &Self) -> bool {
        self.info == other.info
    }
}

impl<T> std::fmt::Debug for Topic<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.info.fmt(f)
    }
}

impl<T> std::ops::Deref for Topic<T> {
    type Target = TopicInfo;

    fn deref(&self) -> &TopicInfo {
        &self.info
    }
}

impl TopicInfo {
    /// The readers of this topic under a state source: the controllers read the
    /// estimator's state instead of the plant's when `estimating`.
    pub fn readers(&self, estimating: bool) -> &'static [NodeId] {
        match (self.name, estimating) {
            (n, true) if n == VEHICLE_STATE.name => &[],
            (n, false) if n == ESTIMATED_STATE.name => &[],
            _ => self.readers,
        }
    }
}

impl TopicInfo {
    /// The topic with its producer: with the sensors on the vehicle's lines (`[can] sensors =
    /// "bus"`) the bridge's sensor gateway publishes the IMU, wheel-speed and steering topics
    /// (the same services) and the GNSS ingest the GNSS fix, read off its serial line; every
    /// other topic keeps its producer.
    pub fn as_published(self, sensors_on_bus: bool) -> TopicInfo {
        let decoded = [IMU.name, WHEEL_SPEED.name, STEERING_ANGLE.name];
        let producer = match sensors_on_bus {
            true if decoded.contains(&self.name) => CanBridge,
            true if self.name == GNSS.name => Gnss,
            _ => self.producer,
        };
        TopicInfo { producer, ..self }
    }
}

const CONTROLLERS: &[NodeId] = &[Ampc, Dyc, Allocator];

/// Vehicle state, from the plant (simulation) or the estimator (vehicle).
pub const VEHICLE_STATE: Topic<VehicleState> = Topic::new(TopicInfo {
    name: "ddev/plant/vehicle_state",
    type_name: "ddev.VehicleState.v4",
    producer: Plant,
    readers: CONTROLLERS,
    recorded: true,
});
/// The estimator's vehicle state (topology `state_source = "estimator"`).
pub const ESTIMATED_STATE: Topic<VehicleState> = Topic::new(TopicInfo {
    name: "ddev/estimator/vehicle_state",
    type_name: "ddev.VehicleState.v4",
    producer: Estimator,
    readers: CONTROLLERS,
    recorded: true,
});
/// The simulated sensors, published by the plant before its state (on the vehicle: the
/// sensors' gateways). The GNSS ingest reads the IMU too: in realtime it places each fix
/// on the IMU's time.
pub const IMU: Topic<ImuSample> = Topic::new(TopicInfo {
    name: "ddev/sensors/imu",
    type_name: "ddev.ImuSample.v1",
    producer: Plant,
    readers: &[Estimator, Gnss],
    recorded: false,
});
pub const WHEEL_SPEED: Topic<WheelSpeeds> = Topic::new(TopicInfo {
    name: "ddev/sensors/wheel_speed",
    type_name: "ddev.WheelSpeeds.v1",
    producer: Plant,
    readers: &[Estimator],
    recorded: false,
});
pub const STEERING_ANGLE: Topic<SteeringAngle> = Topic::new(TopicInfo {
    name: "ddev/sensors/steering",
    type_name: "ddev.SteeringAngle.v1",
    producer: Plant,
    readers: &[Estimator],
    recorded: false,
});
pub const GNSS: Topic<GnssFix> = Topic::new(TopicInfo {
    name: "ddev/sensors/gnss",
    type_name: "ddev.GnssFix.v1",
    producer: Plant,
    readers: &[Estimator],
    recorded: false,
});
pub const STEERING_CMD: Topic<SteeringCmd> = Topic::new(TopicInfo {
    name: "ddev/ampc/steering_cmd",
    type_name: "ddev.SteeringCmd.v2",
    producer: Ampc,
    readers: &[Dyc],
    recorded: true,
});
pub const CHASSIS_DEMAND: Topic<ChassisDemand> = Topic::new(TopicInfo {
    name: "ddev/dyc/chassis_demand",
    type_name: "ddev.ChassisDemand.v1",
    producer: Dyc,
    readers: &[Allocator],
    recorded: true,
});
pub const WHEEL_TORQUE_CMD: Topic<WheelTorqueCmd> = Topic::new(TopicInfo {
    name: "ddev/allocator/wheel_torque_cmd",
    type_name: "ddev.WheelTorqueCmd.v1",
    producer: Allocator,
    readers: &[CanBridge],
    recorded: true,
});
/// The virtual CAN bus `ddev/can/<bus>`; this is the default bus.
pub const CAN_BUS: Topic<CanFrame> = Topic::new(TopicInfo {
    name: "ddev/can/vehicle",
    type_name: "ddev.CanFrame.v1",
    producer: CanBridge,
    readers: &[Plant],
    recorded: false,
});
/// The ECUs' feedback frames on the virtual bus (in a vehicle they share the one CAN bus;
/// over iceoryx2 each direction is its own topic, one publisher each).
pub const CAN_FEEDBACK: Topic<CanFrame> = Topic::new(TopicInfo {
    name: "ddev/can/vehicle_fb",
    type_name: "ddev.CanFrame.v1",
    producer: Plant,
    readers: &[CanBridge],
    recorded: false,
});
/// The bridge's view of the actuators: wheels for the allocator, the steering's health for
/// the DYC (its fallback), torque feedback for the estimator.
pub const ACTUATOR_STATUS: Topic<ActuatorStatus> = Topic::new(TopicInfo {
    name: "ddev/can/actuator_status",
    type_name: "ddev.ActuatorStatus.v1",
    producer: CanBridge,
    readers: &[Allocator, Dyc, Estimator],
    recorded: false,
});
/// The AMPC's step laid open: predictions, reference, weights, solver effort (every tick;
/// for recorders and tools, no control process reads it).
pub const AMPC_DEBUG: Topic<AmpcDebug> = Topic::new(TopicInfo {
    name: "ddev/ampc/debug",
    type_name: "ddev.AmpcDebug.v1",
    producer: Ampc,
    readers: &[],
    recorded: false,
});

/// The plant's integrator state after each tick (history 1: a restarted plant reads it).
pub const PLANT_CHECKPOINT: Topic<PlantCheckpoint> = Topic::new(TopicInfo {
    name: "ddev/plant/checkpoint",
    type_name: "ddev.PlantCheckpoint.v1",
    producer: Plant,
    readers: &[Recorder],
    recorded: false,
});

/// `ddev run`'s recorder acknowledges each recorded tick (payload: that tick's Header), and
/// the plant waits for it, so recording is part of the lockstep and loses nothing.
pub const RECORDED: Topic<Header> = Topic::new(TopicInfo {
    name: "ddev/run/recorded",
    type_name: "ddev.Header.v1",
    producer: Recorder,
    readers: &[Plant],
    recorded: false,
});

/// The GNSS ingest acknowledges each lockstep tick it read off its line (payload: that
/// tick's Header), and the plant (the HIL emulator writing the line) waits for it before it
/// sends the tick's frames, so the fix is published before the IMU that triggers the
/// estimator.
pub const GNSS_READ: Topic<Header> = Topic::new(TopicInfo {
    name: "ddev/gnss/read",
    type_name: "ddev.Header.v1",
    producer: Gnss,
    readers: &[Plant],
    recorded: false,
});

/// Every control topic, in pipeline order.
pub const TOPICS: [TopicInfo; 13] = [
    IMU.info(),
    WHEEL_SPEED.info(),
    STEERING_ANGLE.info(),
    GNSS.info(),
    VEHICLE_STATE.info(),
    ESTIMATED_STATE.info(),
    STEERING_CMD.info(),
    AMPC_DEBUG.info(),
    CHASSIS_DEMAND.info(),
    WHEEL_TORQUE_CMD.info(),
    CAN_BUS.info(),
    CAN_FEEDBACK.info(),
    ACTUATOR_STATUS.info(),
];

const fn health(name: &'static str, producer: NodeId) -> Topic<Health> {
    Topic::new(TopicInfo {
        name,
        type_name: "ddev.Health.v1",
        producer,
        // `ddev monitor`, the supervisor (and the recorder, the bridge's) read it
        readers: &[],
        recorded: false,
    })
}

/// `ddev/health/<process>`, one per process, published once per tick.
pub const HEALTH: [Topic<Health>; 7] = [
    health("ddev/health/plant", Plant),
    health("ddev/health/estimator", Estimator),
    health("ddev/health/gnss", Gnss),
    health("ddev/health/ampc", Ampc),
    health("ddev/health/dyc", Dyc),
    health("ddev/health/allocator", Allocator),
    health("ddev/health/can-bridge", CanBridge),
];

/// Every topic a run can carry, the control topics first, then the plant's checkpoint and
/// the health topics (what a recording holds and `ddev echo` can find).
pub fn all_topics() -> impl Iterator<Item = &'static TopicInfo> {
    TOPICS
        .iter()
        .chain(std::iter::once(&PLANT_CHECKPOINT.info))
        .chain(HEALTH.iter().map(|t| &t.info))
}

/// The topic named `name`, if the stack has one.
pub fn find_topic(name: &str) -> Option<&'static TopicInfo> {
    all_topics().find(|t| t.name == name)
}

/// Health topic of a process: `ddev/health/<process>`.
pub fn health_topic(process: &str) -> Option<Topic<Health>> {
    HEALTH.into_iter().find(|t| t.producer.name() == process)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_names_follow_the_producer_convention() {
        for t in TOPICS {
            assert!(t.name.starts_with("ddev/"), "{}", t.name);
            assert!(t.type_name.starts_with("ddev.") && t.type_name.contains(".v"));
        }
        let mut names: Vec<_> = TOPICS.iter().map(|t| t.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), TOPICS.len(), "topic names are unique");
        assert_eq!(
            health_topic("ampc").map(|t| t.name),
            Some("ddev/health/ampc")
        );
        assert!(health_topic("nobody").is_none());
        // every process has its health topic, and nothing reads a topic it produces
        for n in NodeId::PROCESSES {
            assert!(health_topic(n.name()).is_some(), "{n:?}");
        }
        for t in TOPICS {
            assert!(!t.readers.contains(&t.producer), "{}", t.name);
        }
        assert_eq!(VEHICLE_STATE.readers(true), &[] as &[NodeId]);
        assert_eq!(ESTIMATED_STATE.readers(true), CONTROLLERS);
    }

    /// Every topic's type name is its payload's `#[type_name]`: the table pairs them, this
    /// checks the pairing (iceoryx2 would refuse a mismatch only when the port opens).
    #[test]
    fn each_topic_names_its_payload_type() {
        fn same<T: ZeroCopySend>(t: &Topic<T>) -> usize {
            assert!(Topic::<T>::checked(t.info()).is_some(), "{}", t.name);
            1
        }
        let n = same(&VEHICLE_STATE)
            + same(&ESTIMATED_STATE)
            + same(&IMU)
            + same(&WHEEL_SPEED)
            + same(&STEERING_ANGLE)
            + same(&GNSS)
            + same(&STEERING_CMD)
            + same(&CHASSIS_DEMAND)
            + same(&WHEEL_TORQUE_CMD)
            + same(&CAN_BUS)
            + same(&CAN_FEEDBACK)
            + same(&ACTUATOR_STATUS)
            + same(&AMPC_DEBUG)
            + same(&PLANT_CHECKPOINT)
            + same(&RECORDED)
            + same(&GNSS_READ)
            + HEALTH.iter().map(same).sum::<usize>();
        assert_eq!(n, TOPICS.len() + 3 + HEALTH.len());
        // and a row of another type is refused
        assert!(Topic::<Health>::checked(VEHICLE_STATE.info()).is_none());
    }
}
