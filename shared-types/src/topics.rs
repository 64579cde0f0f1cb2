//! The topic table: every iceoryx2 publish-subscribe service of the stack, in one place.
//! Each topic has an event service of the same name for wake-ups and deadlines.

/// One topic: its name, the type on it and the one process allowed to publish.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    pub name: &'static str,
    /// `#[type_name]` of the payload.
    pub type_name: &'static str,
    pub producer: &'static str,
}

/// Vehicle state, from the plant (simulation) or the estimator (vehicle).
pub const VEHICLE_STATE: Topic = Topic {
    name: "ddev/plant/vehicle_state",
    type_name: "ddev.VehicleState.v3",
    producer: "plant",
};
/// The estimator's vehicle state (topology `state_source = "estimator"`).
pub const ESTIMATED_STATE: Topic = Topic {
    name: "ddev/estimator/vehicle_state",
    type_name: "ddev.VehicleState.v3",
    producer: "estimator",
};
/// The simulated sensors, published by the plant before its state (on the vehicle: the
/// sensors' gateways).
pub const IMU: Topic = Topic {
    name: "ddev/sensors/imu",
    type_name: "ddev.ImuSample.v1",
    producer: "plant",
};
pub const WHEEL_SPEED: Topic = Topic {
    name: "ddev/sensors/wheel_speed",
    type_name: "ddev.WheelSpeeds.v1",
    producer: "plant",
};
pub const STEERING_ANGLE: Topic = Topic {
    name: "ddev/sensors/steering",
    type_name: "ddev.SteeringAngle.v1",
    producer: "plant",
};
pub const GNSS: Topic = Topic {
    name: "ddev/sensors/gnss",
    type_name: "ddev.GnssFix.v1",
    producer: "plant",
};
pub const STEERING_CMD: Topic = Topic {
    name: "ddev/ampc/steering_cmd",
    type_name: "ddev.SteeringCmd.v2",
    producer: "ampc",
};
pub const CHASSIS_DEMAND: Topic = Topic {
    name: "ddev/dyc/chassis_demand",
    type_name: "ddev.ChassisDemand.v1",
    producer: "dyc",
};
pub const WHEEL_TORQUE_CMD: Topic = Topic {
    name: "ddev/allocator/wheel_torque_cmd",
    type_name: "ddev.WheelTorqueCmd.v1",
    producer: "allocator",
};
/// The virtual CAN bus `ddev/can/<bus>`; this is the default bus.
pub const CAN_BUS: Topic = Topic {
    name: "ddev/can/vehicle",
    type_name: "ddev.CanFrame.v1",
    producer: "can-bridge",
};
/// The ECUs' feedback frames on the virtual bus (in a vehicle they share the one CAN bus;
/// over iceoryx2 each direction is its own topic, one publisher each).
pub const CAN_FEEDBACK: Topic = Topic {
    name: "ddev/can/vehicle_fb",
    type_name: "ddev.CanFrame.v1",
    producer: "plant",
};
/// The bridge's view of the actuators, for the allocator.
pub const ACTUATOR_STATUS: Topic = Topic {
    name: "ddev/can/actuator_status",
    type_name: "ddev.ActuatorStatus.v1",
    producer: "can-bridge",
};
/// The plant's integrator state after each tick (history 1: a restarted plant reads it).
pub const PLANT_CHECKPOINT: Topic = Topic {
    name: "ddev/plant/checkpoint",
    type_name: "ddev.PlantCheckpoint.v1",
    producer: "plant",
};

/// `ddev run`'s recorder acknowledges each recorded tick (payload: that tick's Header), and
/// the plant waits for it, so recording is part of the lockstep and loses nothing.
pub const RECORDED: Topic = Topic {
    name: "ddev/run/recorded",
    type_name: "ddev.Header.v1",
    producer: "recorder",
};

/// Every control topic, in pipeline order.
pub const TOPICS: [Topic; 12] = [
    IMU,
    WHEEL_SPEED,
    STEERING_ANGLE,
    GNSS,
    VEHICLE_STATE,
    ESTIMATED_STATE,
    STEERING_CMD,
    CHASSIS_DEMAND,
    WHEEL_TORQUE_CMD,
    CAN_BUS,
    CAN_FEEDBACK,
    ACTUATOR_STATUS,
];

const fn health(name: &'static str, producer: &'static str) -> Topic {
    Topic {
        name,
        type_name: "ddev.Health.v1",
        producer,
    }
}

/// `ddev/health/<process>`, one per process, published once per tick.
pub const HEALTH: [Topic; 6] = [
    health("ddev/health/plant", "plant"),
    health("ddev/health/estimator", "estimator"),
    health("ddev/health/ampc", "ampc"),
    health("ddev/health/dyc", "dyc"),
    health("ddev/health/allocator", "allocator"),
    health("ddev/health/can-bridge", "can-bridge"),
];

/// Health topic of a process: `ddev/health/<process>`.
pub fn health_topic(process: &str) -> Option<Topic> {
    HEALTH.into_iter().find(|t| t.producer == process)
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
    }
}
