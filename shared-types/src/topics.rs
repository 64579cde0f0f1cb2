//! The topic table: every iceoryx2 publish-subscribe service of the stack, with its one
//! producer and its readers, in one place. The run spec's topology check, the subscriber
//! counts a publisher waits for, the publisher identity check and `ddev monitor`'s rows are
//! derived from it. Each topic has an event service of the same name for wake-ups and
//! deadlines (one notifier: its producer).

use crate::NodeId::{self, Allocator, Ampc, CanBridge, Dyc, Estimator, Gnss, Plant, Recorder};

/// One topic: its name, the type on it, the one process allowed to publish and the
/// processes that read it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    pub name: &'static str,
    /// `#[type_name]` of the payload.
    pub type_name: &'static str,
    pub producer: NodeId,
    /// The stack's readers (not `ddev run`'s recorder, see [`Topic::recorded`]).
    pub readers: &'static [NodeId],
    /// Whether `ddev run`'s recorder reads it too (a lockstep publisher then waits for it).
    pub recorded: bool,
}

impl Topic {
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

impl Topic {
    /// The topic with its producer: with the sensors on the vehicle's lines (`[can] sensors =
    /// "bus"`) the bridge's sensor gateway publishes the IMU, wheel-speed and steering topics
    /// (the same services) and the GNSS ingest the GNSS fix, read off its serial line; every
    /// other topic keeps its producer.
    pub fn as_published(self, sensors_on_bus: bool) -> Topic {
        let decoded = [IMU.name, WHEEL_SPEED.name, STEERING_ANGLE.name];
        let producer = match sensors_on_bus {
            true if decoded.contains(&self.name) => CanBridge,
            true if self.name == GNSS.name => Gnss,
            _ => self.producer,
        };
        Topic { producer, ..self }
    }
}

const CONTROLLERS: &[NodeId] = &[Ampc, Dyc, Allocator];

/// Vehicle state, from the plant (simulation) or the estimator (vehicle).
pub const VEHICLE_STATE: Topic = Topic {
    name: "ddev/plant/vehicle_state",
    type_name: "ddev.VehicleState.v4",
    producer: Plant,
    readers: CONTROLLERS,
    recorded: true,
};
/// The estimator's vehicle state (topology `state_source = "estimator"`).
pub const ESTIMATED_STATE: Topic = Topic {
    name: "ddev/estimator/vehicle_state",
    type_name: "ddev.VehicleState.v4",
    producer: Estimator,
    readers: CONTROLLERS,
    recorded: true,
};
/// The simulated sensors, published by the plant before its state (on the vehicle: the
/// sensors' gateways). The GNSS ingest reads the IMU too: in realtime it places each fix
/// on the IMU's time.
pub const IMU: Topic = Topic {
    name: "ddev/sensors/imu",
    type_name: "ddev.ImuSample.v1",
    producer: Plant,
    readers: &[Estimator, Gnss],
    recorded: false,
};
pub const WHEEL_SPEED: Topic = Topic {
    name: "ddev/sensors/wheel_speed",
    type_name: "ddev.WheelSpeeds.v1",
    producer: Plant,
    readers: &[Estimator],
    recorded: false,
};
pub const STEERING_ANGLE: Topic = Topic {
    name: "ddev/sensors/steering",
    type_name: "ddev.SteeringAngle.v1",
    producer: Plant,
    readers: &[Estimator],
    recorded: false,
};
pub const GNSS: Topic = Topic {
    name: "ddev/sensors/gnss",
    type_name: "ddev.GnssFix.v1",
    producer: Plant,
    readers: &[Estimator],
    recorded: false,
};
pub const STEERING_CMD: Topic = Topic {
    name: "ddev/ampc/steering_cmd",
    type_name: "ddev.SteeringCmd.v2",
    producer: Ampc,
    readers: &[Dyc],
    recorded: true,
};
pub const CHASSIS_DEMAND: Topic = Topic {
    name: "ddev/dyc/chassis_demand",
    type_name: "ddev.ChassisDemand.v1",
    producer: Dyc,
    readers: &[Allocator],
    recorded: true,
};
pub const WHEEL_TORQUE_CMD: Topic = Topic {
    name: "ddev/allocator/wheel_torque_cmd",
    type_name: "ddev.WheelTorqueCmd.v1",
    producer: Allocator,
    readers: &[CanBridge],
    recorded: true,
};
/// The virtual CAN bus `ddev/can/<bus>`; this is the default bus.
pub const CAN_BUS: Topic = Topic {
    name: "ddev/can/vehicle",
    type_name: "ddev.CanFrame.v1",
    producer: CanBridge,
    readers: &[Plant],
    recorded: false,
};
/// The ECUs' feedback frames on the virtual bus (in a vehicle they share the one CAN bus;
/// over iceoryx2 each direction is its own topic, one publisher each).
pub const CAN_FEEDBACK: Topic = Topic {
    name: "ddev/can/vehicle_fb",
    type_name: "ddev.CanFrame.v1",
    producer: Plant,
    readers: &[CanBridge],
    recorded: false,
};
/// The bridge's view of the actuators: wheels for the allocator, the steering's health for
/// the DYC (its fallback), torque feedback for the estimator.
pub const ACTUATOR_STATUS: Topic = Topic {
    name: "ddev/can/actuator_status",
    type_name: "ddev.ActuatorStatus.v1",
    producer: CanBridge,
    readers: &[Allocator, Dyc, Estimator],
    recorded: false,
};
/// The AMPC's step laid open: predictions, reference, weights, solver effort (every tick;
/// for recorders and tools, no control process reads it).
pub const AMPC_DEBUG: Topic = Topic {
    name: "ddev/ampc/debug",
    type_name: "ddev.AmpcDebug.v1",
    producer: Ampc,
    readers: &[],
    recorded: false,
};

/// The plant's integrator state after each tick (history 1: a restarted plant reads it).
pub const PLANT_CHECKPOINT: Topic = Topic {
    name: "ddev/plant/checkpoint",
    type_name: "ddev.PlantCheckpoint.v1",
    producer: Plant,
    readers: &[Recorder],
    recorded: false,
};

/// `ddev run`'s recorder acknowledges each recorded tick (payload: that tick's Header), and
/// the plant waits for it, so recording is part of the lockstep and loses nothing.
pub const RECORDED: Topic = Topic {
    name: "ddev/run/recorded",
    type_name: "ddev.Header.v1",
    producer: Recorder,
    readers: &[Plant],
    recorded: false,
};

/// The GNSS ingest acknowledges each lockstep tick it read off its line (payload: that
/// tick's Header), and the plant (the HIL emulator writing the line) waits for it before it
/// sends the tick's frames, so the fix is published before the IMU that triggers the
/// estimator.
pub const GNSS_READ: Topic = Topic {
    name: "ddev/gnss/read",
    type_name: "ddev.Header.v1",
    producer: Gnss,
    readers: &[Plant],
    recorded: false,
};

/// Every control topic, in pipeline order.
pub const TOPICS: [Topic; 13] = [
    IMU,
    WHEEL_SPEED,
    STEERING_ANGLE,
    GNSS,
    VEHICLE_STATE,
    ESTIMATED_STATE,
    STEERING_CMD,
    AMPC_DEBUG,
    CHASSIS_DEMAND,
    WHEEL_TORQUE_CMD,
    CAN_BUS,
    CAN_FEEDBACK,
    ACTUATOR_STATUS,
];

const fn health(name: &'static str, producer: NodeId) -> Topic {
    Topic {
        name,
        type_name: "ddev.Health.v1",
        producer,
        // `ddev monitor`, the supervisor (and the recorder, the bridge's) read it
        readers: &[],
        recorded: false,
    }
}

/// `ddev/health/<process>`, one per process, published once per tick.
pub const HEALTH: [Topic; 7] = [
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
pub fn all_topics() -> impl Iterator<Item = &'static Topic> {
    TOPICS
        .iter()
        .chain(std::iter::once(&PLANT_CHECKPOINT))
        .chain(HEALTH.iter())
}

/// The topic named `name`, if the stack has one.
pub fn find_topic(name: &str) -> Option<&'static Topic> {
    all_topics().find(|t| t.name == name)
}

/// Health topic of a process: `ddev/health/<process>`.
pub fn health_topic(process: &str) -> Option<Topic> {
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
}
