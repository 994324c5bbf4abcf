//! The spectral fleet method against the exact time method (SPEC §6) on
//! stationary synthetic profiles: ISO 8608 classes A–E (random walks of
//! this test's own generator, `indices::iso_profile`), four vehicles at
//! three speeds. Where the two differ, and why, is in the README
//! ("Spectral method"); the second test pins the short-interval case.

use trri::indices::intervals::fixed;
use trri::indices::{analyze_run, FleetMethod, RunResult, Settings};
use trri::model::{FleetEntry, Vehicle};
use trri::profile::RunProfile;

use crate::indices::iso_profile;

/// Geometric-mean Gd(n0) of classes A–E [m³] (ISO 8608).
const CLASSES: [(&str, f64); 5] = [("A", 16e-6), ("B", 64e-6), ("C", 256e-6), ("D", 1024e-6), ("E", 4096e-6)];

/// Well-damped vehicles (damping ratio of both modes ≥ 0.1): cars, the
/// Wambold quarter truck and the TRRI truck. `todd_truck` (ζ ≈ 0.03) is the
/// README's example of where the methods part.
fn fleet() -> Vec<FleetEntry> {
    ["golden_car", "bpr_car", "quarter_truck", "trri_truck"]
        .iter()
        .flat_map(|p| [40.0, 80.0, 110.0].map(|s| FleetEntry { vehicle: Vehicle::preset(p).unwrap(), speed_kmh: s }))
        .collect()
}

fn both(profile: &RunProfile, interval_m: f64, fleet: &[FleetEntry]) -> (RunResult, RunResult) {
    let iv = fixed(0.0, profile.end_station_m(), interval_m, 1 << 20).unwrap();
    let time = analyze_run(profile, &iv, fleet, &Settings::default());
    let spectral = analyze_run(profile, &iv, fleet, &Settings { method: FleetMethod::Spectral, ..Settings::default() });
    (time, spectral)
}

/// Relative difference of each RMS metric of a spectral row from the time row's.
fn rms_diffs(t: &trri::indices::ResponseRow, s: &trri::indices::ResponseRow) -> [(&'static str, f64); 6] {
    let d = |a: Option<f64>, b: Option<f64>| (b.unwrap() / a.unwrap() - 1.0).abs();
    [
        ("accel_rms", d(t.accel_rms, s.accel_rms)),
        ("dlc", d(t.dlc, s.dlc)),
        ("dyn_load_rms_kn", d(t.dyn_load_rms_kn, s.dyn_load_rms_kn)),
        ("stroke_rate_rms", d(t.stroke_rate_rms_m_s, s.stroke_rate_rms_m_s)),
        ("ars (Gaussian)", d(t.ars_m_per_km, s.ars_m_per_km)),
        ("arv (Gaussian)", d(t.arv_m_s, s.arv_m_s)),
    ]
}

#[test]
fn spectral_rms_metrics_are_within_5_percent_of_the_time_method_on_classes_a_to_e() {
    let fleet = fleet();
    let dx = 0.25;
    let n = (6000.0 / dx) as usize + 1;
    let mut worst: Vec<(f64, String)> = vec![(0.0, String::new()); fleet.len()];
    for (k, (class, gd)) in CLASSES.iter().enumerate() {
        let profile = RunProfile {
            dx,
            start_station_m: 0.0,
            left: Some(iso_profile(n, dx, *gd, 100 + k as u64)),
            right: Some(iso_profile(n, dx, *gd, 200 + k as u64)),
        };
        let (time, spectral) = both(&profile, 2000.0, &fleet);
        assert_eq!(time.responses.len(), spectral.responses.len());
        assert_eq!(time.responses.len(), 3 * 3 * fleet.len(), "3 intervals × 3 paths × fleet");
        for (t, s) in time.responses.iter().zip(&spectral.responses) {
            assert_eq!((t.interval, t.fleet, t.path), (s.interval, s.fleet, s.path));
            let e = &fleet[t.fleet];
            // What a spectrum cannot give is null, and says so.
            assert_eq!(s.accel_peak, None);
            assert!(t.accel_peak.is_some());
            // Rough classes lift a tyre now and then (flagged; the row stays `ok`).
            assert!(t.status.as_str() == "ok" && ["time", "time,wheel_lift_off"].contains(&t.flags), "{:?}", (t.status, t.flags));
            assert_eq!(s.status.as_str(), "ok");
            assert_eq!(s.flags.trim_end_matches(",wheel_lift_off"), "spectral,gaussian_ars_arv_road_stress_factor,accel_peak_not_spectral");
            assert_eq!(s.flags.ends_with("wheel_lift_off"), s.dlc.is_some_and(|d| d >= 1.0));
            for (metric, d) in rms_diffs(t, s) {
                let at = format!(
                    "class {class}, {} at {} km/h, {} path, interval {}: {metric}",
                    e.vehicle.name,
                    e.speed_kmh,
                    t.path.as_str(),
                    t.interval
                );
                assert!(d < 0.05, "{at}: spectral differs from time by {:.2} %", 100.0 * d);
                if d > worst[t.fleet].0 {
                    worst[t.fleet] = (d, at);
                }
            }
            // The road stress factor through the Gaussian formula: its excess over 1 within 10 %.
            let (rt, rs) = (t.road_stress_factor.unwrap() - 1.0, s.road_stress_factor.unwrap() - 1.0);
            assert!((rs / rt - 1.0).abs() < 0.10, "class {class}, {}: road stress factor − 1: {rs} vs {rt}", e.vehicle.name);
        }
    }
    for (d, at) in worst {
        eprintln!("worst {:.2} % at {at}", 100.0 * d);
    }
}

#[test]
fn on_100_m_intervals_spectral_scatters_around_the_time_method_without_bias() {
    // A 100 m interval is a few body wavelengths: each interval's spectrum
    // scatters, and the time method's response carries the road before the
    // interval. Over many intervals the two agree on average.
    let fleet: Vec<FleetEntry> =
        ["golden_car", "quarter_truck"].iter().map(|p| FleetEntry { vehicle: Vehicle::preset(p).unwrap(), speed_kmh: 80.0 }).collect();
    let dx = 0.25;
    let n = (20_000.0 / dx) as usize + 1;
    let profile =
        RunProfile { dx, start_station_m: 0.0, left: Some(iso_profile(n, dx, 256e-6, 7)), right: Some(iso_profile(n, dx, 256e-6, 8)) };
    let (time, spectral) = both(&profile, 100.0, &fleet);
    for (e, entry) in fleet.iter().enumerate() {
        let pairs: Vec<_> = time.responses.iter().zip(&spectral.responses).filter(|(t, _)| t.fleet == e).collect();
        let ratios: Vec<f64> = pairs.iter().map(|(t, s)| s.accel_rms.unwrap() / t.accel_rms.unwrap()).collect();
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        let spread = ratios.iter().map(|r| (r - 1.0).abs()).fold(0.0, f64::max);
        eprintln!(
            "{}: {} intervals of 100 m, mean ratio {mean:.4}, largest difference {:.1} %",
            entry.vehicle.name,
            ratios.len(),
            100.0 * spread
        );
        assert!((mean - 1.0).abs() < 0.01, "{}: mean spectral/time ratio {mean}", entry.vehicle.name);
        assert!(spread > 0.005, "{}: 100 m intervals should scatter; the README says they do", entry.vehicle.name);
    }
}

/// Regression (a review of the unformed mean path): the mean path's rows
/// come from a formed mean wherever the wheel paths have dropouts, and from
/// the pair transform where they have none. Paths whose measured stretches
/// never overlap have no usable mean, and neither method writes mean rows
/// for them (the spectral one, for a moment, wrote `no_data` rows, and
/// stopped on a debug assertion); clean paths in a fleet-only spectral job
/// get the same mean rows as in a job that forms the mean (HRI asked).
#[test]
fn mean_rows_only_where_a_mean_is_formed_or_taken_from_the_pair() {
    use trri::indices::selection::IndexSet;
    use trri::indices::PathKind;
    let (dx, n) = (0.25, 4_000);
    let (l, r) = (iso_profile(n, dx, 256e-6, 3), iso_profile(n, dx, 256e-6, 4));
    let (mut l_half, mut r_half) = (l.clone(), r.clone());
    l_half[n / 2..].fill(f64::NAN);
    r_half[..n / 2].fill(f64::NAN);
    let disjoint = RunProfile { dx, start_station_m: 0.0, left: Some(l_half), right: Some(r_half) };
    let clean = RunProfile { dx, start_station_m: 0.0, left: Some(l), right: Some(r) };
    let iv = fixed(0.0, clean.end_station_m(), 100.0, 1 << 20).unwrap();
    let fleet = fleet();
    let fleet_only = IndexSet::parse("fleet").unwrap();
    for method in [FleetMethod::Time, FleetMethod::Spectral] {
        for indices in [Settings::default().indices, fleet_only] {
            let settings = Settings { method, indices, ..Settings::default() };
            let rows = analyze_run(&disjoint, &iv, &fleet, &settings).responses;
            assert!(rows.iter().any(|row| row.path == PathKind::Left), "{method:?} {indices}: the wheel paths have rows");
            assert!(rows.iter().all(|row| row.path != PathKind::Mean), "{method:?} {indices}: no mean rows without a mean");
        }
    }
    let mean_rows = |indices: IndexSet| -> Vec<[Option<f64>; 3]> {
        let settings = Settings { method: FleetMethod::Spectral, indices, ..Settings::default() };
        let rows = analyze_run(&clean, &iv, &fleet, &settings).responses;
        rows.iter().filter(|row| row.path == PathKind::Mean).map(|row| [row.ars_m_per_km, row.accel_rms, row.dlc]).collect()
    };
    let (unformed, formed) = (mean_rows(fleet_only), mean_rows(Settings::default().indices));
    assert_eq!(unformed.len(), fleet.len() * iv.len(), "a mean row per entry and interval");
    assert!(unformed.iter().all(|v| v.iter().all(Option::is_some)), "every mean row has values");
    assert_eq!(unformed, formed, "the pair transform gives the mean's spectra either way");
}
