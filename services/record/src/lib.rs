//! What a run records and serves, apart from control: the CSV time series and the MCAP
//! recording of `ddev run` and `ddev sim`, the recorder of a deployed stack (rotating files
//! within disk limits), the live view on the Foxglove WebSocket protocol behind its gate, and
//! the salvage of a recording that was never closed. Every writer here is an observer: a
//! failed write is counted and named once, never a reason to stop or slow a control process.

pub mod csv_out;
pub mod csv_schema;
pub mod deadline_tail;
pub mod deployed;
pub mod derived;
pub mod folder;
pub mod live;
pub mod mcap_out;
pub mod mcap_run;
pub mod mcap_salvage;
pub mod output_errors;
pub mod record_sink;
pub mod run_recorder;
pub mod taps;
pub mod tick_row;
pub mod viewer_schema;
