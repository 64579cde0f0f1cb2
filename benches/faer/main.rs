//! faer against nalgebra on the project's own linear algebra, in one run, with criterion.
//!
//! Each operation is computed by nalgebra and by faer, and where the core has its own loops
//! by those too ("handwritten": the AMPC's own kernels and loops, copied where they are
//! private and checked against the core's results), on the matrices the cores build: the
//! AMPC's (the embedded `ampc.toml` at N_p = 16, 48, 75 on the replayed states of the 62 km/h
//! double lane change), the DYC's Riccati designs over its speed grids, and the estimator's
//! covariance on the 72 km/h double lane change's sensor frames. Before anything is timed
//! every implementation's result is checked against the first one to 1e-10 of its largest
//! entry; a mismatch stops the bench, since timing two different computations would compare
//! nothing.
//!
//! faer is built without rayon and every call is given `Par::Seq`: a control step runs on one
//! thread. The faer variants use faer's in-place, preallocated entry points wherever the
//! core's code allocates nothing, so that both sides do the same work per call.
//!
//! Prints criterion's figures, then a table of the medians and their ratios.

mod ampc;
mod compare;
mod dyc;
mod estimator;

use std::time::{Duration, SystemTime};

use criterion::Criterion;

fn main() {
    let started = SystemTime::now();
    let mut crit = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .output_directory(&compare::criterion_dir())
        .configure_from_args();
    let mut rows = Vec::new();
    let steps: [(&str, compare::Step); 3] = [
        ("AMPC", ampc::bench),
        ("DYC", dyc::bench),
        ("estimator", estimator::bench),
    ];
    for (name, step) in steps {
        if let Err(e) = step(&mut crit, &mut rows) {
            eprintln!("{name}: {e}");
            return;
        }
    }
    crit.final_summary();
    compare::print_table(&rows, started);
}
