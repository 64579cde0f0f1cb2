//! What a node tells the outside: Health each tick (the alive counter advances, the
//! heartbeat the systemd watchdog reads), and at exit the report `ddev run` reads (`DONE
//! {json}` on stdout), systemd's STOPPING=1 and the cycle trace.

use std::io::Write;
use std::sync::atomic::Ordering;

use ddev_types::{Header, Health};

use super::{CYCLES_KEPT, Monitor, NodeReport};
use crate::RuntimeError;
use crate::systemd::notify_stopping;

impl Monitor {
    /// Publish this tick's Health (once per tick: the alive counter advances).
    pub fn publish_health(&mut self, header: &Header) -> Result<(), RuntimeError> {
        self.counters.ticks += 1;
        self.beat();
        if self.counters.ticks.is_multiple_of(self.summary_every) {
            let c = &self.counters;
            // formatted only when DDEV_LOG enables info
            tracing::info!(
                node = self.name,
                tick = header.seq,
                ticks = c.ticks,
                deadline_misses = c.deadline_misses,
                invalid_inputs = c.invalid_inputs,
                seq_gaps = c.seq_gaps,
                fallbacks = c.fallbacks,
                "summary of the last second of ticks"
            );
        }
        self.health
            .send(Health {
                // the tick's header with its trace as far as this node (the bridge's: the
                // whole pipeline, which the recorder turns into each tick's latency)
                header: *header,
                alive_counter: self.counters.ticks,
                deadline_misses: self.counters.deadline_misses,
                invalid_inputs: self.counters.invalid_inputs,
                seq_gaps: self.counters.seq_gaps,
                fallbacks: self.counters.fallbacks,
                state: self.state as u8,
                last_status: self.last_status,
                _pad: [0; 6],
            })
            .map(|_| ())
    }

    /// Tell `ddev run` the final counters (`DONE {json}` on stdout) and systemd STOPPING=1.
    /// The log is flushed first, so that the report can say which log lines were lost.
    pub fn report(&self, extra: &[(&str, u64)]) {
        self.heartbeat.stop.store(true, Ordering::Relaxed);
        notify_stopping(self.name, self.counters.ticks);
        if self.cycles.dropped() > 0 {
            tracing::info!(
                node = self.name,
                dropped = self.cycles.dropped(),
                "cycle trace: the oldest cycles were overwritten (ring of {CYCLES_KEPT})"
            );
        }
        let mut notes = self.notes.clone();
        if let Err(e) = ddev_config::output::write(&self.cycles_path, self.cycles.to_csv()) {
            notes.push(format!(
                "cycle trace not written: {}: {e}",
                self.cycles_path.display()
            ));
        }
        crate::telemetry::flush();
        notes.extend(crate::telemetry::lost());
        let r = NodeReport {
            node: self.name.to_string(),
            counters: self.counters,
            extra: extra
                .iter()
                .map(|(k, v)| (k.to_string(), *v))
                .chain([(
                    "foreign_publisher".to_string(),
                    crate::identity::foreign_samples(),
                )])
                .collect(),
            notes,
        };
        if let Ok(json) = serde_json::to_string(&r) {
            let mut out = std::io::stdout();
            let _ = writeln!(out, "DONE {json}");
            let _ = out.flush();
        }
    }
}
