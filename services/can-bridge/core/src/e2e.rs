//! End-to-end protection of a frame, in the spirit of AUTOSAR E2E profile 1: a 4-bit alive
//! counter in byte 6 (low nibble) and a CRC-8 SAE J1850 in byte 7 over the data ID (the low
//! byte of the CAN id) followed by bytes 0..=6.

/// CRC-8/SAE-J1850 (polynomial 0x1D, initial value 0xFF, final XOR 0xFF), the `crc` crate's
/// catalogue entry; its table is built at compile time, so a frame's CRC allocates nothing.
const J1850: crc::Crc<u8> = crc::Crc::<u8>::new(&crc::CRC_8_SAE_J1850);

/// CRC-8 SAE J1850 of `bytes`.
pub fn crc8_j1850(bytes: &[u8]) -> u8 {
    J1850.checksum(bytes)
}

/// The CRC of a frame with identifier `id` and payload `data` (byte 7 excluded).
pub fn frame_crc(id: u32, data: &[u8; 8]) -> u8 {
    let mut digest = J1850.digest();
    digest.update(&[(id & 0xFF) as u8]);
    digest.update(&data[..7]);
    digest.finalize()
}

/// Write counter and CRC into bytes 6 and 7 (the counter's high nibble bits stay zero).
pub fn protect(id: u32, data: &mut [u8; 8], counter: u8) {
    data[6] = (data[6] & 0xF0) | (counter & 0x0F);
    data[7] = frame_crc(id, data);
}

/// What a receiver found wrong with a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum E2eError {
    #[error("CRC mismatch")]
    Crc,
    #[error("alive counter {got} after {last}: expected {last}+1 (mod 16)")]
    Counter { last: u8, got: u8 },
}

/// Receiver side: checks CRC and that the counter advanced by exactly one.
///
/// A frame whose counter is off is refused and does not move the receiver: the sender's next
/// frame is still taken. So one stray frame that passes the CRC by chance (an 8-bit CRC lets
/// one in 256 through) costs the sender no frame of its own. The receiver follows a sender
/// that really jumped (frames lost) once two frames in a row agree: the refused one and the
/// next after it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct E2eReceiver {
    last: Option<u8>,
    /// The counter of the last refused frame: a next frame one after it resynchronises.
    refused: Option<u8>,
}

impl E2eReceiver {
    pub fn check(&mut self, id: u32, data: &[u8; 8]) -> Result<(), E2eError> {
        if frame_crc(id, data) != data[7] {
            return Err(E2eError::Crc);
        }
        let got = data[6] & 0x0F;
        let next = |c: u8| (c + 1) & 0x0F;
        match self.last {
            Some(last) if got != next(last) && self.refused.is_none_or(|r| got != next(r)) => {
                self.refused = Some(got);
                Err(E2eError::Counter { last, got })
            }
            _ => {
                (self.last, self.refused) = (Some(got), None);
                Ok(())
            }
        }
    }
}

/// The receive side of `N` senders, one slot each (e.g. five ECUs): every frame is
/// E2E-checked ([`E2eReceiver`]), and a sender with no valid frame for more than
/// `timeout_ticks` ticks has timed out until its next valid one. Both ends of the vehicle bus
/// use it: the inverters on the commands, the bridge on the feedback.
#[derive(Debug, Clone, Copy)]
pub struct WatchedSenders<const N: usize> {
    rx: [E2eReceiver; N],
    since_fresh: [u32; N],
    fresh: [bool; N],
    timeout_ticks: u32,
}

impl<const N: usize> WatchedSenders<N> {
    /// Every sender counts as fresh at start-up.
    pub fn new(timeout_ticks: u32) -> Self {
        Self {
            rx: [E2eReceiver::default(); N],
            since_fresh: [0; N],
            fresh: [false; N],
            timeout_ticks,
        }
    }

    /// Check a frame of sender `slot`; a valid one makes the sender fresh this tick.
    pub fn check(&mut self, slot: usize, id: u32, data: &[u8; 8]) -> Result<(), E2eError> {
        self.rx[slot].check(id, data)?;
        self.fresh[slot] = true;
        Ok(())
    }

    /// Close the tick; returns how many senders timed out just now (once per episode).
    pub fn end_tick(&mut self) -> u64 {
        let mut new = 0;
        for (n, fresh) in self.since_fresh.iter_mut().zip(&mut self.fresh) {
            *n = if *fresh { 0 } else { n.saturating_add(1) };
            new += u64::from(*n == self.timeout_ticks + 1);
            *fresh = false;
        }
        new
    }

    /// Whether sender `slot` has been silent for more than the timeout.
    pub fn timed_out(&self, slot: usize) -> bool {
        self.since_fresh[slot] > self.timeout_ticks
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(counter: u8) -> [u8; 8] {
        let mut d = [1, 2, 3, 4, 5, 6, 0, 0];
        protect(0x123, &mut d, counter);
        d
    }

    /// A stray frame with a wrong counter (it passed the CRC by chance) is refused and costs
    /// the sender's next frame nothing; a sender that jumped is followed after two frames;
    /// a stuck counter is refused every time.
    #[test]
    fn a_stray_frame_costs_the_sender_nothing_and_a_jump_is_followed() {
        let mut rx = E2eReceiver::default();
        assert_eq!(rx.check(0x123, &frame(3)), Ok(()));
        assert!(rx.check(0x123, &frame(11)).is_err(), "the stray frame");
        assert_eq!(rx.check(0x123, &frame(4)), Ok(()), "the sender's next");
        // a jump (frames 5 and 6 lost): refused once, then followed
        assert!(rx.check(0x123, &frame(7)).is_err());
        assert_eq!(rx.check(0x123, &frame(8)), Ok(()));
        assert_eq!(rx.check(0x123, &frame(9)), Ok(()));
        // stuck
        assert!(rx.check(0x123, &frame(9)).is_err());
        assert!(rx.check(0x123, &frame(9)).is_err());
        assert!(rx.check(0x123, &frame(9)).is_err());
        assert_eq!(rx.check(0x123, &frame(10)), Ok(()));
    }

    #[test]
    fn crc8_j1850_check_value() {
        // the catalogue check value of CRC-8/SAE-J1850 over "123456789"
        assert_eq!(crc8_j1850(b"123456789"), 0x4B);
        assert_eq!(crc8_j1850(&[]), 0x00);
    }

    /// The CRC bit by bit, as the SAE J1850 standard defines it: the reference the crate's
    /// table must equal.
    fn bitwise(bytes: &[u8]) -> u8 {
        let mut crc: u8 = 0xFF;
        for &b in bytes {
            crc ^= b;
            for _ in 0..8 {
                crc = if crc & 0x80 != 0 {
                    (crc << 1) ^ 0x1D
                } else {
                    crc << 1
                };
            }
        }
        crc ^ 0xFF
    }

    proptest::proptest! {
        #[test]
        fn the_frame_crc_is_j1850_over_the_data_id_and_bytes_0_to_6(
            id in 0u32..0x800,
            data in proptest::array::uniform8(0u8..),
        ) {
            let mut covered = vec![(id & 0xFF) as u8];
            covered.extend_from_slice(&data[..7]);
            proptest::prop_assert_eq!(frame_crc(id, &data), bitwise(&covered));
        }
    }

    #[test]
    fn receiver_detects_bad_crc_and_skipped_or_repeated_counters() {
        let mut rx = E2eReceiver::default();
        let mut f = [1, 2, 3, 4, 5, 6, 0, 0];
        for c in 0..20u8 {
            protect(0x100, &mut f, c);
            assert_eq!(rx.check(0x100, &f), Ok(()), "counter {c}");
        }
        protect(0x100, &mut f, 5);
        assert!(matches!(rx.check(0x100, &f), Err(E2eError::Counter { .. })));
        protect(0x100, &mut f, 6);
        assert_eq!(rx.check(0x100, &f), Ok(()));
        f[0] ^= 0x40;
        assert_eq!(rx.check(0x100, &f), Err(E2eError::Crc));
        // the data ID is part of the CRC: the same bytes under another id fail
        let mut g = [0u8; 8];
        protect(0x101, &mut g, 0);
        assert_eq!(E2eReceiver::default().check(0x102, &g), Err(E2eError::Crc));
    }
}
