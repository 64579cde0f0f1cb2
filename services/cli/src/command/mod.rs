//! One file per verb: its command line (clap), turned into the library's plain options,
//! the call, and what is printed.

pub mod bench;
pub mod clean;
pub mod compare;
pub mod explain;
pub mod export_fmu;
pub mod limits;
pub mod monitor;
pub mod open_loop;
pub mod record;
pub mod recover;
pub mod replay;
pub mod replay_can;
pub mod run;
pub mod run_ref;
pub mod sim;
pub mod topic;
pub mod tune_ampc;
pub mod variant_args;
