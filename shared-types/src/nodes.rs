//! The processes of the stack, by name: one enum instead of strings, so that a node's name,
//! its health topic, its budget and its unit name cannot drift apart.

/// One process of the stack (and `ddev run`'s recorder, a reader of the topics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum NodeId {
    Plant,
    Estimator,
    /// The GNSS ingest: NMEA from the receiver's serial line onto the GNSS topic.
    Gnss,
    Ampc,
    Dyc,
    Allocator,
    CanBridge,
    Recorder,
    /// A benchmark's own ping-pong topics (`ddev bench`, the hop-floor bench).
    Bench,
}

impl NodeId {
    /// The node processes, in the order `ddev run` starts them (consumers first, the
    /// plant, the clock source, last).
    pub const PROCESSES: [NodeId; 7] = [
        NodeId::CanBridge,
        NodeId::Allocator,
        NodeId::Dyc,
        NodeId::Ampc,
        NodeId::Estimator,
        NodeId::Gnss,
        NodeId::Plant,
    ];

    /// The name in topologies, health topics, pid files and `ddev-<name>` unit names.
    pub const fn name(self) -> &'static str {
        match self {
            NodeId::Plant => "plant",
            NodeId::Estimator => "estimator",
            NodeId::Gnss => "gnss",
            NodeId::Ampc => "ampc",
            NodeId::Dyc => "dyc",
            NodeId::Allocator => "allocator",
            NodeId::CanBridge => "can-bridge",
            NodeId::Recorder => "recorder",
            NodeId::Bench => "bench",
        }
    }

    /// The process of that name; `None` for anything else.
    pub fn from_name(name: &str) -> Option<NodeId> {
        Self::PROCESSES.into_iter().find(|n| n.name() == name)
    }

    /// The processes' names, for an error that says what is allowed: "can-bridge, …, plant".
    pub fn process_names() -> String {
        Self::PROCESSES.map(NodeId::name).join(", ")
    }
}

/// A name that is not one of the stack's processes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotANode(pub String);

impl std::fmt::Display for NotANode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:?}: not a node (allowed: one of {})",
            self.0,
            NodeId::process_names()
        )
    }
}

impl std::error::Error for NotANode {}

impl std::str::FromStr for NodeId {
    type Err = NotANode;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_name(s).ok_or_else(|| NotANode(s.to_string()))
    }
}

/// In a topology, a run spec or a fault, a node is written by its name.
impl serde::Serialize for NodeId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for NodeId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

impl std::fmt::Display for NodeId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}
