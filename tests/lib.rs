//! The system tests: in-process runs of the composed stack (equivalence, determinism,
//! faults, the paper's claims), and the workspace's own rules (`house.rs`,
//! `style_limits.rs`). Each file is a test target of its own; their shared set-up is in
//! `support/`.
