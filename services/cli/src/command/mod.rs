//! One file per verb: its command line (clap), turned into the library's plain options,
//! the call, and what is printed.

pub mod record;
pub mod recover;
pub mod variant_args;
