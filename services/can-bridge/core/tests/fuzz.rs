//! The vehicle side's decoder under random input (a bounded, seeded fuzz run in `cargo test`):
//! random frames — known and unknown ids, any bytes — never panic and never give a non-finite
//! actuator command; a single flipped bit in a valid command frame is always caught by the
//! E2E check (CRC-8 SAE J1850 detects every single-bit error), and the command is not applied.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code: a panic is a failure

use ddev_can::{Ecus, Frame, VehicleCodec};
use proptest::prelude::*;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 300,
        rng_seed: proptest::test_runner::RngSeed::Fixed(11),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn random_frames_never_panic_nor_command_garbage(
        ticks in prop::collection::vec(
            prop::collection::vec((0u32..0x800, any::<bool>(), prop::array::uniform8(any::<u8>())), 0..12),
            1..40,
        ),
        known in prop::collection::vec(0usize..5, 0..8),
    ) {
        let codec = VehicleCodec::ddev().unwrap();
        // the ids the DBC knows, so that random data meets the real decoder too
        let ids: Vec<u32> = (0..4)
            .map(|i| codec.torque_cmd(i, 0.0, true, 0).unwrap().id)
            .chain([codec.steering_cmd(0.0, true, 0).unwrap().id])
            .collect();
        let mut ecus = Ecus::new(codec, 5);
        for (t, frames) in ticks.iter().enumerate() {
            let mut fs: Vec<Frame> = frames
                .iter()
                .map(|(id, extended, data)| Frame { id: *id, extended: *extended, data: *data })
                .collect();
            if let (Some(k), Some(f)) = (known.get(t % known.len().max(1)), fs.first_mut()) {
                f.id = ids[*k];
                f.extended = false;
            }
            let (torque, delta) = ecus.receive(&fs);
            prop_assert!(torque.iter().all(|v| v.is_finite()) && delta.is_finite());
        }
    }

    #[test]
    fn a_flipped_bit_in_a_command_frame_is_caught(
        wheel in 0usize..5,
        value in -400.0f64..400.0,
        counter in 0u8..16,
        bit in 0usize..64,
    ) {
        let codec = VehicleCodec::ddev().unwrap();
        let frame = |c: u8| match wheel {
            4 => codec.steering_cmd(value * 1e-3, true, c).unwrap(),
            w => codec.torque_cmd(w, value, true, c).unwrap(),
        };
        let mut ecus = Ecus::new(codec.clone(), 5);
        // a valid frame first (the receiver learns the counter), then the next one, corrupted
        ecus.receive(&[frame(counter)]);
        let before = ecus.counters();
        let mut bad = frame((counter + 1) & 0x0F);
        bad.data[bit / 8] ^= 1 << (bit % 8);
        let (torque, delta) = ecus.receive(&[bad]);
        let after = ecus.counters();
        prop_assert_eq!(after.e2e_errors, before.e2e_errors + 1, "bit {} not caught", bit);
        prop_assert_eq!(after.accepted, before.accepted);
        prop_assert!(torque.iter().all(|v| v.is_finite()) && delta.is_finite());
    }
}
