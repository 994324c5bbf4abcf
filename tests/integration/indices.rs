//! Indices against independent references: analytic steady state of the
//! frequency response, Parseval (TRRI vs TRRI_td), linearity, flat and ramp
//! profiles, HRI ≤ MRI, ISO 8608 class of synthetic profiles.

use std::f64::consts::PI;

use trri::engine::{Segment, Variant, NO_SLOT};
use trri::indices::intervals::fixed;
use trri::indices::{analyze_run, Settings};
use trri::model::FleetEntry;
use trri::model::{response, Discrete, Vehicle, G};
use trri::profile::RunProfile;

use crate::common::{integrate_series, rel_diff, Rng};

/// Random-walk profile with the ISO 8608 spectrum Gd(n0)·(n/n0)⁻².
pub fn iso_profile(n: usize, dx: f64, gd_n0: f64, seed: u64) -> Vec<f64> {
    let gs = (2.0 * PI * 0.1f64).powi(2) * gd_n0;
    let sigma = (gs / (2.0 * dx)).sqrt() * dx;
    let mut rng = Rng::new(seed);
    let mut y = 0.0;
    (0..n)
        .map(|_| {
            y += sigma * rng.normal();
            y
        })
        .collect()
}

#[test]
fn sinusoid_steady_state_matches_frequency_response() {
    let cases = [("golden_car", 80.0), ("quarter_truck", 80.0), ("trri_truck", 40.0), ("trri_truck", 60.0), ("trri_truck", 80.0)];
    let amp = 0.005;
    let mut worst: f64 = 0.0;
    for (name, kmh) in cases {
        let vehicle = Vehicle::preset(name).unwrap();
        let v = kmh / 3.6;
        for lambda in [1.0f64, 2.0, 5.0, 10.0, 20.0, 50.0] {
            // Fine enough that the kinks of the piecewise-linear input excite
            // the wheel-hop mode by < 0.1 % of the low-frequency tyre load.
            let per = (lambda / 0.025).max(64.0) as usize;
            let dx = lambda / per as f64;
            let lead = (300.0 / lambda).ceil() as usize * per;
            let cycles = (200.0 / lambda).ceil().max(4.0) as usize;
            let n = lead + cycles * per;
            let y: Vec<f64> = (0..=n).map(|i| amp * (2.0 * PI * i as f64 * dx / lambda).sin()).collect();
            let slopes: Vec<f32> = y.windows(2).map(|w| ((w[1] - w[0]) / dx) as f32).collect();
            let segs = [Segment { len: lead as u32, slot: NO_SLOT }, Segment { len: (cycles * per) as u32, slot: 0 }];
            let d = Discrete::new(&vehicle, v, dx);
            let sums = &integrate_series(&slopes, &[Variant::new(&vehicle, &d, [0.0; 4])], &segs, 1, 8192)[0][0];

            // The piecewise-linear input's fundamental is the sinusoid's times sinc²(π·dx/λ).
            let x = PI * dx / lambda;
            let a_eff = amp * (x.sin() / x).powi(2);
            let h = response::at(&vehicle, v / lambda);
            let want_ars = 1000.0 * (2.0 / PI) * a_eff * h.stroke_rate.abs() / v;
            let want_rms = a_eff * h.accel.abs() / 2f64.sqrt();
            let want_dlc = a_eff * h.tyre_load.abs() / 2f64.sqrt() / ((1.0 + vehicle.mu) * G);
            let got_ars = 1000.0 * sums.mean_r();
            let got_dlc = sums.load_std() / ((1.0 + vehicle.mu) * G);
            let want_stroke = a_eff * h.stroke_rate.abs() / 2f64.sqrt();
            let got_stroke = v * sums.rms_r();
            let checks = [
                ("ARS", got_ars, want_ars),
                ("accel RMS", sums.accel_rms(), want_rms),
                ("DLC", got_dlc, want_dlc),
                ("stroke rate RMS", got_stroke, want_stroke),
            ];
            for (what, got, want) in checks {
                let e = rel_diff(got, want, 0.0);
                worst = worst.max(e);
                assert!(e < 5e-3, "{name} {kmh} km/h λ={lambda} m: {what} {got:.6e} vs analytic {want:.6e} (rel {e:.2e})");
            }
        }
    }
    eprintln!("sinusoid steady state: worst relative deviation {worst:.2e}");
}

fn run_profile(dx: f64, left: Vec<f64>, right: Option<Vec<f64>>) -> RunProfile {
    RunProfile { dx, start_station_m: 0.0, left: Some(left), right }
}

#[test]
fn trri_spectral_agrees_with_time_domain_by_parseval() {
    let dx = 0.025;
    let mut worst: f64 = 0.0;
    let mut sum_bias = 0.0;
    let mut count = 0;
    for (c, (class, gd)) in [("A", 16e-6), ("B", 64e-6), ("C", 256e-6), ("D", 1024e-6), ("E", 4096e-6)].into_iter().enumerate() {
        for seed in (1..=3).map(|s| s + 10 * c as u64) {
            let n = (1500.0 / dx) as usize;
            let l = iso_profile(n, dx, gd, seed);
            let r = iso_profile(n, dx, gd, seed + 100);
            let p = run_profile(dx, l, Some(r));
            // 300 m intervals: 1968 samples at 6 in.
            let iv = fixed(0.0, p.end_station_m(), 300.0, 1 << 20).unwrap();
            let res = analyze_run(&p, &iv, &[], &Settings::default());
            for (k, i) in res.intervals.iter().enumerate() {
                let (s, t) = (i.trri.unwrap(), i.trri_td.unwrap());
                let e = (s - t) / t;
                worst = worst.max(e.abs());
                sum_bias += e;
                count += 1;
                assert!(e.abs() < 0.05, "class {class} seed {seed} interval {k}: TRRI {s:.4e} vs TRRI_td {t:.4e} ({:+.2}%)", 100.0 * e);
            }
        }
    }
    eprintln!(
        "Parseval: TRRI vs TRRI_td worst {:.2}%, mean bias {:+.2}% over {count} intervals",
        100.0 * worst,
        100.0 * sum_bias / count as f64
    );
}

#[test]
fn indices_scale_linearly_with_the_profile() {
    let dx = 0.05;
    let l = iso_profile(20_000, dx, 256e-6, 5);
    let r = iso_profile(20_000, dx, 256e-6, 6);
    let fleet = [FleetEntry { vehicle: Vehicle::trri_truck(), speed_kmh: 80.0 }];
    let iv = fixed(0.0, 999.0, 160.9344, 1 << 20).unwrap();
    let base = analyze_run(&run_profile(dx, l.clone(), Some(r.clone())), &iv, &fleet, &Settings::default());
    let twice = |v: &Vec<f64>| v.iter().map(|y| 2.0 * y).collect::<Vec<f64>>();
    let doubled = analyze_run(&run_profile(dx, twice(&l), Some(twice(&r))), &iv, &fleet, &Settings::default());
    for (a, b) in base.intervals.iter().zip(&doubled.intervals) {
        for (what, x, y) in [
            ("IRI left", a.iri_left, b.iri_left),
            ("HRI", a.hri, b.hri),
            ("TRRI", a.trri, b.trri),
            ("TRRI_td", a.trri_td, b.trri_td),
            ("RMSVA 4 ft", a.rmsva[1][0], b.rmsva[1][0]),
            ("MAVA 6 in", a.mava[0][1], b.mava[0][1]),
        ] {
            let (x, y) = (x.unwrap(), y.unwrap());
            assert!(rel_diff(2.0 * x, y, 0.0) < 1e-5, "{what}: {x} ×2 vs {y}");
        }
        assert!(rel_diff(4.0 * a.iso_gd_n0.unwrap(), b.iso_gd_n0.unwrap(), 0.0) < 1e-9);
    }
    for (a, b) in base.responses.iter().zip(&doubled.responses) {
        assert!(rel_diff(2.0 * a.accel_rms.unwrap(), b.accel_rms.unwrap(), 0.0) < 1e-5);
        assert!(rel_diff(2.0 * a.dlc.unwrap(), b.dlc.unwrap(), 0.0) < 1e-5);
    }
}

#[test]
fn flat_and_constant_grade_profiles_give_zero_roughness() {
    let dx = 0.1;
    for grade in [0.0, 0.03] {
        let y: Vec<f64> = (0..5000).map(|i| 120.0 + grade * i as f64 * dx).collect();
        let iv = fixed(0.0, 499.9, 100.0, 1 << 20).unwrap();
        let fleet = [FleetEntry { vehicle: Vehicle::preset("quarter_truck").unwrap(), speed_kmh: 60.0 }];
        let res = analyze_run(&run_profile(dx, y.clone(), Some(y)), &iv, &fleet, &Settings::default());
        for i in &res.intervals {
            assert_eq!(i.status.to_string(), "ok");
            for (what, v) in [
                ("IRI", i.iri_left),
                ("HRI", i.hri),
                ("TRRI", i.trri),
                ("TRRI_td", i.trri_td),
                ("RMSVA", i.rmsva[0][0]),
                ("Gd(n0)", i.iso_gd_n0),
            ] {
                assert!(v.unwrap().abs() < 1e-6, "grade {grade}: {what} = {v:?}");
            }
        }
        for r in &res.responses {
            assert!(r.accel_rms.unwrap() < 1e-5 && r.dlc.unwrap() < 1e-6, "grade {grade}: {r:?}");
            assert!((r.road_stress_factor.unwrap() - 1.0).abs() < 1e-6);
        }
    }
}

#[test]
fn hri_never_exceeds_mri() {
    let dx = 0.1;
    for seed in 0..6 {
        let common = iso_profile(8000, dx, 512e-6, seed);
        let own = iso_profile(8000, dx, 256e-6, seed + 50);
        let right: Vec<f64> = common.iter().zip(&own).map(|(c, o)| c + o).collect();
        let res =
            analyze_run(&run_profile(dx, common, Some(right)), &fixed(0.0, 799.9, 100.0, 1 << 20).unwrap(), &[], &Settings::default());
        for i in &res.intervals {
            assert!(i.hri.unwrap() <= i.mri.unwrap() * (1.0 + 1e-6), "seed {seed}: HRI {:?} > MRI {:?}", i.hri, i.mri);
        }
    }
}

#[test]
fn iso8608_recovers_the_class_of_synthetic_profiles() {
    let dx = 0.05;
    for (class, gd) in [("A", 16e-6), ("B", 64e-6), ("C", 256e-6), ("D", 1024e-6), ("E", 4096e-6)] {
        let p = iso_profile(40_000, dx, gd, 9);
        let res = analyze_run(&run_profile(dx, p, None), &fixed(0.0, 1999.9, 200.0, 1 << 20).unwrap(), &[], &Settings::default());
        let est: Vec<f64> = res.intervals.iter().map(|i| i.iso_gd_n0.unwrap()).collect();
        let geo = (est.iter().map(|g| g.ln()).sum::<f64>() / est.len() as f64).exp();
        assert!((geo / gd - 1.0).abs() < 0.25, "class {class}: estimated Gd(n0) {geo:.3e} vs true {gd:.3e}");
        for i in &res.intervals {
            assert_eq!(i.iso_class, Some(class), "Gd(n0) = {:?}", i.iso_gd_n0);
        }
    }
}

#[test]
fn road_stress_factor_matches_gaussian_identity() {
    // For Gaussian loads, E[(1 + f/W)⁴] = 1 + 6·DLC² + 3·DLC⁴.
    let dx = 0.1;
    let p = iso_profile(50_000, dx, 4096e-6, 21);
    let fleet = [FleetEntry { vehicle: Vehicle::preset("quarter_truck").unwrap(), speed_kmh: 80.0 }];
    let res = analyze_run(&run_profile(dx, p, None), &fixed(0.0, 4999.0, 5000.0, 1 << 20).unwrap(), &fleet, &Settings::default());
    let r = &res.responses[0];
    let dlc = r.dlc.unwrap();
    let want = 1.0 + 6.0 * dlc * dlc + 3.0 * dlc.powi(4);
    assert!(dlc > 0.05, "test needs a rough road, DLC = {dlc}");
    assert!(rel_diff(r.road_stress_factor.unwrap(), want, 0.0) < 0.01, "RSF {:?} vs Gaussian {want}", r.road_stress_factor);
}

#[test]
fn tyre_enveloping_attenuates_a_sinusoid_like_a_250_mm_moving_average() {
    // The slope over the 250 mm base is the slope of the moving-averaged
    // profile: a sinusoid's amplitude scales by sin(πB/λ)/(πB/λ).
    let car = Vehicle::golden_car();
    let v = 80.0 / 3.6;
    let (amp, dx, base) = (0.002, 0.025, 0.25);
    for lambda in [0.5f64, 1.0, 2.0, 4.0] {
        let per = (lambda / dx).round() as usize;
        let lead = (300.0 / lambda).ceil() as usize * per;
        let n = lead + 40 * per;
        let y: Vec<f64> = (0..=n + 10).map(|i| amp * (2.0 * PI * i as f64 * dx / lambda).sin()).collect();
        let (slopes, ibase) = trri::profile::enveloped_slopes(&y, dx, base);
        assert_eq!(ibase, 10);
        let series: Vec<f32> = slopes[..n].iter().map(|&s| s as f32).collect();
        let segs = [Segment { len: lead as u32, slot: NO_SLOT }, Segment { len: (40 * per) as u32, slot: 0 }];
        let d = Discrete::new(&car, v, dx);
        let sums = &integrate_series(&series, &[Variant::new(&car, &d, [0.0; 4])], &segs, 1, 8192)[0][0];
        let sinc = |x: f64| x.sin() / x;
        let a_eff = amp * sinc(PI * dx / lambda).powi(2) * sinc(PI * base / lambda);
        let want = 1000.0 * (2.0 / PI) * a_eff * response::at(&car, v / lambda).stroke_rate.abs() / v;
        let got = 1000.0 * sums.mean_r();
        assert!(rel_diff(got, want, 0.0) < 5e-3, "λ = {lambda} m: ARS {got:.5e} vs moving-average analytic {want:.5e}");
    }
}
