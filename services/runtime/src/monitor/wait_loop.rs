//! The wait loop: the trigger's listener in a WaitSet with the input deadline as the
//! timeout; each wake-up takes the newest sample, admits it and calls the stage; a deadline
//! passed calls the stage with [`Input::Missed`].

use std::time::Duration;

use ddev_types::{Message, NodeState, Stamp};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use iceoryx2::port::listener::Listener;

use super::{Ended, Flow, Input, Monitor};
use crate::clock::monotonic_ns;
use crate::ports::SocketService;
use crate::{RuntimeError, Sub};

impl Monitor {
    /// Run the stage on `trigger` until `step` says [`Flow::Done`] or a signal arrives. Each
    /// sample is stamped `received` in its trace as it is taken (the stage's work, and any
    /// injected delay, count from there).
    ///
    /// The deadline runs from the last **valid sample**, never from the last wake-up: the
    /// WaitSet only waits (up to the time left), and a notification that brings no valid
    /// sample (a rogue notifier, a rejected sample) leaves the deadline where it was. After a
    /// miss the next one is due a deadline later.
    pub fn run<T: Message>(
        &mut self,
        trigger: &Sub<T>,
        received: Stamp,
        mut step: impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Ended, RuntimeError> {
        self.set_state(NodeState::Running);
        let ended = match trigger.socket_listener() {
            Some(listener) => self.run_waitset(listener, trigger, received, &mut step),
            None => self.run_blocking(trigger, received, &mut step),
        };
        self.set_state(NodeState::Stopping);
        ended
    }

    /// Socket events: the listener in a WaitSet, the time left to the deadline its timeout.
    fn run_waitset<T: Message>(
        &mut self,
        listener: &Listener<SocketService>,
        trigger: &Sub<T>,
        received: Stamp,
        step: &mut impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Ended, RuntimeError> {
        let waitset = WaitSetBuilder::new()
            .create::<SocketService>()
            .map_err(RuntimeError::iceoryx2(trigger.topic(), "create waitset"))?;
        let guard = waitset
            .attach_notification(listener)
            .map_err(RuntimeError::iceoryx2(trigger.topic(), "attach to waitset"))?;
        let mut due = Due::new(self);
        loop {
            if due.passed() {
                if self.on_due(&mut due, trigger, step)? == Flow::Done {
                    return Ok(Ended::Done);
                }
                continue;
            }
            let mut outcome: Result<Flow, RuntimeError> = Ok(Flow::Continue);
            let run = waitset
                .wait_and_process_once_with_timeout(
                    |id: WaitSetAttachmentId<SocketService>| {
                        if !id.has_event_from(&guard) {
                            return CallbackProgression::Continue;
                        }
                        self.beat();
                        outcome = self.on_samples(trigger, received, step);
                        match outcome {
                            Ok(Flow::Continue) => CallbackProgression::Continue,
                            _ => CallbackProgression::Stop,
                        }
                    },
                    due.left(),
                )
                .map_err(RuntimeError::iceoryx2(trigger.topic(), "wait"))?;
            due.follow(self.last_input_ns);
            match run {
                WaitSetRunResult::TerminationRequest => return Ok(Ended::Signal),
                // an EINTR of the WaitSet's epoll is an "Interrupt" whatever caused it; after
                // a SIGSTOP/SIGCONT (a stalled process resuming) no signal asked us to end
                WaitSetRunResult::Interrupt if crate::signals::termination_requested() => {
                    return Ok(Ended::Signal);
                }
                _ => {}
            }
            if outcome? == Flow::Done {
                return Ok(Ended::Done);
            }
        }
    }

    /// Semaphore events: a blocking wait on the listener that the thread's wake timer ends
    /// at the deadline (one primitive, no polling; see `ports::events`).
    fn run_blocking<T: Message>(
        &mut self,
        trigger: &Sub<T>,
        received: Stamp,
        step: &mut impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Ended, RuntimeError> {
        // a sticky flag, and a handler without SA_RESTART: SIGTERM ends the semaphore wait
        crate::signals::install();
        let mut due = Due::new(self);
        loop {
            if due.passed() {
                if self.on_due(&mut due, trigger, step)? == Flow::Done {
                    return Ok(Ended::Done);
                }
                continue;
            }
            // the timer is disarmed after the step has published, not between the wake-up
            // and the sample (one syscall off every hop's latency)
            let woke = trigger.wait_until_armed(due.due_ns);
            let flow = match woke {
                Ok(true) if !crate::signals::termination_requested() => {
                    self.beat();
                    let flow = self.on_samples(trigger, received, step);
                    due.follow(self.last_input_ns);
                    Some(flow)
                }
                _ => None,
            };
            crate::ports::WakeTimer::disarm_this_thread();
            woke?;
            if crate::signals::termination_requested() {
                return Ok(Ended::Signal);
            }
            if let Some(flow) = flow
                && flow? == Flow::Done
            {
                return Ok(Ended::Done);
            }
        }
    }

    /// The deadline passed without a valid sample: a miss, and the next one a deadline on.
    fn on_due<T: Message>(
        &mut self,
        due: &mut Due,
        trigger: &Sub<T>,
        step: &mut impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Flow, RuntimeError> {
        self.beat();
        due.after_miss();
        self.on_missed(trigger, step)
    }

    fn on_samples<T: Message>(
        &mut self,
        trigger: &Sub<T>,
        received: Stamp,
        step: &mut impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Flow, RuntimeError> {
        trigger.consume_events()?;
        // latest value wins: a stage that fell behind acts on the newest (gaps are counted)
        let mut newest = None;
        trigger.drain(|v| newest = Some(v))?;
        if trigger.take_new_producer() {
            // a restarted producer (verified as such) counts its ticks afresh
            self.last_seq = None;
        }
        let Some(v) = newest else {
            return Ok(Flow::Continue);
        };
        let now = monotonic_ns();
        let Some(mut v) = self.admit(trigger.topic(), v) else {
            return step(self, Input::Missed);
        };
        v.header_mut().trace.stamp(received, now);
        self.last_input_ns = now;
        let seq = v.header().seq;
        self.injection.maybe_crash(seq);
        self.injection.maybe_delay(seq);
        let flow = step(self, Input::Sample(v))?;
        let end = monotonic_ns();
        self.record_cycle(seq, now, end);
        self.check_budget(seq, now, end);
        Ok(flow)
    }

    fn on_missed<T: Message>(
        &mut self,
        trigger: &Sub<T>,
        step: &mut impl FnMut(&mut Monitor, Input<T>) -> Result<Flow, RuntimeError>,
    ) -> Result<Flow, RuntimeError> {
        if self.lockstep {
            return Err(RuntimeError::Topic {
                topic: trigger.topic(),
                reason: format!(
                    "no input for {:?} (lockstep: has a node died?)",
                    self.deadline
                ),
            });
        }
        let Some(last) = self.last_seq else {
            return Ok(Flow::Continue); // not started yet: nothing is late
        };
        let tick = last + 1;
        self.deadline_miss(
            &format!("input {}", trigger.topic()),
            tick,
            None,
            "input late",
        );
        step(self, Input::Missed)
    }
}

/// When the next input is due: a deadline after the last valid sample (never after a mere
/// wake-up), or after the last miss.
struct Due {
    deadline_ns: u64,
    valid_ns: u64,
    due_ns: u64,
}

impl Due {
    fn new(mon: &Monitor) -> Self {
        let deadline_ns = u64::try_from(mon.deadline.as_nanos()).unwrap_or(u64::MAX);
        Self {
            deadline_ns,
            valid_ns: mon.last_input_ns,
            due_ns: monotonic_ns().saturating_add(deadline_ns),
        }
    }

    fn passed(&self) -> bool {
        monotonic_ns() >= self.due_ns
    }

    fn left(&self) -> Duration {
        Duration::from_nanos(self.due_ns.saturating_sub(monotonic_ns()))
    }

    /// After a miss the next one is due a deadline later.
    fn after_miss(&mut self) {
        self.due_ns = monotonic_ns().saturating_add(self.deadline_ns);
    }

    /// A new valid sample (its time `last_input_ns`) moves the deadline.
    fn follow(&mut self, last_input_ns: u64) {
        if last_input_ns != self.valid_ns {
            self.valid_ns = last_input_ns;
            self.due_ns = last_input_ns.saturating_add(self.deadline_ns);
        }
    }
}
