//! The per-cycle trace of a stage's work: a fixed ring of the newest cycles, allocated once at
//! start-up, whatever the run's length (a systemd run has no end; a day-long run must not lock
//! hundreds of MB per node). Written at exit as `<node>.csv` (seq, start_ns, end_ns).

/// One cycle of a stage's work: its tick and CLOCK_MONOTONIC start and end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cycle {
    pub seq: u64,
    pub start_ns: u64,
    pub end_ns: u64,
}

/// How many cycles a node keeps: 10 min 55 s of 10 ms ticks, 1.5 MiB.
pub const CYCLES_KEPT: usize = 1 << 16;

/// The newest `capacity` cycles; older ones are overwritten and counted.
#[derive(Debug)]
pub struct CycleRing {
    buf: Vec<Cycle>,
    /// Where the next cycle goes.
    next: usize,
    /// Cycles recorded in all.
    total: u64,
}

impl CycleRing {
    pub fn new(capacity: usize) -> Self {
        Self {
            buf: vec![Cycle::default(); capacity.max(1)],
            next: 0,
            total: 0,
        }
    }

    /// Record one cycle (no allocation).
    pub fn push(&mut self, c: Cycle) {
        self.buf[self.next] = c;
        self.next = (self.next + 1) % self.buf.len();
        self.total += 1;
    }

    /// Cycles overwritten (the oldest of a long run).
    pub fn dropped(&self) -> u64 {
        self.total.saturating_sub(self.buf.len() as u64)
    }

    /// The kept cycles, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &Cycle> {
        let kept = (self.total.min(self.buf.len() as u64)) as usize;
        let start = (self.next + self.buf.len() - kept) % self.buf.len();
        (0..kept).map(move |i| &self.buf[(start + i) % self.buf.len()])
    }

    /// The CSV the run's trace reads (`ddev run --trace`).
    pub fn to_csv(&self) -> String {
        let mut text = String::from("seq,start_ns,end_ns\n");
        for c in self.iter() {
            text.push_str(&format!("{},{},{}\n", c.seq, c.start_ns, c.end_ns));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cycle(seq: u64) -> Cycle {
        Cycle {
            seq,
            start_ns: seq * 10,
            end_ns: seq * 10 + 3,
        }
    }

    #[test]
    fn keeps_the_newest_in_order_and_counts_the_rest() {
        let mut r = CycleRing::new(4);
        for k in 0..3 {
            r.push(cycle(k));
        }
        let seqs: Vec<u64> = r.iter().map(|c| c.seq).collect();
        assert_eq!(seqs, [0, 1, 2]);
        assert_eq!(r.dropped(), 0);
        for k in 3..10 {
            r.push(cycle(k));
        }
        let seqs: Vec<u64> = r.iter().map(|c| c.seq).collect();
        assert_eq!(seqs, [6, 7, 8, 9], "the newest four, oldest first");
        assert_eq!(r.dropped(), 6);
        assert!(r.to_csv().starts_with("seq,start_ns,end_ns\n6,60,63\n"));
    }
}
