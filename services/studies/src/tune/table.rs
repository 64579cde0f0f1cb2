//! The AMPC table config `ddev tune-ampc` writes.

use std::fmt::Write as _;

use super::objective::Manoeuvre;
use super::{NEAR_BEST, TuneOptions};

/// The AMPC table config: the base file's common settings, then the schedule's points (the
/// first road's), then the other roads' tables.
pub(super) fn table_text(
    args: &TuneOptions,
    base_text: &str,
    tables: &[(Option<f64>, Vec<[f64; 4]>)],
) -> String {
    let common = base_text
        .split("\n[schedule]")
        .next()
        .unwrap_or("")
        .lines()
        .filter(|l| !l.starts_with("name =") && !l.starts_with("# AMPC"))
        .collect::<Vec<_>>()
        .join("\n");
    let mut text = String::new();
    let _ = writeln!(
        text,
        "# AMPC table tuned on our plant by `ddev tune-ampc` (the paper's section 4.2 procedure,\n\
         # automated): at each speed every grid point as a fixed LTV MPC on\n\
         # {};\n\
         # best summed J = RMS(dY)/0.1 m + RMS(yaw-rate error)/2 deg/s + RMS(beta)/1 deg; of the\n\
         # points within {:.0} % of the best the nearest to the row below, then the lowest lateral\n\
         # error. Held out (reported, not chosen on): {}.",
        Manoeuvre::TRAINING.map(Manoeuvre::label).join(", "),
        NEAR_BEST * 100.0,
        Manoeuvre::HELD_OUT.label()
    );
    if tables.len() > 1 {
        let _ = writeln!(
            text,
            "# On the other roads also nearest to the first road's row at the same speed (smooth\n\
             # over mu)."
        );
    }
    let _ = writeln!(
        text,
        "# Grid: Np {:?}, Qy {:?}, R_delta {:?}.",
        args.np, args.q_y, args.r_delta
    );
    let _ = writeln!(text, "name = \"ampc\"");
    let _ = writeln!(text, "{}", common.trim_end());
    let rows = |text: &mut String, points: &[[f64; 4]]| {
        for p in points {
            let _ = writeln!(text, "  [{:.1}, {}, {:.1}, {:.1}],", p[0], p[1], p[2], p[3]);
        }
        let _ = writeln!(text, "]");
    };
    let _ = writeln!(
        text,
        "\n[schedule]\nkind = \"adaptive\"\n# [speed_kmh, Np, Qy, R_delta]; held outside the first and last rows."
    );
    let Some(((first_mu, first), others)) = tables.split_first() else {
        return text;
    };
    if let Some(mu) = first_mu {
        let _ = writeln!(
            text,
            "# One table per road mu (the controllers told it); between two, interpolated.\nmu = {mu}"
        );
    }
    let _ = writeln!(text, "points = [");
    rows(&mut text, first);
    for (mu, points) in others {
        let _ = writeln!(
            text,
            "\n[[schedule.roads]]\nmu = {}\npoints = [",
            mu.unwrap_or(0.6)
        );
        rows(&mut text, points);
    }
    text
}
