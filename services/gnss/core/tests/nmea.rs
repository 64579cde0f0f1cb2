//! The NMEA line: what the receiver writes parses (the `nmea` crate checks it), round trips
//! within the line's resolution, and every bad-sentence class is counted and gives no fix.
#![allow(clippy::unwrap_used)]

use ddev_gnss::geo::{psi_rad, true_heading_deg};
use ddev_gnss::{Burst, Event, GnssConfig, GnssCounters, GnssIngest, GnssLine, LocalFrame};
use ddev_vehicle::GnssReading;
use ddev_vehicle::config::Validate;

fn fix(t: f64) -> GnssReading {
    GnssReading {
        measured_s: t,
        x_m: 123.456_789,
        y_m: -3.210_987,
        heading_rad: 0.123_456,
        speed_mps: 19.987_654,
    }
}

/// Everything the ingest gave out for these bytes.
fn read(ingest: &mut GnssIngest, bytes: &[u8]) -> Vec<Event> {
    let mut got = Vec::new();
    ingest.push(bytes, &mut |e| got.push(e));
    got
}

fn fixes(events: &[Event]) -> Vec<GnssReading> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Fix(g) => Some(*g),
            Event::Tick { .. } => None,
        })
        .collect()
}

fn epoch_bytes(t: f64, g: Option<&GnssReading>) -> Vec<u8> {
    let mut b = Burst::default();
    b.epoch(&LocalFrame::default(), t, g).unwrap();
    b.as_bytes().to_vec()
}

#[test]
fn every_sentence_the_receiver_writes_is_nmea_0183() {
    let g = fix(3723.45); // 01:02:03.45 on the epoch's day
    for bytes in [epoch_bytes(g.measured_s, Some(&g)), epoch_bytes(1.0, None)] {
        let text = String::from_utf8(bytes).unwrap();
        let lines: Vec<&str> = text.split_terminator("\r\n").collect();
        assert_eq!(lines.len(), 3, "{text}");
        for l in &lines {
            assert!(l.len() + 2 <= 82, "longer than NMEA allows: {l}");
            // an independent parser, which checks the checksum itself
            nmea::parse_str(l).unwrap_or_else(|e| panic!("{l}: {e:?}"));
        }
    }
    let text = String::from_utf8(epoch_bytes(g.measured_s, Some(&g))).unwrap();
    assert!(text.starts_with("$GNGGA,010203.450,4808."), "{text}");
    assert!(text.contains(",4,12,"), "RTK fixed quality: {text}");
    assert!(text.contains("$GNRMC,010203.450,A,"), "{text}");
    assert!(text.contains(",010126,"), "the date 2026-01-01: {text}");
}

#[test]
fn a_fix_round_trips_within_the_lines_resolution() {
    let mut ingest = GnssIngest::new(&GnssConfig::default());
    // a second day: the RMC's date carries the day over
    let g = fix(86_400.0 + 12.3);
    let got = fixes(&read(&mut ingest, &epoch_bytes(g.measured_s, Some(&g))));
    assert_eq!(got.len(), 1);
    let r = got[0];
    assert_eq!(r.measured_s, g.measured_s);
    assert!((r.x_m - g.x_m).abs() < 2e-4, "{} {}", r.x_m, g.x_m);
    assert!((r.y_m - g.y_m).abs() < 2e-4, "{} {}", r.y_m, g.y_m);
    // 0.001° and the f32 the crate parses into
    assert!((r.heading_rad - g.heading_rad).abs() < 2e-5);
    // 0.001 kn = 0.51 mm/s
    assert!((r.speed_mps - g.speed_mps).abs() < 3e-4);
    assert!(r.x_m != g.x_m, "the line quantises");
    assert_eq!(ingest.counters().accepted, 1);
}

#[test]
fn the_same_fix_reads_the_same_in_ddev_sim_and_across_the_line() {
    // ddev sim's line and the emulator → pty → ingest path share the code; reading the
    // same bytes twice gives the same bits
    let mut line = GnssLine::new(&GnssConfig::default());
    let g = fix(0.95);
    let a = line.carry(Some(&g), 100, 1_000_000_000).unwrap();
    let mut ingest = GnssIngest::new(&GnssConfig::default());
    let b = fixes(&read(&mut ingest, &epoch_bytes(0.95, Some(&g))));
    assert_eq!(vec![a], b);
    assert_eq!(line.carry(None, 101, 1_010_000_000), None);
}

#[test]
fn a_bad_checksum_is_counted_and_its_epoch_gives_no_fix() {
    let g = fix(5.0);
    let mut bytes = epoch_bytes(5.0, Some(&g));
    // one digit of the latitude changed, the checksum left
    let at = bytes.windows(5).position(|w| w == b"4808.").unwrap();
    bytes[at + 5] = if bytes[at + 5] == b'9' { b'8' } else { b'9' };
    let mut ingest = GnssIngest::new(&GnssConfig::default());
    assert!(fixes(&read(&mut ingest, &bytes)).is_empty());
    assert_eq!(ingest.counters().checksum_errors, 1);
    // the next epoch's GGA finds the first one without its GGA
    let next = fix(5.1);
    assert_eq!(
        fixes(&read(&mut ingest, &epoch_bytes(5.1, Some(&next)))).len(),
        1
    );
    assert_eq!(ingest.counters().incomplete, 1);
    assert_eq!(ingest.counters().accepted, 1);
}

#[test]
fn a_receiver_without_a_solution_is_counted_as_no_fix_and_gives_none() {
    let mut ingest = GnssIngest::new(&GnssConfig::default());
    assert!(fixes(&read(&mut ingest, &epoch_bytes(2.0, None))).is_empty());
    // a NaN reading cannot be written: the receiver says it has no solution
    let mut nan = fix(2.1);
    nan.x_m = f64::NAN;
    assert!(fixes(&read(&mut ingest, &epoch_bytes(2.1, Some(&nan)))).is_empty());
    assert_eq!(
        *ingest.counters(),
        GnssCounters {
            no_fix: 2,
            ..GnssCounters::default()
        }
    );
}

#[test]
fn a_stale_fix_is_counted_and_dropped() {
    let cfg = GnssConfig::default(); // max_age_s 0.2
    let mut ingest = GnssIngest::new(&cfg);
    let mut b = Burst::default();
    // the lockstep marker says it is t = 1.0 s; a fix of 0.7 s arrives after it
    b.tick(100, 1_000_000_000).unwrap();
    let ev = read(&mut ingest, b.as_bytes());
    assert_eq!(
        ev,
        vec![Event::Tick {
            seq: 100,
            sim_time_ns: 1_000_000_000
        }]
    );
    assert!(fixes(&read(&mut ingest, &epoch_bytes(0.7, Some(&fix(0.7))))).is_empty());
    assert_eq!(ingest.counters().stale, 1);
    // 0.85 s is within the age: taken; the same epoch again is not newer: stale
    let again = epoch_bytes(0.85, Some(&fix(0.85)));
    assert_eq!(fixes(&read(&mut ingest, &again)).len(), 1);
    assert!(fixes(&read(&mut ingest, &again)).is_empty());
    assert_eq!(ingest.counters().stale, 2);
    assert_eq!(ingest.counters().accepted, 1);
}

/// Realtime: the age is counted from the wall clock (UTC now), not from the line: a fix
/// older than `max_age_s` is stale, one dated more than `max_age_s` after the clock (the
/// computer's clock not synchronised) is counted apart, and one in between is taken with
/// its receiver's time to the millisecond.
#[test]
fn in_real_time_a_fix_is_aged_by_the_wall_clock() {
    let mut ingest = GnssIngest::new(&GnssConfig::default()); // max_age_s 0.2
    let day = 29_000_000.0; // in December 2026
    for (fix_at, clock, taken) in [
        (day + 0.100, day + 0.350, false), // 250 ms old: stale
        (day + 0.700, day + 0.400, false), // 300 ms ahead of the clock
        (day + 0.505, day + 0.512, true),  // 7 ms old
    ] {
        ingest.set_wall_clock(clock);
        let got = fixes(&read(&mut ingest, &epoch_bytes(fix_at, Some(&fix(fix_at)))));
        assert_eq!(
            got.len(),
            usize::from(taken),
            "fix at {fix_at}, clock {clock}"
        );
        if taken {
            assert!(
                (got[0].measured_s - fix_at).abs() < 1e-6,
                "{}",
                got[0].measured_s
            );
        }
    }
    let c = ingest.counters();
    assert_eq!((c.stale, c.ahead_of_clock, c.accepted), (1, 1, 1));
}

#[test]
fn garbage_and_overlong_lines_are_counted_and_the_line_recovers() {
    let mut ingest = GnssIngest::new(&GnssConfig::default());
    let mut bytes = b"noise\r\n$GNXXX,1*00\r\n".to_vec();
    bytes.extend(std::iter::repeat_n(b'A', 1000));
    bytes.extend(b"\r\n");
    // a sentence split across two reads
    let good = epoch_bytes(3.0, Some(&fix(3.0)));
    let (a, b) = good.split_at(40);
    assert!(fixes(&read(&mut ingest, &bytes)).is_empty());
    assert!(fixes(&read(&mut ingest, a)).is_empty());
    assert_eq!(fixes(&read(&mut ingest, b)).len(), 1);
    let c = ingest.counters();
    assert_eq!((c.unparsed, c.checksum_errors, c.too_long), (1, 1, 1));
}

#[test]
fn a_published_receivers_sentence_passes_the_checksum() {
    // the GGA example of the nmea crate's and gpsd's documentation (a real receiver's line)
    let mut ingest = GnssIngest::new(&GnssConfig::default());
    read(
        &mut ingest,
        b"$GPGGA,092750.000,5321.6802,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,*76\r\n",
    );
    assert_eq!(ingest.counters().checksum_errors, 0);
    assert_eq!(ingest.counters().unparsed, 0);
}

#[test]
fn the_local_frame_matches_the_ellipsoids_degree_lengths() {
    // lengths of one degree at 45° from the series of the WGS-84 ellipsoid (an independent
    // formula): latitude 111132.92 − 559.82 cos 2φ + 1.175 cos 4φ; longitude
    // 111412.84 cos φ − 93.5 cos 3φ + 0.118 cos 5φ
    let phi = 45f64.to_radians();
    let lat_m = 111_132.92 - 559.82 * (2.0 * phi).cos() + 1.175 * (4.0 * phi).cos();
    let lon_m = 111_412.84 * phi.cos() - 93.5 * (3.0 * phi).cos() + 0.118 * (5.0 * phi).cos();
    let f = LocalFrame {
        origin_lat_deg: 45.0,
        origin_lon_deg: 7.0,
    };
    let (x, y) = f.to_local(45.001, 7.001);
    assert!((y - lat_m / 1000.0).abs() < 1e-3, "{y} {}", lat_m / 1000.0);
    assert!((x - lon_m / 1000.0).abs() < 1e-3, "{x} {}", lon_m / 1000.0);
    let (lat, lon) = f.to_geodetic(x, y);
    assert!((lat - 45.001).abs() < 1e-12 && (lon - 7.001).abs() < 1e-12);
    let bad = |c: GnssConfig| c.validate().map_err(|e| e.field);
    let ok = GnssConfig::default();
    assert_eq!(bad(ok.clone()), Ok(()));
    let huge = GnssConfig {
        max_age_s: 1e300,
        ..ok.clone()
    };
    assert_eq!(bad(huge), Err("gnss.max_age_s".to_string()));
    assert_eq!(
        bad(GnssConfig {
            baud: 1,
            ..ok.clone()
        }),
        Err("gnss.baud".to_string())
    );
    let empty = GnssConfig {
        device: String::new(),
        ..ok.clone()
    };
    assert_eq!(bad(empty), Err("gnss.device".to_string()));
    let nan = GnssConfig {
        origin_lat_deg: f64::NAN,
        ..ok
    };
    assert_eq!(bad(nan), Err("gnss.origin_lat_deg".to_string()));
}

#[test]
fn headings_turn_from_east_counter_clockwise_to_north_clockwise() {
    assert_eq!(true_heading_deg(0.0), 90.0);
    assert!((true_heading_deg(std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
    assert!((true_heading_deg(-std::f64::consts::FRAC_PI_2) - 180.0).abs() < 1e-12);
    assert!((true_heading_deg(std::f64::consts::PI) - 270.0).abs() < 1e-12);
    for psi in [-3.0, -1.0, 0.0, 0.5, 3.1] {
        assert!(
            (psi_rad(true_heading_deg(psi)) - psi).abs() < 1e-12,
            "{psi}"
        );
    }
}
