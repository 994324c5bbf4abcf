//! Real measured profiles (datasets/real, see PROVENANCE.md there).

use std::path::Path;

use trri::engine::reference;
use trri::engine::{Segment, NO_SLOT};
use trri::indices::intervals::fixed;
use trri::indices::{analyze_run, Interval, Settings};
use trri::io::profiles::{erd::read_erd, text::read_text};
use trri::io::{Stations, UnitFlags};
use trri::model::{Discrete, Vehicle};
use trri::profile::{enveloped_slopes, lead_in_slope, LengthUnit};

use crate::common::{fixed_bounds as independent_bounds, independent_iri, rel_diff, repo_path};

/// IRI of each interval by the engine's f64 scalar reference (steps at their
/// span's midpoint x0 + (k + ibase/2)·dx, interval by station).
fn reference_iri(y: &[f64], dx: f64, x0: f64, intervals: &[Interval]) -> Vec<f64> {
    let car = Vehicle::golden_car();
    let v = 80.0 / 3.6;
    let (slopes, ibase) = enveloped_slopes(y, dx, 0.25);
    let s0 = lead_in_slope(y, dx, 0.5 * v).unwrap().slope;
    let mut segs: Vec<Segment> = Vec::new();
    for k in 0..slopes.len() {
        let x = x0 + (k as f64 + ibase as f64 / 2.0) * dx;
        let last = intervals.len() - 1;
        let slot = intervals
            .iter()
            .position(|i| x >= i.from_m && (x < i.to_m || (x <= i.to_m + 1e-9 && std::ptr::eq(i, &intervals[last]))))
            .map_or(NO_SLOT, |p| p as u32);
        match segs.last_mut() {
            Some(s) if s.slot == slot => s.len += 1,
            _ => segs.push(Segment { len: 1, slot }),
        }
    }
    let (sums, _) = reference::simulate(&car, &Discrete::new(&car, v, dx), &slopes, [s0, 0.0, s0, 0.0], &segs);
    let mut out = vec![f64::NAN; intervals.len()];
    for (slot, s) in sums {
        out[slot as usize] = 1000.0 * s.mean_r();
    }
    out
}

#[test]
fn profile_1_iri_in_20_m_intervals_matches_f64_reference() {
    let units = UnitFlags { elev: Some(LengthUnit::M), station: Some(LengthUnit::M) };
    let run = read_text(&repo_path("datasets/real/profile_1.txt"), units).unwrap();
    let Stations::Uniform { start_m, dx_m } = run.stations else { panic!("profile_1 is uniformly spaced") };
    assert!((dx_m - 0.25).abs() < 1e-9 && start_m == 478.0);
    let y = run.left.clone().unwrap();
    let p = run.to_profile(None).unwrap();
    let iv = fixed(p.start_station_m, p.end_station_m(), 20.0, 1 << 20).unwrap();
    assert_eq!(iv.len(), 27, "544 m in 20 m intervals: 27, the 4 m tail in the last");
    assert_eq!((iv[26].from_m, iv[26].to_m), (998.0, p.end_station_m()));
    let got = analyze_run(&p, &iv, &[], &Settings::default());
    let want = reference_iri(&y, dx_m, start_m, &iv);
    let mut worst: f64 = 0.0;
    for (k, (g, w)) in got.intervals.iter().zip(&want).enumerate() {
        let g = g.iri_left.unwrap();
        let e = rel_diff(g, *w, 0.0);
        worst = worst.max(e);
        assert!(e < 1e-4, "interval {k}: engine {g} vs reference {w} m/km (rel {e:.1e})");
    }
    eprintln!(
        "profile_1: {} intervals, IRI {:.3}–{:.3} m/km, worst rel. deviation from f64 reference {worst:.1e}",
        iv.len(),
        want.iter().cloned().fold(f64::INFINITY, f64::min),
        want.iter().cloned().fold(0.0, f64::max)
    );
}

/// The agencies' check: per-interval IRI on a real profile against the
/// standard algorithm written independently in the test (its own
/// discretisation; the precise-IRI conventions), 20 m and 100 m from the
/// first sample.
#[test]
fn profile_1_iri_per_interval_matches_an_independent_implementation() {
    let units = UnitFlags { elev: Some(LengthUnit::M), station: Some(LengthUnit::M) };
    let run = read_text(&repo_path("datasets/real/profile_1.txt"), units).unwrap();
    let y = run.left.clone().unwrap();
    let p = run.to_profile(None).unwrap();
    for length in [20.0, 100.0] {
        let bounds = independent_bounds(p.start_station_m, p.end_station_m(), length);
        let want = independent_iri(&y, p.dx, p.start_station_m, &bounds);
        let iv = fixed(p.start_station_m, p.end_station_m(), length, 1 << 20).unwrap();
        assert_eq!(iv.iter().map(|i| (i.from_m, i.to_m)).collect::<Vec<_>>(), bounds, "interval layout");
        let got = analyze_run(&p, &iv, &[], &Settings::default());
        let mut worst: f64 = 0.0;
        for (k, (g, w)) in got.intervals.iter().zip(&want).enumerate() {
            let g = g.iri_left.unwrap();
            let e = rel_diff(g, *w, 0.0);
            worst = worst.max(e);
            assert!(e < 1e-3, "{length} m interval {k}: engine {g} vs independent {w} m/km (rel {e:.1e})");
        }
        eprintln!("profile_1, {length} m intervals ({}): worst rel. deviation from the independent IRI {worst:.1e}", iv.len());
    }
}

/// Whole profiles shorter than the 11.1 m lead-in: a triangular 20 mm bump
/// between 1 m and 5 m on a flat road at 0.25 m. IRI is computed (the lead-in
/// slope is taken over what there is), flagged, and equals the standard
/// algorithm over the whole profile.
#[test]
fn profiles_of_5_and_11_m_get_the_standard_whole_profile_iri() {
    for length in [5.0, 11.0] {
        let dx = 0.25;
        let n = (length / dx) as usize + 1;
        let y: Vec<f64> = (0..n)
            .map(|i| {
                let x = i as f64 * dx;
                0.020 * (1.0 - ((x - 3.0) / 2.0).abs()).max(0.0)
            })
            .collect();
        let want = independent_iri(&y, dx, 0.0, &[(0.0, length)])[0];
        let p = trri::profile::RunProfile { dx, start_station_m: 0.0, left: Some(y), right: None };
        let iv = fixed(0.0, p.end_station_m(), trri::indices::DEFAULT_INTERVAL_M, 1 << 20).unwrap();
        assert_eq!(iv.len(), 1, "a run shorter than half an interval is one row");
        let r = &analyze_run(&p, &iv, &[], &Settings::default()).intervals[0];
        let got = r.iri_left.unwrap_or_else(|| panic!("{length} m: IRI must be computed ({})", r.status));
        assert!(r.flags.contains("lead_in_short"), "{length} m: flags {}", r.flags);
        let e = rel_diff(got, want, 0.0);
        eprintln!("{length} m bump profile: IRI {got:.4} m/km, standard algorithm {want:.4} m/km (rel {e:.1e})");
        assert!(e < 1e-5, "{length} m: {got} vs {want}");
    }
}

#[test]
fn profile_2_irregular_resampling_reproduces_profile_1() {
    // profile_2 is the same road irregularly resampled by the same authors.
    let units = UnitFlags { elev: Some(LengthUnit::M), station: Some(LengthUnit::M) };
    let p1 = read_text(&repo_path("datasets/real/profile_1.txt"), units).unwrap().to_profile(None).unwrap();
    let raw2 = read_text(&repo_path("datasets/real/profile_2.txt"), units).unwrap();
    assert!(matches!(raw2.stations, Stations::Irregular(_)));
    let p2 = raw2.to_profile(Some(0.25)).unwrap();
    let iv = [Interval { from_m: 480.0, to_m: 1020.0, segment_id: None }];
    let a = analyze_run(&p1, &iv, &[], &Settings::default()).intervals[0].iri_left.unwrap();
    let b = analyze_run(&p2, &iv, &[], &Settings::default()).intervals[0].iri_left.unwrap();
    eprintln!("profile_1 IRI {a:.4} m/km, profile_2 (irregular, resampled to 0.25 m) {b:.4} m/km");
    // Linear interpolation onto the irregular stations and back smooths the
    // profile twice: IRI drops (6.5 % here), it must not grow or collapse.
    assert!(b < a && rel_diff(a, b, 0.0) < 0.10, "{a} vs {b}");
}

#[test]
fn basic_erd_iri_matches_the_profilers_header_within_1_in_per_mi() {
    let run = read_erd(&repo_path("datasets/real/basic.erd"), UnitFlags::default()).unwrap();
    let header = |k: &str| run.metadata.iter().find(|(key, _)| key == k).map(|(_, v)| v.parse::<f64>().unwrap()).unwrap();
    let (want_l, want_r) = (header("irilwp"), header("irirwp"));
    assert_eq!((want_l, want_r), (183.0, 163.0));
    let p = run.to_profile(None).unwrap();
    assert_eq!(p.len(), 25_544);
    let iv = [Interval { from_m: p.start_station_m, to_m: p.end_station_m(), segment_id: None }];
    let r = &analyze_run(&p, &iv, &[], &Settings::default()).intervals[0];
    let in_per_mi = 63.36;
    let (l, rr) = (r.iri_left.unwrap() * in_per_mi, r.iri_right.unwrap() * in_per_mi);
    eprintln!("basic.erd: IRI left {l:.2} in/mi (header 183), right {rr:.2} in/mi (header 163)");
    assert!((l - want_l).abs() <= 1.0, "left IRI {l:.2} in/mi vs header {want_l}");
    assert!((rr - want_r).abs() <= 1.0, "right IRI {rr:.2} in/mi vs header {want_r}");
}

#[test]
fn erd_without_units_or_with_garbage_is_a_clear_error() {
    let dir = crate::common::scratch().join(format!("trri-erd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("nounit.erd");
    std::fs::write(&f, "ERDFILEV2.00\n 1, 3, -1, 1, 5, 0.25, -1,\nSHORTNAMLElev.\nEND\n0.1\n0.2\n0.3\n").unwrap();
    let e = read_erd(&f, UnitFlags::default()).unwrap_err().to_string();
    assert!(e.contains("nounit.erd") && e.contains("--elev-unit"), "{e}");
    // Regression: a huge sample count in the header overflowed.
    let h = dir.join("huge.erd");
    std::fs::write(&h, "ERDFILEV2.00\n 2, 1e30, -1, 1, 5, 0.25, -1,\nEND\n0.1 0.2\n").unwrap();
    let e = read_erd(&h, UnitFlags::default()).unwrap_err().to_string();
    assert!(e.contains("huge.erd") && e.contains("samples per channel"), "{e}");
    let g = dir.join("garbage.erd");
    std::fs::write(&g, "hello\n").unwrap();
    let e = read_erd(&g, UnitFlags::default()).unwrap_err().to_string();
    assert!(e.contains("not an ERD file"), "{e}");
    let _ = Path::new(&dir);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_hole_in_irregular_stations_is_a_dropout_not_a_bridge() {
    // Regression: resampling bridged a 50 m hole and reported it as measured.
    let dx = 0.25;
    let mut x: Vec<f64> = (0..800).map(|i| i as f64 * dx).collect();
    x.extend((1000..2000).map(|i| i as f64 * dx)); // nothing between 199.75 m and 250 m
    let y: Vec<f64> = x.iter().map(|x| 0.001 * (x * 0.7).sin()).collect();
    let run = trri::io::RawRun { run_id: "hole".into(), stations: Stations::Irregular(x), left: Some(y), right: None, metadata: vec![] };
    let p = run.into_profile(Some(dx), 1.0, &trri::profile::Limits::default()).unwrap();
    let iv = fixed(0.0, p.end_station_m(), 100.0, 1 << 20).unwrap();
    let r = analyze_run(&p, &iv, &[], &Settings::default());
    let status: Vec<String> = r.intervals.iter().map(|i| i.status.to_string()).collect();
    assert_eq!(status[0], "ok");
    assert_eq!(status[2], "insufficient_data", "200–300 m holds the hole: {status:?}");
    assert!((r.intervals[2].valid_fraction - 0.5).abs() < 0.01, "{}", r.intervals[2].valid_fraction);
    assert_eq!(status[3], "ok", "the profile after the hole is a new sub-run: {status:?}");
}

#[test]
fn binary_erd_is_refused_not_guessed() {
    let dir = crate::common::scratch().join(format!("trri-erd-bin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("bin.erd");
    std::fs::write(&f, "ERDFILEV2.00\n 2, 3, -1, 1, 4, 0.25, -1,\nSHORTNAMLElev.  RElev.  \nUNITSNAMm       m       \nEND\n").unwrap();
    let e = read_erd(&f, UnitFlags::default()).unwrap_err().to_string();
    assert!(e.contains("bin.erd") && e.contains("binary ERD") && e.contains("not supported"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}
