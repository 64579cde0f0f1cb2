//! Health of one process (`ddev/health/<process>`), published once per tick.

use iceoryx2::prelude::*;

use crate::header::Header;
use crate::validate::ValidationError;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Lifecycle state of a node.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[repr(u8)]
pub enum NodeState {
    #[default]
    Starting = 0,
    Running = 1,
    /// Commanding the safe state (bridge: zero torque, steering held).
    SafeState = 2,
    Stopping = 3,
}

impl NodeState {
    /// Every state, in the order of its code.
    pub const ALL: [NodeState; 4] = [
        NodeState::Starting,
        NodeState::Running,
        NodeState::SafeState,
        NodeState::Stopping,
    ];

    pub fn from_u8(code: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|s| *s as u8 == code)
    }

    /// Its name, as the schema lists it.
    pub fn name(self) -> &'static str {
        match self {
            NodeState::Starting => "starting",
            NodeState::Running => "running",
            NodeState::SafeState => "safe_state",
            NodeState::Stopping => "stopping",
        }
    }
}

/// Supervision counters in the spirit of AUTOSAR's watchdog manager: alive, deadline, logical.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("ddev.Health.v1")]
#[repr(C)]
pub struct Health {
    pub header: Header,
    /// Incremented once per loop iteration (alive supervision).
    pub alive_counter: u64,
    pub deadline_misses: u64,
    /// Input samples rejected by `validate()` or by seq checks.
    pub invalid_inputs: u64,
    /// Gaps in the input seq (logical supervision).
    pub seq_gaps: u64,
    /// Solver failures that needed a fallback.
    pub fallbacks: u64,
    /// [`NodeState`] as u8.
    #[schemars(schema_with = "crate::codes::node_state")]
    pub state: u8,
    /// Last solver status ([`crate::SolverStatus`] as u8).
    #[schemars(schema_with = "crate::codes::solver_status")]
    pub last_status: u8,
    #[serde(skip)]
    pub _pad: [u8; 6],
}

impl Health {
    pub fn validate(&self) -> Result<(), ValidationError> {
        if NodeState::from_u8(self.state).is_none() {
            return Err(ValidationError::Invalid {
                field: "state",
                reason: "unknown node state",
            });
        }
        if crate::SolverStatus::from_u8(self.last_status).is_none() {
            return Err(ValidationError::Invalid {
                field: "last_status",
                reason: "unknown solver status code",
            });
        }
        Ok(())
    }
}
