//! Continuous IRI and areas of localized roughness (SPEC §5.2) against an
//! implementation written in the tests, and defects at known stations found
//! as one area each.

use trri::indices::intervals::fixed;
use trri::indices::localized::{ContinuousSettings, DEFAULT_THRESHOLD_M_PER_KM};
use trri::indices::{analyze_run, Settings};
use trri::io::profiles::text::read_text;
use trri::io::UnitFlags;
use trri::profile::{LengthUnit, RunProfile};

use crate::common::{independent_continuous, independent_iri_steps, rel_diff, repo_path};

fn settings(base_m: f64) -> Settings {
    Settings { continuous: Some(ContinuousSettings::new(base_m, None, DEFAULT_THRESHOLD_M_PER_KM).unwrap()), ..Settings::default() }
}

/// Every station's continuous IRI of `p`'s left path against the independent
/// implementation, within 1e-3 relative; returns the number of stations compared.
fn compare_with_independent(what: &str, p: &RunProfile, base_m: f64) -> usize {
    let iv = fixed(p.start_station_m, p.end_station_m(), 100.0, 1 << 20).unwrap();
    let got = analyze_run(p, &iv, &[], &settings(base_m));
    let loc = got.localized.expect("--continuous computes the trace");
    let steps = independent_iri_steps(p.left.as_ref().unwrap(), p.dx, p.start_station_m);
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for (j, (&s, v)) in loc.trace.station_m.iter().zip(&loc.trace.iri_left).enumerate() {
        let v = v.unwrap_or_else(|| panic!("{what}: station {j} ({s} m) has no value"));
        let want = independent_continuous(&steps, s, base_m);
        let e = rel_diff(v, want, 1e-6);
        worst = worst.max(e);
        assert!(e < 1e-3, "{what}: station {s:.3} m: engine {v} vs independent {want} m/km (rel {e:.1e})");
        compared += 1;
    }
    eprintln!("{what}: {compared} stations, worst relative deviation from the independent continuous IRI {worst:.1e}");
    compared
}

#[test]
fn continuous_iri_matches_an_independent_implementation_on_a_real_profile() {
    let units = UnitFlags { elev: Some(LengthUnit::M), station: Some(LengthUnit::M) };
    let p = read_text(&repo_path("datasets/real/profile_1.txt"), units).unwrap().to_profile(None).unwrap();
    let n = compare_with_independent("profile_1, 25-ft base", &p, 7.62);
    // Windows wholly inside the run, every 5 ft.
    let want = (((p.end_station_m() - p.start_station_m) / 1.524 + 1e-9).floor() as usize + 1).saturating_sub(5);
    assert_eq!(n, want);
}

/// A smooth road (1 km, 25 mm, both paths) with a bump, a dip and a faulted
/// joint at known stations.
fn road_with_defects() -> (RunProfile, [f64; 3]) {
    let dx = 0.025;
    let n = (1000.0 / dx) as usize + 1;
    let defects = [250.0, 520.0, 810.0];
    let mut rng = crate::common::Rng::new(4);
    let mut base = 0.0;
    let mut y = Vec::with_capacity(n);
    for i in 0..n {
        let x = i as f64 * dx;
        // A gentle random walk: a very smooth road (about 0.6 m/km).
        base += 2.0e-5 * rng.normal();
        let bump = 0.020 * (1.0 - ((x - defects[0]) / 0.5).abs()).max(0.0); // 20 mm over 1 m
        let dip =
            -0.025 * (0.5 + 0.5 * (std::f64::consts::PI * (x - defects[1]) / 1.0).cos()) * (((x - defects[1]).abs() < 1.0) as u8 as f64);
        let fault = if x >= defects[2] { 0.012 } else { 0.0 }; // a 12-mm step
        y.push(base + bump + dip + fault);
    }
    let right: Vec<f64> = y.iter().map(|v| v + 1e-4).collect();
    (RunProfile { dx, start_station_m: 0.0, left: Some(y), right: Some(right) }, defects)
}

#[test]
fn continuous_iri_matches_an_independent_implementation_on_a_synthetic_profile() {
    let (p, _) = road_with_defects();
    compare_with_independent("synthetic road with defects, 25-ft base", &p, 7.62);
    // The IRI car then runs over interval-and-cell pieces of its own: the interval indices stay the same.
    let iv = fixed(0.0, p.end_station_m(), 160.9344, 1 << 20).unwrap();
    let (with, without) = (analyze_run(&p, &iv, &[], &settings(7.62)), analyze_run(&p, &iv, &[], &Settings::default()));
    for (a, b) in with.intervals.iter().zip(&without.intervals) {
        for (x, y) in [(a.iri_left, b.iri_left), (a.mri, b.mri), (a.hri, b.hri)] {
            let (x, y) = (x.unwrap(), y.unwrap());
            assert!(rel_diff(x, y, 0.0) < 1e-6, "interval {:.1} m: {x} with --continuous, {y} without", a.from_m);
        }
    }
}

#[test]
fn every_defect_is_one_area_at_its_station_and_nothing_else_is_found() {
    let (p, defects) = road_with_defects();
    let iv = fixed(0.0, p.end_station_m(), 160.9344, 1 << 20).unwrap();
    let got = analyze_run(&p, &iv, &[], &settings(7.62));
    let loc = got.localized.unwrap();
    let mri: Vec<_> = loc.areas.iter().filter(|a| a.metric == "mri").collect();
    for a in &mri {
        eprintln!(
            "area {:.1}–{:.1} m, peak {:.2} m/km at {:.1} m, mean {:.2}",
            a.from_m, a.to_m, a.peak_value, a.peak_station_m, a.mean_value
        );
    }
    assert_eq!(mri.len(), defects.len(), "one MRI area per defect: {mri:?}");
    for (a, &d) in mri.iter().zip(&defects) {
        assert!(a.from_m <= d && d <= a.to_m, "the area {:.1}–{:.1} m holds the defect at {d} m", a.from_m, a.to_m);
        assert!((a.peak_station_m - d).abs() <= 7.62, "peak at {:.1} m, within the base of {d} m", a.peak_station_m);
        assert!(a.peak_value > DEFAULT_THRESHOLD_M_PER_KM && a.mean_value <= a.peak_value);
        assert!(a.length_m() < 40.0, "a defect's area is short: {:.1} m", a.length_m());
    }
    // Each path sees the same defects.
    for metric in ["iri_left", "iri_right"] {
        assert_eq!(loc.areas.iter().filter(|a| a.metric == metric).count(), 3, "{metric}");
    }
    // The smooth road between them stays below the limit.
    let smooth = loc.trace.mri.iter().zip(&loc.trace.station_m).filter(|(_, s)| defects.iter().all(|d| (*s - d).abs() > 20.0));
    let top = smooth.filter_map(|(v, _)| *v).fold(0.0, f64::max);
    assert!(top < DEFAULT_THRESHOLD_M_PER_KM / 2.0, "smooth road's highest continuous MRI {top:.2} m/km");
}

/// `trri run --continuous 25ft` on the bundled network (US units, mileposts):
/// both optional files in the set, one row per station and per area, the
/// route measure on both; a later job without the flag drops their names; a
/// base the step does not divide, and a limit without its unit, are refused.
#[test]
fn run_with_continuous_writes_continuous_and_localized_files_in_the_set() {
    use crate::cli::{outdir, stderr, trri};
    let out = outdir("continuous-run");
    let inv = repo_path("datasets/demo-network.parquet");
    let o = trri(&[
        "run",
        inv.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--continuous",
        "25ft",
        "--localized-threshold",
        "170in/mi",
        "--hotspots",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |name: &str| {
        let f = std::fs::File::open(out.join(name)).unwrap();
        let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap().build().unwrap();
        let b: Vec<arrow_array::RecordBatch> = r.map(Result::unwrap).collect();
        arrow_select::concat::concat_batches(&b[0].schema(), &b).unwrap()
    };
    let c = read("continuous.parquet");
    let l = read("localized.parquet");
    for col in ["run_id", "route", "station_m", "from_mp", "to_mp", "iri_left_m_per_km", "iri_right_m_per_km", "mri_m_per_km"] {
        assert!(c.schema().index_of(col).is_ok(), "continuous.parquet has {col}");
    }
    for col in [
        "metric",
        "wheel_path",
        "vehicle",
        "speed_kmh",
        "from_m",
        "to_m",
        "from_mp",
        "length_m",
        "peak_station_m",
        "peak_value",
        "mean_value",
    ] {
        assert!(l.schema().index_of(col).is_ok(), "localized.parquet has {col}");
    }
    // A station every 5 ft over 20 km of runs: about 13 000 rows.
    assert!(c.num_rows() > 12_000 && c.num_rows() < 14_000, "{} stations", c.num_rows());
    assert!(l.num_rows() > 0, "the bundled network's poor sections give areas");
    let unit = c.schema().field_with_name("from_mp").unwrap().metadata().get("unit").cloned();
    assert_eq!(unit.as_deref(), Some("mi"));
    let cfg = std::fs::read_to_string(out.join("_config.json")).unwrap();
    assert!(cfg.contains("\"continuous\"") && cfg.contains("7.62"), "trri.config records the base: {cfg}");
    // The truck hot spots, with their vehicle.
    let metrics = l.column_by_name("metric").unwrap();
    let metrics = metrics.as_any().downcast_ref::<arrow_array::StringArray>().unwrap();
    assert!(metrics.iter().any(|m| m == Some("dlc")), "--hotspots adds dlc rows");
    // The report lists the worst areas and hot spots per route.
    let page = out.join("report.html");
    let r = trri(&["report", out.to_str().unwrap(), "-o", page.to_str().unwrap(), "--units", "us"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("Localized roughness and truck hot spots") && html.contains("trri_truck at 80 km/h"), "the report's section");
    assert!(html.contains("Continuous MRI along"), "the report draws the continuous trace with the limit");
    std::fs::remove_file(&page).unwrap();
    let rank = trri(&["rank", out.to_str().unwrap(), "--by", "mri_m_per_km"]);
    let text = String::from_utf8_lossy(&rank.stdout);
    assert!(
        rank.status.success() && text.contains("Localized roughness") && text.contains("Truck hot spots"),
        "rank lists the areas:\n{text}"
    );
    // rank -o writes every area and hot spot beside its file, keyed like the results.
    let dir = outdir("continuous-rank");
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("rank.csv");
    let rank = trri(&["rank", out.to_str().unwrap(), "--by", "mri_m_per_km", "-o", csv.to_str().unwrap()]);
    assert!(rank.status.success(), "{}", stderr(&rank));
    for (name, what) in [("rank-areas.csv", "every area"), ("rank-hotspots.csv", "every hot spot")] {
        let text = std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let areas = text.lines().count() - 1;
        assert!(areas > 3, "{name} holds {what}, not only the terminal's 3 per route: {areas} rows");
    }
    let again = trri(&["rank", out.to_str().unwrap(), "--by", "mri_m_per_km", "-o", csv.to_str().unwrap()]);
    assert!(!again.status.success() && stderr(&again).contains("exists already"), "{}", stderr(&again));
    let info = trri(&["info", out.join("localized.parquet").to_str().unwrap()]);
    assert!(info.status.success() && String::from_utf8_lossy(&info.stdout).contains("rows"), "{}", stderr(&info));

    let o = trri(&["run", inv.to_str().unwrap(), "-o", out.to_str().unwrap(), "--overwrite"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("continuous.parquet").symlink_metadata().is_err(), "a set without --continuous has no continuous.parquet");
    assert!(out.join("localized.parquet").symlink_metadata().is_err());

    let bad =
        trri(&["run", inv.to_str().unwrap(), "-o", out.join("x").to_str().unwrap(), "--continuous", "25ft", "--continuous-step", "2m"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(stderr(&bad).contains("whole number of steps"), "{}", stderr(&bad));
    let bad = trri(&[
        "run",
        inv.to_str().unwrap(),
        "-o",
        out.join("x").to_str().unwrap(),
        "--continuous",
        "25ft",
        "--localized-threshold",
        "170",
    ]);
    assert!(!bad.status.success() && stderr(&bad).contains("170in/mi"), "{}", stderr(&bad));
}

/// `trri merge` of shards run with `--continuous` and `--hotspots` (it used
/// to refuse them): the merged `continuous.parquet` and `localized.parquet`
/// hold the rows the job on one machine writes, in its order, value for
/// value; a shard without the files is refused by name.
#[test]
fn merge_of_shards_with_continuous_files_equals_the_one_machine_job() {
    use crate::cli::{outdir, stderr, trri};
    let out = outdir("continuous-merge");
    let inv = repo_path("datasets/demo-network.parquet");
    let flags = ["--continuous", "25ft", "--localized-threshold", "170in/mi", "--hotspots"];
    let job = |dir: &std::path::Path, extra: &[&str]| {
        let mut args = vec!["run", inv.to_str().unwrap(), "-o", dir.to_str().unwrap()];
        args.extend(extra);
        let o = trri(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    };
    let (whole, s1, s2, merged) = (out.join("whole"), out.join("s1"), out.join("s2"), out.join("merged"));
    job(&whole, &flags);
    job(&s1, &[&flags[..], &["--shard", "1/2"]].concat());
    job(&s2, &[&flags[..], &["--shard", "2/2"]].concat());
    let m = trri(&["merge", s1.to_str().unwrap(), s2.to_str().unwrap(), "-o", merged.to_str().unwrap()]);
    assert!(m.status.success(), "{}", stderr(&m));
    assert!(stderr(&m).contains("rows of continuous.parquet"), "the merge says what it wrote: {}", stderr(&m));
    let read = |dir: &std::path::Path, name: &str| {
        let f = std::fs::File::open(dir.join(name)).unwrap();
        let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap().build().unwrap();
        let b: Vec<arrow_array::RecordBatch> = r.map(Result::unwrap).collect();
        arrow_select::concat::concat_batches(&b[0].schema(), &b).unwrap()
    };
    for name in ["continuous.parquet", "localized.parquet"] {
        let (a, b) = (read(&whole, name), read(&merged, name));
        assert!(a.num_rows() > 0, "{name} has rows");
        assert_eq!(a.schema().fields(), b.schema().fields(), "{name}: the same columns");
        assert_eq!(a.columns(), b.columns(), "{name}: the merged rows are the one-machine job's");
        let (r1, r2) = (read(&s1, name).num_rows(), read(&s2, name).num_rows());
        assert!(r1 > 0 && r2 > 0 && r1 + r2 == a.num_rows(), "{name}: both shards contribute ({r1} + {r2})");
    }
    // A shard without the optional files (run without the flags) is another job: refused by name.
    let plain = out.join("plain");
    job(&plain, &["--shard", "2/2"]);
    let bad = trri(&["merge", s1.to_str().unwrap(), plain.to_str().unwrap(), "-o", out.join("bad").to_str().unwrap()]);
    assert!(!bad.status.success(), "merged shards of two jobs");
    assert!(stderr(&bad).contains("plain"), "names the shard: {}", stderr(&bad));
    assert!(!out.join("bad").join("intervals.parquet").exists(), "nothing merged");
}

/// Truck hot spots (`--hotspots`): on the smooth road with three defects, the
/// TRRI truck's windowed DLC (10-m base) marks each defect as one hot spot on
/// each wheel path, its peak above the DLC of the 0.1-mi interval that holds
/// it, its peak tyre force that of a truck simulated in the test, and nothing
/// on the smooth road between.
#[test]
fn truck_hot_spots_sit_at_the_defects_with_dlc_above_the_intervals() {
    use trri::indices::localized::{HotspotSettings, DEFAULT_HOTSPOT_BASE_M};
    use trri::model::{FleetEntry, Vehicle};
    let (p, defects) = road_with_defects();
    let iv = fixed(0.0, p.end_station_m(), 160.9344, 1 << 20).unwrap();
    let fleet = [FleetEntry { vehicle: Vehicle::trri_truck(), speed_kmh: 80.0 }];
    // These defects (20-25 mm over a metre, a 12-mm fault) give the truck a
    // windowed DLC of 0.065–0.11 (0.01 between them): a limit of 0.05.
    let s = Settings { hotspots: Some(HotspotSettings::new(DEFAULT_HOTSPOT_BASE_M, None, 0.05).unwrap()), ..Settings::default() };
    let got = analyze_run(&p, &iv, &fleet, &s);
    let areas = got.localized.expect("hot spots computed").areas;
    for a in &areas {
        eprintln!("{} {} {:.1}–{:.1} m, peak {:.3} at {:.1} m", a.metric, a.wheel_path, a.from_m, a.to_m, a.peak_value, a.peak_station_m);
    }
    for path in ["left", "right"] {
        let dlc: Vec<_> = areas.iter().filter(|a| a.metric == "dlc" && a.wheel_path == path).collect();
        assert_eq!(dlc.len(), defects.len(), "{path}: one hot spot per defect");
        for (a, &d) in dlc.iter().zip(&defects) {
            assert_eq!(a.fleet_entry, Some(0));
            assert!(
                a.from_m <= d && d <= a.to_m + DEFAULT_HOTSPOT_BASE_M,
                "{path}: hot spot {:.1}–{:.1} m at the defect {d} m",
                a.from_m,
                a.to_m
            );
            let slot = iv.iter().position(|i| i.from_m <= d && d < i.to_m).unwrap();
            let wp = if path == "left" { trri::indices::PathKind::Left } else { trri::indices::PathKind::Right };
            let row = got.responses.iter().find(|r| r.interval == slot && r.path == wp).unwrap();
            let interval_dlc = row.dlc.unwrap();
            assert!(a.peak_value > interval_dlc, "{path}: hot-spot DLC {:.3} above the interval's {interval_dlc:.3}", a.peak_value);
            // The peak tyre force against the truck simulated here: the highest
            // 1 + (a_s + mu·a_u)/((1 + mu)g) of the steps in the area.
            let y = if path == "left" { p.left.as_ref() } else { p.right.as_ref() }.unwrap();
            let t = &fleet[0].vehicle;
            let v = fleet[0].speed_kmh / 3.6;
            let peak = crate::common::independent_states(y, p.dx, p.start_station_m, (t.k1, t.k2, t.c, t.mu), v)
                .into_iter()
                .filter(|(x, _)| *x >= a.from_m - 1e-9 && *x < a.to_m - 1e-9)
                .map(|(_, z)| 1.0 + v * (z[1] + t.mu * z[3]) / ((1.0 + t.mu) * 9.80665))
                .fold(f64::NEG_INFINITY, f64::max);
            let got = a.peak_tyre_force.expect("a hot spot has its peak tyre force");
            let e = crate::common::rel_diff(got, peak, 1e-9);
            eprintln!("{path} {d} m: peak tyre force {got:.5} × static (independent {peak:.5}, {e:.1e})");
            assert!(e < 1e-4 && got > 1.0 + a.peak_value, "{path}: peak tyre force {got} against {peak}, DLC {}", a.peak_value);
        }
    }
}
