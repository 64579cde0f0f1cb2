//! Runnable examples of ddev-control's public API, one program each (this library is empty:
//! a package needs one target besides its examples). Run one with
//! `cargo run -p ddev-examples --example <name>`:
//!
//! - `ampc_step`: one AMPC step on a hand-made vehicle state;
//! - `closed_loop`: the closed loop on the embedded double lane change, with and without DYC;
//! - `republish`: a stage's relay over iceoryx2 (subscribe, publish again);
//! - `read_recording`: the channels of an MCAP recording and its first vehicle state;
//! - `can_frames`: a torque command frame encoded and an inverter feedback frame decoded.
