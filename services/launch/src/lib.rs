//! The stack as separate OS processes, each verb a plain options struct and a `run`:
//! `ddev run` ([`run`]: the spec from the flags, the sealed configs, the supervisor that
//! starts, restarts and stops the nodes, the report and the trace), attaching to a running
//! stack ([`attach`], [`monitor`], [`topic_tools`]), replaying a recording into one node
//! ([`replay`]) or a bus log into the vehicle computer's stack ([`replay_can`]), and removing
//! what dead runs left ([`clean`], [`cleanup`]).

pub mod attach;
pub mod clean;
pub mod cleanup;
pub mod monitor;
pub mod replay;
pub mod replay_can;
pub mod run;
pub mod supervisor;
pub mod topic_tools;
pub mod trace;
