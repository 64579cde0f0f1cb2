//! The control stack on the runtime: what `ddev run` hands every node ([`RunSpec`]), the
//! deploy topology (`configs/deploy/*.toml`, [`Topology`]) with its checks, the pipeline's
//! latency hops and budgets ([`latency`]), and the sensor topics' publishers ([`sensors`]).
//! The runtime hosts a node from the [`ddev_runtime::Frame`] a spec gives it
//! ([`ddev_runtime::StageSpec`]); everything that names a stage, a config or a sensor lives
//! here.

pub mod latency;
pub mod sensors;
pub mod spec;

pub use ddev_runtime::Clock;
pub use sensors::{SensorPorts, SensorPublisher};
pub use spec::{RunSpec, Topology};
