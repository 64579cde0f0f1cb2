//! The exit counters the bridge and the plant report at the end of a run (`ddev run`'s
//! report, its JSON, the systemd journal): one enum, so that the node that counts and the
//! tools and tests that read the report agree on every name. The cores with counters of their
//! own (the estimator, the GNSS ingest, the sensor gateway) keep their name tables beside
//! them.

/// One exit counter of the bridge or the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ExitCounter {
    /// Feedback frames the bridge accepted (every check passed).
    FeedbackAccepted,
    FeedbackCrcErrors,
    FeedbackCounterErrors,
    FeedbackUnknownIds,
    FeedbackMalformedFrames,
    FeedbackTimeouts,
    MotorFaults,
    /// Torque commands the bridge accepted and sent.
    Accepted,
    NotFinite,
    TorqueOverLimit,
    SteeringOverLimit,
    SeqNotIncreasing,
    /// Ticks without a command from the allocator.
    Missing,
    SafeStateEntries,
    CanLogWriteFailures,
    LatencyJsonNotWritten,
    PlantTraceWriteFailures,
    EcuE2eErrors,
    EcuUnknownIds,
    EcuTimeouts,
    EcuMalformedFrames,
    GnssLineDroppedBytes,
}

impl ExitCounter {
    /// The bridge's counters, in the report's order.
    pub const BRIDGE: [ExitCounter; 16] = [
        Self::FeedbackAccepted,
        Self::FeedbackCrcErrors,
        Self::FeedbackCounterErrors,
        Self::FeedbackUnknownIds,
        Self::FeedbackMalformedFrames,
        Self::FeedbackTimeouts,
        Self::MotorFaults,
        Self::Accepted,
        Self::NotFinite,
        Self::TorqueOverLimit,
        Self::SteeringOverLimit,
        Self::SeqNotIncreasing,
        Self::Missing,
        Self::SafeStateEntries,
        Self::CanLogWriteFailures,
        Self::LatencyJsonNotWritten,
    ];
    /// The plant's counters, in the report's order.
    pub const PLANT: [ExitCounter; 6] = [
        Self::PlantTraceWriteFailures,
        Self::EcuE2eErrors,
        Self::EcuUnknownIds,
        Self::EcuTimeouts,
        Self::EcuMalformedFrames,
        Self::GnssLineDroppedBytes,
    ];

    /// The name in the report (`snake_case`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::FeedbackAccepted => "feedback_accepted",
            Self::FeedbackCrcErrors => "feedback_crc_errors",
            Self::FeedbackCounterErrors => "feedback_counter_errors",
            Self::FeedbackUnknownIds => "feedback_unknown_ids",
            Self::FeedbackMalformedFrames => "feedback_malformed_frames",
            Self::FeedbackTimeouts => "feedback_timeouts",
            Self::MotorFaults => "motor_faults",
            Self::Accepted => "accepted",
            Self::NotFinite => "not_finite",
            Self::TorqueOverLimit => "torque_over_limit",
            Self::SteeringOverLimit => "steering_over_limit",
            Self::SeqNotIncreasing => "seq_not_increasing",
            Self::Missing => "missing",
            Self::SafeStateEntries => "safe_state_entries",
            Self::CanLogWriteFailures => "can_log_write_failures",
            Self::LatencyJsonNotWritten => "latency_json_not_written",
            Self::PlantTraceWriteFailures => "plant_trace_write_failures",
            Self::EcuE2eErrors => "ecu_e2e_errors",
            Self::EcuUnknownIds => "ecu_unknown_ids",
            Self::EcuTimeouts => "ecu_timeouts",
            Self::EcuMalformedFrames => "ecu_malformed_frames",
            Self::GnssLineDroppedBytes => "gnss_line_dropped_bytes",
        }
    }

    /// Each counter of `counters` with its name, as a node's exit report lists them.
    pub fn named<const N: usize>(counters: [(ExitCounter, u64); N]) -> [(&'static str, u64); N] {
        counters.map(|(c, v)| (c.name(), v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every counter is in exactly one node's list, and no two share a name.
    #[test]
    fn each_counter_once_and_every_name_distinct() {
        let all: Vec<ExitCounter> = ExitCounter::BRIDGE
            .into_iter()
            .chain(ExitCounter::PLANT)
            .collect();
        let names: std::collections::BTreeSet<&str> = all.iter().map(|c| c.name()).collect();
        assert_eq!(names.len(), all.len(), "two counters share a name");
        let unique: std::collections::HashSet<ExitCounter> = all.iter().copied().collect();
        assert_eq!(
            unique.len(),
            22,
            "a counter is missing from both lists or in both"
        );
    }
}
