//! The one set-up, loop and report every triggered stage shares: a node crate implements
//! [`Stage`] (its pure core behind its ports) and calls [`run_stage`]. The plant, the clock of
//! the run, has its own loop (it is not triggered by a topic).
//!
//! What `run_stage` does, in order: tracing; the iceoryx2 node; the trigger subscriber; the
//! stage's own ports ([`Stage::open`]); the [`Monitor`] (Health, deadline log, RT settings,
//! watchdog); READY; in lockstep, wait for the readers of its outputs
//! ([`Stage::wait_for_readers`]); the loop ([`Monitor::run`]); the exit report with the
//! stage's own counters ([`Stage::finish`]).

use ddev_types::{Message, NodeId, Stamp, Topic};

use crate::{Flow, Input, Monitor, RuntimeError, StageSpec, Sub};

/// One control stage of the pipeline.
pub trait Stage: Sized {
    /// Which process this is (its name, health topic, budget, unit).
    const NODE: NodeId;
    /// The trace point stamped when a trigger sample is taken.
    const RECEIVED: Stamp;
    /// The sample that starts a tick.
    type Trigger: Message;
    /// The application's run spec the stage is built from.
    type Spec: StageSpec;

    /// The trigger's topic under this spec (the state topic depends on the state source).
    fn trigger(spec: &Self::Spec) -> Topic<Self::Trigger>;

    /// Build the core from the spec's configs and open the stage's other ports.
    fn open(spec: &Self::Spec, node: &crate::IoxNode) -> Result<Self, RuntimeError>;

    /// After READY: wait until the readers of the stage's outputs are there (lockstep
    /// start-up).
    fn wait_for_readers(&self, spec: &Self::Spec) -> Result<(), RuntimeError>;

    /// One tick: the trigger's newest valid sample, or [`Input::Missed`].
    fn tick(
        &mut self,
        mon: &mut Monitor,
        spec: &Self::Spec,
        input: Input<Self::Trigger>,
    ) -> Result<Flow, RuntimeError>;

    /// After the loop: the stage's own counters for the exit report (its notes go to `mon`).
    fn finish(self, _mon: &mut Monitor, _spec: &Self::Spec) -> Vec<(String, u64)> {
        Vec::new()
    }
}

/// Run stage `S` under `spec` until its last tick or a signal; then, its node gone, release
/// the run's prefix if no other node uses it.
pub fn run_stage<S: Stage>(spec: &S::Spec) -> Result<(), RuntimeError> {
    let frame = spec.frame(S::NODE);
    let r = run_stage_with_node::<S>(spec, &frame);
    frame.release();
    r
}

fn run_stage_with_node<S: Stage>(spec: &S::Spec, frame: &crate::Frame) -> Result<(), RuntimeError> {
    crate::telemetry::init_tracing();
    let name = S::NODE.name();
    let node = frame.node(name)?;
    let trigger = Sub::<S::Trigger>::open(&node, &S::trigger(spec))?;
    let mut stage = S::open(spec, &node)?;
    let mut mon = Monitor::open(&node, name, frame)?;
    crate::ready(name);
    match stage.wait_for_readers(spec) {
        // stopped before the first tick: a clean stop, reported as every stop is
        Err(e) if e.is_stop() => {}
        r => {
            r?;
            mon.run(&trigger, S::RECEIVED, |mon, input| {
                stage.tick(mon, spec, input)
            })?;
        }
    }
    let extra = stage.finish(&mut mon, spec);
    let extra: Vec<(&str, u64)> = extra.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    mon.report(&extra);
    Ok(())
}
