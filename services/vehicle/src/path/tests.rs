use super::*;

fn reference() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/dlc_paths.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn double_lane_change_matches_the_reference_samples() {
    let g = reference();
    let path = Path::from_spec(&PathSpec::DoubleLaneChange { length_m: 200.0 });
    for (x, v) in g["gong_samples"].as_object().unwrap() {
        let x: f64 = x.parse().unwrap();
        let (y, dy, _) = double_lane_change(x);
        assert!((y - v["Y"].as_f64().unwrap()).abs() < 1e-9, "Y({x})");
        assert!(
            (dy.atan() - v["phi"].as_f64().unwrap()).abs() < 1e-9,
            "phi({x})"
        );
        // the arc-length path: nearest point at (x, Y(x)) has that heading and curvature
        let p = path.project(x, y, None);
        assert!(p.lateral_error_m.abs() < 1e-4, "on the path at X={x}");
        assert!((p.point.heading - v["phi"].as_f64().unwrap()).abs() < 1e-3);
        assert!(
            (p.point.curvature - v["kappa"].as_f64().unwrap()).abs() < 1e-3,
            "kappa({x})"
        );
    }
}

#[test]
fn iso_gates_match_the_reference_and_the_centre_line_passes_them() {
    let g = reference();
    for (key, v) in g["iso3888"].as_object().unwrap() {
        let w = v["vehicle_width"].as_f64().unwrap();
        let (gates, spec) = if key.starts_with("1_") {
            (
                iso3888_1_gates(w),
                PathSpec::Iso3888_1 {
                    vehicle_width_m: w,
                    length_m: 150.0,
                },
            )
        } else {
            (
                iso3888_2_gates(w),
                PathSpec::Iso3888_2 {
                    vehicle_width_m: w,
                    length_m: 100.0,
                },
            )
        };
        let path = Path::from_spec(&spec);
        for (gate, want) in gates.iter().zip(v["gates"].as_array().unwrap()) {
            for (got, name) in [
                (gate.x_start, "x_start"),
                (gate.x_end, "x_end"),
                (gate.y_right, "y_right"),
                (gate.y_left, "y_left"),
            ] {
                assert!(
                    (got - want[name].as_f64().unwrap()).abs() < 1e-9,
                    "{key} {name}"
                );
            }
            let mid = 0.5 * (gate.x_start + gate.x_end);
            let p = path.project(mid, gate.centre(), None);
            assert!(
                p.lateral_error_m.abs() < 1e-3,
                "{key}: centre line through the gate"
            );
        }
    }
}

#[test]
fn straight_line_and_queries() {
    let path = Path::from_spec(&PathSpec::Straight {
        y_m: 1.0,
        length_m: 100.0,
    });
    assert!((path.length() - 100.0).abs() < DS);
    let p = path.at(42.0);
    assert!((p.x - 42.0).abs() < 1e-9 && p.y == 1.0 && p.heading == 0.0);
    let pr = path.project(30.0, 0.0, Some(29.0));
    assert!(
        (pr.lateral_error_m + 1.0).abs() < 1e-12,
        "vehicle right of the path"
    );
    assert!((pr.point.s - 30.0).abs() < 1e-9);
    // beyond the ends: clamped
    assert_eq!(path.at(-5.0).s, 0.0);
    assert!((path.at(1e9).s - path.length()).abs() < 1e-9);
}

#[test]
fn polyline_paths_have_heading_and_curvature() {
    // quarter circle of radius 50 m as a polyline
    let pts: Vec<[f64; 2]> = (0..=90)
        .map(|d| {
            let t = f64::from(d).to_radians();
            [50.0 * t.sin(), 50.0 * (1.0 - t.cos())]
        })
        .collect();
    let path = Path::from_points(&pts);
    let mid = path.at(path.length() / 2.0);
    assert!((mid.heading - std::f64::consts::FRAC_PI_4).abs() < 0.01);
    assert!(
        (mid.curvature - 1.0 / 50.0).abs() < 0.002,
        "{mid:?} len {}",
        path.length()
    );
    let pr = path.project(0.0, 49.0 + 1.0, None); // the circle's centre (0, 50)
    assert!(
        pr.lateral_error_m > 0.0,
        "centre lies to the left of a left turn"
    );
}

#[test]
fn a_points_path_needs_two_points() {
    let e = PathSpec::Points {
        points: vec![[0.0, 0.0]],
    }
    .validate()
    .unwrap_err();
    assert_eq!(e.field, "points");
    assert!(e.allowed.contains("at least 2"));
    let same = PathSpec::Points {
        points: vec![[1.0, 1.0], [1.0, 1.0]],
    };
    assert!(same.validate().is_err(), "zero-length path refused");
}

#[test]
fn wrap_angle_range() {
    use std::f64::consts::PI;
    assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
    assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
    assert!((wrap_angle(2.0 * PI + 0.1) - 0.1).abs() < 1e-12);
}

#[test]
fn the_nearest_sample_is_the_first_minimum_of_a_sequential_scan() {
    // the interleaved scan against the plain one, on query points near and far from a
    // curved path, every window length modulo 4, and ties (points equidistant by symmetry)
    let path = Path::from_spec(&PathSpec::DoubleLaneChange { length_m: 60.0 });
    let mut seed = 11u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for k in 0..400 {
        let (x, y) = (70.0 * rnd() - 5.0, 8.0 * rnd() - 2.0);
        let lo = (k * 7) % 300;
        let hi = lo + k % 9 + (k % 3) * 100;
        assert_eq!(
            path.nearest_sample(x, y, lo, hi),
            scan_of(&path, x, y, lo, hi),
            "k = {k}"
        );
    }
    // a straight path and a point on its normal through a sample's midpoint: two equal minima
    let line = Path::from_spec(&PathSpec::Straight {
        y_m: 0.0,
        length_m: 10.0,
    });
    let mid = 0.5 * (line.x[41] + line.x[42]);
    assert_eq!(
        line.nearest_sample(mid, 1.0, 0, 100),
        scan_of(&line, mid, 1.0, 0, 100)
    );
    assert_eq!(line.nearest_sample(mid, 1.0, 0, 100).1, 41);
}

/// The plain sequential scan: the first sample of least squared distance.
fn scan_of(p: &Path, x: f64, y: f64, lo: usize, hi: usize) -> (f64, usize) {
    let mut best = (f64::INFINITY, lo);
    for i in lo..=hi {
        let d = (p.x[i] - x).powi(2) + (p.y[i] - y).powi(2);
        if d < best.0 {
            best = (d, i);
        }
    }
    best
}
