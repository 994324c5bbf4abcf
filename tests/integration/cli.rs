//! The `trri` binary end to end: inventories written by pyarrow (an
//! independent writer), results read back by pyarrow and DuckDB, and every
//! kind of bad input from the data-pipeline issue.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use crate::common::repo_path;

/// Fixture directory, written once per test process by tests/python/fixtures.py.
pub(crate) fn fixtures() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = crate::common::scratch().join(format!("trri-fixtures-{}", std::process::id()));
        let out = python(&[repo_path("tests/python/fixtures.py").to_str().unwrap(), dir.to_str().unwrap()]);
        assert!(out.status.success(), "fixtures.py failed:\n{}", String::from_utf8_lossy(&out.stderr));
        dir
    })
}

pub(crate) fn python(args: &[&str]) -> Output {
    Command::new("python3")
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("python3 is needed for the interop tests (pip install pyarrow duckdb; .ci/run does this): {e}"))
}

pub(crate) fn trri(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trri")).args(args).output().expect("run the trri binary")
}

pub(crate) fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A fresh, empty output directory path (not created).
pub(crate) fn outdir(name: &str) -> PathBuf {
    let d = crate::common::scratch().join(format!("trri-out-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

pub(crate) fn fx(name: &str) -> String {
    fixtures().join(name).display().to_string()
}

/// No result file and no temporary file left in `dir`.
fn assert_no_output(dir: &Path) {
    if let Ok(entries) = std::fs::read_dir(dir) {
        let names: Vec<String> = entries.map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        assert!(names.is_empty(), "{} should hold nothing, has {names:?}", dir.display());
    }
}

/// Runs `trri run` on a fixture expecting a usage/input error (exit 2) whose
/// message holds every one of `needles`; no output may be left behind.
fn expect_input_error(args: &[&str], needles: &[&str]) {
    let out = outdir(&args.join("-").replace(['/', '.'], "_"));
    let mut full = vec!["run"];
    full.extend_from_slice(args);
    full.extend_from_slice(&["-o", out.to_str().unwrap()]);
    let o = trri(&full);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "expected exit 2 for {args:?}, got {:?}:\n{err}", o.status.code());
    for n in needles {
        assert!(err.contains(n), "message for {args:?} should mention '{n}':\n{err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert_no_output(&out);
}

#[test]
fn wide_layout_results_open_in_pyarrow_and_duckdb_and_match_a_python_reference() {
    let out = outdir("wide");
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", "100"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("3 runs (0 failed)"), "{}", stderr(&o));
    let c =
        python(&[repo_path("tests/python/check_results.py").to_str().unwrap(), fixtures().to_str().unwrap(), out.to_str().unwrap(), "100"]);
    assert!(c.status.success(), "check_results.py:\n{}{}", String::from_utf8_lossy(&c.stdout), String::from_utf8_lossy(&c.stderr));
    eprintln!("{}", String::from_utf8_lossy(&c.stdout));
}

/// Every interval column of two result directories, as text, via pyarrow.
fn interval_dump(dir: &Path) -> String {
    let code = format!(
        "import pyarrow.parquet as pq\nt = pq.read_table('{}/intervals.parquet').drop_columns(['route']).sort_by([('run_id','ascending'),('interval_index','ascending')])\nprint(t.to_pylist())",
        dir.display()
    );
    let o = python(&["-c", &code]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn long_layout_and_metre_units_give_the_same_results_as_wide_mm() {
    let (a, b, c) = (outdir("wide-ref"), outdir("long"), outdir("wide-m"));
    for (file, dir) in [("wide.parquet", &a), ("long.parquet", &b), ("wide_m.parquet", &c)] {
        let o = trri(&["run", &fx(file), "-o", dir.to_str().unwrap(), "--interval", "100"]);
        assert!(o.status.success(), "{file}: {}", stderr(&o));
    }
    let reference = interval_dump(&a);
    assert_eq!(reference, interval_dump(&b), "long layout (shuffled rows) differs from wide");
    // mm ×1e-3 in f64 vs metres: equal to rounding.
    let o = python(&["-c", &format!(
        "import duckdb\nc = duckdb.connect()\nprint(c.sql(\"select max(abs(a.iri_left_m_per_km / b.iri_left_m_per_km - 1)) + max(abs(a.trri_m_s2 / b.trri_m_s2 - 1)) from '{}/intervals.parquet' a join '{}/intervals.parquet' b using (run_id, interval_index)\").fetchall()[0][0])",
        a.display(), c.display()
    )]);
    let d: f64 = String::from_utf8_lossy(&o.stdout).trim().parse().unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&o.stderr)));
    assert!(d < 1e-6, "mm vs m inventories differ by {d}");
}

#[test]
fn one_bad_run_among_good_ones_is_reported_and_the_rest_computed() {
    for (file, run, why) in [
        ("bad_lengths.parquet", "bad-lengths", "right_elev has 1000"),
        ("bad_dx.parquet", "run-1", "dx_m = -0.25"),
        ("all_nan.parquet", "run-1", "no valid elevation sample"),
        ("decreasing_stations.parquet", "run-0", "decreasing station"),
        ("duplicate_stations_long.parquet", "run-0", "duplicate station"),
        // Regression: a one-row run in the long layout panicked the reader.
        ("long_one_row.parquet", "lonely", "a run needs at least 2"),
        // Regression: all-implausible elevations were reported as fully valid.
        ("implausible.parquet", "implausible", "check the elevation unit"),
    ] {
        let out = outdir(&file.replace('.', "_"));
        let o = trri(&["run", &fx(file), "-o", out.to_str().unwrap(), "--interval", "100"]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{file}: exit code says some runs failed:\n{err}");
        assert!(err.contains(&format!("run '{run}' failed")) && err.contains(why), "{file}:\n{err}");
        let code = format!(
            "import duckdb\nc = duckdb.connect()\nprint(c.sql(\"select status from '{}/intervals.parquet' where run_id = '{run}'\").fetchall())\nprint(c.sql(\"select count(*) from '{}/intervals.parquet' where status = 'ok'\").fetchall()[0][0])",
            out.display(),
            out.display()
        );
        let p = python(&["-c", &code]);
        let text = String::from_utf8_lossy(&p.stdout);
        assert!(text.contains("failed: ") && text.contains(why), "{file}: status column: {text}");
        let ok: usize = text.lines().nth(1).unwrap_or("0").trim().parse().unwrap();
        let good_expected = match file {
            "bad_lengths.parquet" => 12,
            "bad_dx.parquet" => 8,
            "all_nan.parquet" => 5,
            "long_one_row.parquet" | "implausible.parquet" => 5,
            _ => 0,
        };
        assert_eq!(ok, good_expected, "{file}: good runs' intervals");
    }
}

#[test]
fn file_level_bad_input_is_a_clear_error_with_no_output() {
    expect_input_error(&[&fx("does_not_exist.parquet")], &["does_not_exist.parquet", "cannot open"]);
    expect_input_error(&[&fx("not_parquet.parquet")], &["not_parquet.parquet", "not a readable Parquet file"]);
    expect_input_error(&[&fx("truncated.parquet")], &["truncated.parquet", "Parquet"]);
    expect_input_error(&[&fx("missing_columns.parquet")], &["missing_columns.parquet", "left_elev", "expected wide layout"]);
    expect_input_error(&[&fx("no_run_id.parquet")], &["no_run_id.parquet", "run_id", "missing"]);
    expect_input_error(&[&fx("bad_unit.parquet")], &["bad_unit.parquet", "left_elev", "furlong"]);
    expect_input_error(&[&fx("no_unit.parquet")], &["no_unit.parquet", "left_elev", "--elev-unit"]);
    expect_input_error(&[&fx("empty.parquet")], &["empty.parquet", "no runs"]);
    expect_input_error(
        &[&fx("wide.parquet"), "--fleet", &fx("fleet_unknown_preset.toml")],
        &["fleet_unknown_preset.toml", "tank", "abrams"],
    );
    expect_input_error(&[&fx("wide.parquet"), "--fleet", &fx("fleet_negative.toml")], &["fleet_negative.toml", "weird", "k1"]);
    expect_input_error(
        &[&fx("wide.parquet"), "--backend", "gpu", "--adapter", "no-such-adapter-xyz"],
        &["no-such-adapter-xyz", "--backend cpu"],
    );
    expect_input_error(&[&fx("wide.parquet"), "--backend", "cpu", "--adapter", "llvmpipe"], &["--adapter", "--backend gpu"]);
    expect_input_error(&[&fx("wide.parquet"), "--interval=-5"], &["--interval", "> 0"]);
    expect_input_error(&[&fx("clashing_column.parquet")], &["clashing_column.parquet", "'status'", "rename"]);
    // The metadata says mm: a contradicting flag is an error, not a silent 1000× override.
    expect_input_error(&[&fx("wide.parquet"), "--elev-unit", "m"], &["left_elev", "'mm'", "--elev-unit"]);
}

#[test]
fn no_units_flag_fixes_a_file_without_unit_metadata() {
    let out = outdir("elev-unit");
    let o = trri(&["run", &fx("no_unit.parquet"), "-o", out.to_str().unwrap(), "--elev-unit", "mm"]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn output_directory_not_writable_is_an_error() {
    // Root ignores permission bits, so make the "directory" a regular file's child.
    let blocker = crate::common::scratch().join(format!("trri-blocker-{}", std::process::id()));
    std::fs::write(&blocker, "not a directory").unwrap();
    let out = blocker.join("out");
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot create the output directory"), "{}", stderr(&o));
}

#[test]
fn existing_results_are_kept_without_overwrite() {
    let out = outdir("keep");
    let args = ["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", "100"];
    assert!(trri(&args).status.success());
    let before = std::fs::read(out.join("intervals.parquet")).unwrap();
    let o = trri(&["run", &fx("long.parquet"), "-o", out.to_str().unwrap(), "--interval", "50"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
    assert_eq!(before, std::fs::read(out.join("intervals.parquet")).unwrap(), "earlier result clobbered");
    // No grace period for the replaced set here, so that the next publication removes it.
    let o = Command::new(env!("CARGO_BIN_EXE_trri"))
        .args(["run", &fx("long.parquet"), "-o", out.to_str().unwrap(), "--interval", "50", "--overwrite"])
        .env("TRRI_REPLACED_GRACE_S", "0")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let mut names: Vec<String> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(
        names,
        [".trri", "_columns.csv", "_config.json", "intervals.parquet", "responses.parquet"],
        "only the published set is visible"
    );
    let sets: Vec<_> = std::fs::read_dir(out.join(".trri/sets")).unwrap().collect();
    assert_eq!(sets.len(), 1, "the replaced set is removed once its grace period is over: {sets:?}");
}

#[test]
fn segments_and_fleet_files_shape_the_outputs() {
    let out = outdir("segments");
    let o = trri(&[
        "run",
        &fx("wide.parquet"),
        "-o",
        out.to_str().unwrap(),
        "--segments",
        &fx("segments.parquet"),
        "--fleet",
        &fx("fleet_ok.toml"),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let code = format!(
        "import duckdb\nc = duckdb.connect()\nprint(c.sql(\"select run_id, segment_id, from_m, to_m, status from '{0}/intervals.parquet' order by run_id, interval_index\").fetchall())\nprint(c.sql(\"select vehicle, speed_kmh, count(*) from '{0}/responses.parquet' group by all order by all\").fetchall())",
        out.display()
    );
    let p = python(&["-c", &code]);
    let text = String::from_utf8_lossy(&p.stdout);
    assert!(text.contains("('run-0', 'S1', 0.0, 200.0, 'ok'), ('run-0', 'S2', 250.0, 350.0, 'ok')"), "{text}");
    // Regression: a segment reaching past the run's end reported valid_fraction 1.
    assert!(text.contains("('run-0', 'S4', 400.0, 700.0, 'insufficient_data'), ('run-0', 'S5', 800.0, 900.0, 'outside_run')"), "{text}");
    assert!(text.contains("('run-1', 'S3', 1100.0, 1300.0, 'ok')"), "{text}");
    assert!(text.contains("no_segments"), "run-2 has no segment: {text}");
    // 5 segments × 3 wheel paths per fleet entry.
    assert!(
        text.contains("('car', 80.0, 15)") && text.contains("('soft_truck', 40.0, 15)") && text.contains("('soft_truck', 80.0, 15)"),
        "{text}"
    );
}

#[test]
fn basic_erd_imported_and_run_matches_the_header_iri() {
    let dir = outdir("erd");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("erd.parquet");
    let o = trri(&["import", repo_path("datasets/real/basic.erd").to_str().unwrap(), "-o", inv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let res = dir.join("res");
    // One interval over the whole 1-mile run.
    let o = trri(&["run", inv.to_str().unwrap(), "-o", res.to_str().unwrap(), "--interval", "1609.344"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let code = format!(
        "import pyarrow.parquet as pq, json\nt = pq.read_table('{}/intervals.parquet').to_pylist()[0]\nh = json.loads(t['source_header'])\nprint(t['iri_left_m_per_km'] * 63.36, t['iri_right_m_per_km'] * 63.36, h['irilwp'], h['irirwp'])",
        res.display()
    );
    let p = python(&["-c", &code]);
    let v: Vec<f64> = String::from_utf8_lossy(&p.stdout).split_whitespace().map(|x| x.parse().unwrap()).collect();
    assert_eq!(v.len(), 4, "{}", String::from_utf8_lossy(&p.stderr));
    assert!((v[0] - v[2]).abs() <= 1.0 && (v[1] - v[3]).abs() <= 1.0, "IRI {:.2}/{:.2} in/mi vs header {}/{}", v[0], v[1], v[2], v[3]);
}

#[test]
fn text_import_needs_units_and_info_explains_files() {
    let dir = outdir("text");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("p1.parquet");
    let o = trri(&["import", repo_path("datasets/real/profile_1.txt").to_str().unwrap(), "-o", inv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("profile_1.txt") && stderr(&o).contains("--station-unit"), "{}", stderr(&o));
    let o = trri(&[
        "import",
        repo_path("datasets/real/profile_1.txt").to_str().unwrap(),
        "-o",
        inv.to_str().unwrap(),
        "--elev-unit",
        "m",
        "--station-unit",
        "m",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trri(&["info", inv.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("1 runs (0 unusable)") && text.contains("unit=m"), "{text}");
    let o = trri(&["info", &fx("truncated.parquet")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not a readable Parquet file"), "{}", stderr(&o));
}

#[test]
fn transfer_writes_the_analytic_gains() {
    let dir = outdir("transfer");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("tf.parquet");
    let o = trri(&["transfer", "--vehicle", "trri_truck", "--speed", "80", "-o", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let code = format!(
        "import pyarrow.parquet as pq\nt = pq.read_table('{}')\nprint(t.num_rows, t.column_names, t.schema.field('accel_gain').metadata)",
        f.display()
    );
    let p = python(&["-c", &code]);
    let text = String::from_utf8_lossy(&p.stdout);
    assert!(text.starts_with("500 ['freq_hz', 'accel_gain', 'stroke_rate_gain', 'tyre_load_gain', 'wavelength_m']"), "{text}");
    let o = trri(&["transfer", "--vehicle", "tank", "-o", dir.join("tank.parquet").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unknown vehicle preset 'tank'"), "{}", stderr(&o));
}

/// Issue 6.9: `transfer -o tf.csv` writes CSV (units in the header), an
/// existing file needs --overwrite, a fleet file's custom vehicle works, an
/// unknown extension is an error, and the help lists the presets.
#[test]
fn transfer_format_follows_the_extension_and_honours_overwrite() {
    let dir = outdir("transfer-csv");
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("tf.csv");
    let o = trri(&["transfer", "--vehicle", "golden_car", "-o", csv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("freq_hz [Hz],accel_gain [(m/s2)/m],stroke_rate_gain [(m/s)/m],tyre_load_gain [(m/s2)/m]"));
    let first: Vec<f64> = lines.next().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(first[0], 0.1);
    assert_eq!(text.lines().count(), 501);
    // The golden car's body bounce: the body's displacement gain, accel_gain / ω², peaks near 1.4 Hz.
    let rows: Vec<Vec<f64>> = text.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let disp = |r: &Vec<f64>| r[1] / (2.0 * std::f64::consts::PI * r[0]).powi(2);
    let low = rows.iter().filter(|r| r[0] < 5.0).max_by(|a, b| disp(a).total_cmp(&disp(b))).unwrap();
    assert!((1.0..2.0).contains(&low[0]), "body bounce at {} Hz", low[0]);
    let o = trri(&["transfer", "--vehicle", "golden_car", "-o", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
    assert!(trri(&["transfer", "--vehicle", "golden_car", "-o", csv.to_str().unwrap(), "--overwrite"]).status.success());
    let fleet = dir.join("fleet.toml");
    std::fs::write(&fleet, "[[vehicle]]\nname = \"soft\"\nk1 = 150.0\nk2 = 90.0\nc = 3.0\nmu = 0.12\n").unwrap();
    let o = trri(&["transfer", "--vehicle", "soft", "--fleet", fleet.to_str().unwrap(), "-o", dir.join("soft.parquet").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trri(&["transfer", "--vehicle", "stiff", "--fleet", fleet.to_str().unwrap(), "-o", dir.join("stiff.csv").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no vehicle named 'stiff'") && stderr(&o).contains("soft"), "{}", stderr(&o));
    let o = trri(&["transfer", "--vehicle", "golden_car", "-o", dir.join("tf.txt").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains(".csv or .parquet"), "{}", stderr(&o));
    let help = String::from_utf8_lossy(&trri(&["transfer", "--help"]).stdout).into_owned();
    assert!(["golden_car", "trri_truck", "todd_truck", "Example"].iter().all(|w| help.contains(w)), "{help}");
}

#[test]
fn spectral_method_records_itself_and_refuses_an_undamped_vehicle() {
    let out = outdir("spectral");
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--interval", "100", "--method", "spectral"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("method spectral"), "{}", stderr(&o));
    let code = format!(
        "import duckdb, json, pyarrow.parquet as pq\n\
         c = json.loads(pq.read_schema('{d}/responses.parquet').metadata[b'trri.config'])\n\
         print(c['method'], c['settings']['method'], c['spectral']['node_ratio'])\n\
         print(duckdb.sql(\"select distinct status, flags, accel_peak_m_s2 is null, accel_rms_m_s2 > 0 from '{d}/responses.parquet' order by all\").fetchall())",
        d = out.display()
    );
    let text = String::from_utf8_lossy(&python(&["-c", &code]).stdout).into_owned();
    assert_eq!(
        text.trim(),
        "spectral spectral 1.1\n[('ok', 'spectral,gaussian_ars_arv_road_stress_factor,accel_peak_not_spectral', True, True)]",
        "{text}"
    );
    // c = 0: a resonance with no damping has no finite spectral gain.
    let dir = outdir("spectral-undamped");
    std::fs::create_dir_all(&dir).unwrap();
    let fleet = dir.join("undamped.toml");
    std::fs::write(&fleet, "[[vehicle]]\nname = \"rigid\"\nk1 = 600.0\nk2 = 60.0\nc = 0.0\nmu = 0.15\n").unwrap();
    let target = dir.join("out");
    let o = trri(&["run", &fx("wide.parquet"), "-o", target.to_str().unwrap(), "--fleet", fleet.to_str().unwrap(), "--method", "spectral"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(["'rigid'", "c = 0", "--method time"].iter().all(|w| stderr(&o).contains(w)), "{}", stderr(&o));
    assert!(!target.exists());
}

#[test]
fn a_missing_wheel_path_leaves_the_other_computed() {
    // Regression: an all-null left path made every interval insufficient_data.
    let out = outdir("one-path");
    let o = trri(&["run", &fx("one_path_missing.parquet"), "-o", out.to_str().unwrap(), "--interval", "100"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let code = format!(
        "import duckdb\nc = duckdb.connect()\nprint(c.sql(\"select status, flags, iri_left_m_per_km is null, iri_right_m_per_km > 0, trri_m_s2 > 0 from '{}/intervals.parquet'\").fetchall())",
        out.display()
    );
    let text = String::from_utf8_lossy(&python(&["-c", &code]).stdout).into_owned();
    assert_eq!(text.trim(), format!("[{}]", ["('ok', 'single_path,trri_interpolated', True, True, True)"; 5].join(", ")), "{text}");
}

#[test]
fn thread_count_does_not_change_results_beyond_1e_6() {
    // Chunk lengths follow the thread count, so results may differ by f32
    // rounding only (SPEC §7: 1e-6 relative).
    let (a, b) = (outdir("threads-1"), outdir("threads-2"));
    for (dir, n) in [(&a, "1"), (&b, "2")] {
        let o = trri(&["run", &fx("wide.parquet"), "-o", dir.to_str().unwrap(), "--interval", "100", "--threads", n, "--chunk", "64"]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let code = format!(
        "import duckdb\nc = duckdb.connect()\nq = \"select max(abs(a.{{0}} / b.{{0}} - 1)) from '{}/responses.parquet' a join '{}/responses.parquet' b using (run_id, interval_index, vehicle, speed_kmh, wheel_path)\"\nprint(max(c.sql(q.format(col)).fetchall()[0][0] for col in ['ars_m_per_km', 'accel_rms_m_s2', 'dlc', 'road_stress_factor']))",
        a.display(),
        b.display()
    );
    let p = python(&["-c", &code]);
    let d: f64 = String::from_utf8_lossy(&p.stdout).trim().parse().unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&p.stderr)));
    assert!(d < 1e-6, "1 vs 2 threads differ by {d:.1e}");
}

#[test]
fn a_run_id_repeated_across_inventories_fails_the_later_copy() {
    let out = outdir("dup-across");
    let o = trri(&["run", &fx("wide.parquet"), &fx("wide_m.parquet"), "-o", out.to_str().unwrap(), "--interval", "100"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("run 'run-0' failed: duplicate run_id") && err.contains("6 runs (3 failed)"), "{err}");
}

/// `--backend gpu` on a machine without any Vulkan driver is an error that
/// says so (never a silent fall-back to the CPU), and `auto` runs on the CPU
/// and says why.
#[test]
fn gpu_backend_without_any_adapter_is_an_error_and_auto_falls_back_openly() {
    let no_driver = |backend: &str, out: &Path| {
        Command::new(env!("CARGO_BIN_EXE_trri"))
            .args(["run", &fx("wide.parquet"), "--backend", backend, "-o", out.to_str().unwrap()])
            // The Vulkan loader then finds no driver at all.
            .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
            .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
            .env_remove("TRRI_ADAPTER")
            .output()
            .unwrap()
    };
    let out = outdir("gpu-no-adapter");
    let o = no_driver("gpu", &out);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("no GPU adapter") && err.contains("--backend cpu"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_no_output(&out);

    let out = outdir("auto-no-adapter");
    let o = no_driver("auto", &out);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("backend: cpu") && err.contains("auto:"), "auto says what ran and why:\n{err}");
    let config = std::fs::read(out.join("intervals.parquet")).unwrap();
    assert!(String::from_utf8_lossy(&config).contains("\"backend\":\"cpu\""), "trri.config records the backend that ran");
}

/// `trri bench` runs from the binary alone, reports lane-steps per second for
/// the backend it ran, and refuses a workload it cannot build.
#[test]
fn bench_reports_throughput_and_rejects_bad_sizes() {
    let o = trri(&["bench", "--backend", "cpu", "--lane-km", "2", "--vehicles", "3", "--speeds", "60,90", "--repeat", "1"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}{out}", stderr(&o));
    assert!(out.contains("3 vehicles × 2 speeds = 6 variants"), "{out}");
    let line = out.lines().find(|l| l.starts_with("cpu (")).unwrap_or_else(|| panic!("no cpu line:\n{out}"));
    let rate: f64 = line.split("→ ").nth(1).and_then(|r| r.split(' ').next()).and_then(|r| r.parse().ok()).expect("a rate");
    assert!(rate > 0.0, "{line}");
    for bad in [&["bench", "--lane-km", "0"][..], &["bench", "--speeds", "-5"], &["bench", "--vehicles", "0"]] {
        let o = trri(bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("trri bench"), "{bad:?}: {}", stderr(&o));
    }
}

/// Issue 6.1, as an agency checks it: `profile_1.txt` imported and run in 20 m
/// intervals from its first sample gives, interval by interval, the IRI of the
/// standard algorithm written independently in the test (a step counts where
/// the span it measures has its midpoint).
#[test]
fn per_interval_iri_of_a_real_profile_matches_the_independent_standard_algorithm() {
    let dir = outdir("midpoint");
    std::fs::create_dir_all(&dir).unwrap();
    let src = repo_path("datasets/real/profile_1.txt");
    let inv = dir.join("p1.parquet");
    let o = trri(&["import", src.to_str().unwrap(), "-o", inv.to_str().unwrap(), "--elev-unit", "m", "--station-unit", "m"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let res = dir.join("res");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", res.to_str().unwrap(), "--interval", "20"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let units = trri::io::UnitFlags { elev: Some(trri::profile::LengthUnit::M), station: Some(trri::profile::LengthUnit::M) };
    let run = trri::io::profiles::text::read_text(&src, units).unwrap();
    let p = run.to_profile(None).unwrap();
    let bounds = crate::common::fixed_bounds(p.start_station_m, p.end_station_m(), 20.0);
    let want = crate::common::independent_iri(run.left.as_ref().unwrap(), p.dx, p.start_station_m, &bounds);
    let t = crate::common::ResultTable::read(&res.join("intervals.parquet"));
    let got = t.f64s("iri_left_m_per_km");
    assert_eq!(got.len(), want.len());
    let mut worst: f64 = 0.0;
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        let e = crate::common::rel_diff(g.unwrap(), *w, 0.0);
        worst = worst.max(e);
        assert!(e < 1e-3, "interval {k}: {g:?} vs {w}");
    }
    eprintln!("trri run on profile_1.txt, 20 m: worst rel. deviation from the independent IRI {worst:.1e}");
}

/// Issue 6.2: a 5 m profile (shorter than the 11.1 m lead-in) gets its IRI,
/// flagged `lead_in_short`, in one row covering it.
#[test]
fn a_profile_shorter_than_the_lead_in_gets_an_iri_and_a_flag() {
    let dir = outdir("short-run");
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("bump.csv");
    let rows: String = (0..=20)
        .map(|i| {
            let x = i as f64 * 0.25;
            format!("{x},{}\n", 20.0 * (1.0 - ((x - 3.0) / 2.0).abs()).max(0.0))
        })
        .collect();
    std::fs::write(&csv, format!("station_m,elev_mm\n{rows}")).unwrap();
    let inv = dir.join("bump.parquet");
    let o = trri(&["import", csv.to_str().unwrap(), "-o", inv.to_str().unwrap(), "--elev-unit", "mm", "--station-unit", "m"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let res = dir.join("res");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", res.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = crate::common::ResultTable::read(&res.join("intervals.parquet"));
    assert_eq!(t.batch.num_rows(), 1, "one row for the whole 5 m run");
    assert_eq!((t.f64s("from_m")[0], t.f64s("to_m")[0]), (Some(0.0), Some(5.0)));
    let iri = t.f64s("iri_left_m_per_km")[0].expect("IRI computed");
    let y: Vec<f64> = (0..=20).map(|i| 0.020 * (1.0 - ((i as f64 * 0.25 - 3.0) / 2.0).abs()).max(0.0)).collect();
    let want = crate::common::independent_iri(&y, 0.25, 0.0, &[(0.0, 5.0)])[0];
    assert!(crate::common::rel_diff(iri, want, 0.0) < 1e-5, "{iri} vs {want}");
    let flags = t.strings("flags")[0].clone().unwrap_or_default();
    assert!(flags.contains("lead_in_short"), "flags: {flags}");
}

/// Issue 6.3: every metre of a run is in exactly one row. The TxDOT run
/// (1 mi and a tail) in 0.1-mi intervals: rows tile it from its first to its
/// last station, the short tail inside the last row.
#[test]
fn no_road_is_left_out_rows_tile_the_whole_run() {
    let dir = outdir("tiles");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("erd.parquet");
    let o = trri(&["import", repo_path("datasets/real/basic.erd").to_str().unwrap(), "-o", inv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let res = dir.join("res");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", res.to_str().unwrap(), "--interval", "100"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = crate::common::ResultTable::read(&res.join("intervals.parquet"));
    let (from, to) = (t.f64s("from_m"), t.f64s("to_m"));
    let run = trri::io::profiles::erd::read_erd(&repo_path("datasets/real/basic.erd"), trri::io::UnitFlags::default()).unwrap();
    let p = run.to_profile(None).unwrap();
    assert_eq!(from[0], Some(p.start_station_m));
    assert!((to.last().unwrap().unwrap() - p.end_station_m()).abs() < 1e-6, "last row ends at the run's end");
    for k in 1..from.len() {
        assert_eq!(from[k], to[k - 1], "row {k} starts where row {} ends", k - 1);
    }
    let tail = (p.end_station_m() - p.start_station_m) % 100.0;
    assert!(tail > 0.0 && tail < 50.0, "this run has a short tail ({tail:.1} m) to merge");
    let last = to.last().unwrap().unwrap() - from.last().unwrap().unwrap();
    assert!((last - (100.0 + tail)).abs() < 1e-6, "the last row holds the tail: {last:.2} m");
    assert!(t.f64s("iri_left_m_per_km").iter().all(|v| v.is_some()), "every row has its IRI");
}

/// Issue 6.11: `trri info FILE | head -1` — the reader closes the pipe — ends
/// quietly, like any Unix tool (it printed "internal error" before).
#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    for args in [&["info", &repo_path("datasets/demo-network.parquet").display().to_string()][..], &["bench", "--list"]] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_trri"))
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader is gone before the first line
        let o = child.wait_with_output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
        assert!(!err.contains("internal error") && !err.contains("panicked") && !err.contains("Broken pipe"), "{args:?}: {err}");
    }
}

/// Issue 6.13 and 6.10: sanity checks a user hits first.
#[test]
fn sanity_checks_on_sample_interval_output_names_and_replacing_files() {
    // --dx 0 is a usage error, as --interval 0 is; a coarse --dx warns.
    expect_input_error(&[&fx("wide.parquet"), "--dx", "0"], &["--dx 0", "> 0"]);
    let out = outdir("coarse-dx");
    let o = trri(&["run", &fx("wide.parquet"), "--dx", "0.5", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("warning: --dx 0.5 m is coarser than 0.3 m"), "{}", stderr(&o));
    // `-o results.parquet`: a file name where a directory is expected.
    let file = crate::common::scratch().join(format!("trri-{}-results.parquet", std::process::id()));
    let o = trri(&["run", &fx("wide.parquet"), "-o", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("names a file") && stderr(&o).contains("directory"), "{}", stderr(&o));
    assert!(!file.exists(), "nothing written");
    // synth does not replace a file without --overwrite.
    let dir = outdir("synth-twice");
    std::fs::create_dir_all(&dir).unwrap();
    let inv = dir.join("n.parquet");
    let synth = |extra: &[&str]| {
        let mut a = vec!["synth", "-o", inv.to_str().unwrap(), "--lane-km", "0.5", "--dx", "0.25"];
        a.extend_from_slice(extra);
        trri(&a)
    };
    assert!(synth(&[]).status.success());
    let before = std::fs::metadata(&inv).unwrap().modified().unwrap();
    let o = synth(&["--seed", "9"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--overwrite"), "{}", stderr(&o));
    assert_eq!(std::fs::metadata(&inv).unwrap().modified().unwrap(), before, "the file was not touched");
    assert!(synth(&["--seed", "9", "--overwrite"]).status.success());
    // "backend: …" comes after the inputs are validated, not before a file-not-found error.
    let o = trri(&["run", "/nonexistent/inventory.parquet", "-o", outdir("nofile").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("inventory.parquet") && !stderr(&o).contains("backend:"), "{}", stderr(&o));
    // Every command is listed, the analysis commands included.
    let help = String::from_utf8_lossy(&trri(&["--help"]).stdout).into_owned();
    for c in ["bench", "merge", "rank", "compare", "truck-vs-car", "fleet", "report", "plot"] {
        assert!(help.contains(&format!("  {c} ")), "{c}: {help}");
    }
}

/// Issue 6.12: fleet files as README describes them — `speeds_kmh` optional
/// (80 km/h) or one number — TOML errors that keep their line breaks, and
/// sprung masses that fit each preset, recorded with the kN column.
#[test]
fn fleet_files_default_speed_single_speed_readable_errors_and_preset_masses() {
    let dir = outdir("fleet-conv");
    std::fs::create_dir_all(&dir).unwrap();
    let fleet = dir.join("fleet.toml");
    std::fs::write(
        &fleet,
        "[[vehicle]]\nname = \"car\"\npreset = \"golden_car\"\n\n[[vehicle]]\nname = \"truck\"\npreset = \"trri_truck\"\nspeeds_kmh = 60\n",
    )
    .unwrap();
    let res = dir.join("res");
    let o = trri(&["run", &fx("wide.parquet"), "--fleet", fleet.to_str().unwrap(), "-o", res.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = crate::common::ResultTable::read(&res.join("responses.parquet"));
    let (vehicle, speed) = (t.strings("vehicle"), t.f64s("speed_kmh"));
    let speeds_of = |name: &str| {
        let mut s: Vec<f64> = vehicle.iter().zip(&speed).filter(|(v, _)| v.as_deref() == Some(name)).map(|(_, s)| s.unwrap()).collect();
        s.dedup();
        s
    };
    assert_eq!(speeds_of("car"), vec![80.0], "no speeds_kmh: 80 km/h");
    assert_eq!(speeds_of("truck"), vec![60.0], "one number is one speed");
    // The kN column says which mass it used, and the numbers follow from it.
    let field = t.batch.schema().field_with_name("dyn_load_rms_kn").unwrap().clone();
    let masses: serde_json::Value = serde_json::from_str(&field.metadata()["sprung_mass_kg"]).unwrap();
    assert_eq!(masses["car"], 250.0);
    assert_eq!(masses["truck"], 4535.9);
    let (dlc, kn) = (t.f64s("dlc"), t.f64s("dyn_load_rms_kn"));
    for i in 0..vehicle.len() {
        if let (Some(d), Some(k)) = (dlc[i], kn[i]) {
            let (ms, mu) = if vehicle[i].as_deref() == Some("car") { (250.0, 0.15) } else { (4535.9, 0.146) };
            let want = ms * d * (1.0 + mu) * 9.80665 / 1000.0;
            assert!(crate::common::rel_diff(k, want, 1e-12) < 1e-9, "row {i}: {k} kN vs {want}");
        }
    }
    // A syntax error keeps TOML's line-and-caret message.
    std::fs::write(&fleet, "[[vehicle]]\nname = \"car\npreset = \"golden_car\"\n").unwrap();
    let o = trri(&["run", &fx("wide.parquet"), "--fleet", fleet.to_str().unwrap(), "-o", dir.join("res2").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("fleet.toml") && err.lines().count() >= 3 && err.contains('^'), "{err}");
}

/// Issue 6.4: a unit flag never overrides a unit that a file names. The
/// natural mixed import (an ERD in feet with a text file in metres, flags in
/// metres) was IRI 294 instead of 183 in/mi: now the contradiction is an
/// error naming the file; a file that names its units needs no flag; a CSV
/// header `elev_mm` with `--elev-unit in` is an error too.
#[test]
fn unit_flags_fill_in_and_never_override_what_a_file_names() {
    let dir = outdir("unit-precedence");
    std::fs::create_dir_all(&dir).unwrap();
    let erd = repo_path("datasets/real/basic.erd");
    let p1 = repo_path("datasets/real/profile_1.txt");
    let inv = dir.join("mixed.parquet");
    let o = trri(&[
        "import",
        erd.to_str().unwrap(),
        p1.to_str().unwrap(),
        "-o",
        inv.to_str().unwrap(),
        "--station-unit",
        "m",
        "--elev-unit",
        "m",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("basic.erd") && err.contains("'ft'") && err.contains("drop --"), "{err}");
    assert!(!inv.exists(), "nothing written");
    // Without the flags the ERD's own units are used (183 in/mi, as its header says).
    let erd_inv = dir.join("erd.parquet");
    let o = trri(&["import", erd.to_str().unwrap(), "-o", erd_inv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let res = dir.join("res");
    let o = trri(&["run", erd_inv.to_str().unwrap(), "-o", res.to_str().unwrap(), "--interval", "1609.344"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let iri = crate::common::ResultTable::read(&res.join("intervals.parquet")).f64s("iri_left_m_per_km")[0].unwrap() * 63.36;
    assert!((iri - 183.0).abs() <= 1.0, "{iri} in/mi");
    // A CSV header naming mm, and a flag saying in.
    let csv = dir.join("p.csv");
    std::fs::write(&csv, "station_m,elev_mm\n0,1\n0.25,2\n0.5,1.5\n").unwrap();
    let o = trri(&["import", csv.to_str().unwrap(), "-o", dir.join("p.parquet").to_str().unwrap(), "--elev-unit", "in"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("p.csv") && stderr(&o).contains("'mm'") && stderr(&o).contains("--elev-unit"), "{}", stderr(&o));
    // Both units missing: both named in one message.
    let bare = dir.join("bare.csv");
    std::fs::write(&bare, "0 1\n0.25 2\n0.5 1.5\n").unwrap();
    let o = trri(&["import", bare.to_str().unwrap(), "-o", dir.join("bare.parquet").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--station-unit") && stderr(&o).contains("--elev-unit"), "{}", stderr(&o));
}

/// Issue 6.8: `trri info` on a result file describes the results; a Parquet
/// file that is neither results nor an inventory is an error (exit 2); the
/// unit flags its messages recommend are accepted.
#[test]
fn info_describes_results_and_fails_on_what_it_cannot_use() {
    let dir = outdir("info-results");
    let o = trri(&["run", &fx("wide.parquet"), "-o", dir.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trri(&["info", dir.join("intervals.parquet").to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}", stderr(&o));
    let rows = crate::common::ResultTable::read(&dir.join("intervals.parquet")).batch.num_rows();
    assert!(text.contains("trri results (format_version 5") && text.contains(&format!("{rows} rows")), "{text}");
    assert!(text.contains("status: ok") && text.contains("iri_left_m_per_km") && text.contains("[m/km]"), "{text}");
    assert!(!text.contains("not an inventory"), "{text}");
    // A Parquet file that is neither: exit 2, saying so.
    let other = dir.join("other.parquet");
    let code = format!("import pyarrow as pa, pyarrow.parquet as pq\npq.write_table(pa.table({{'x': [1.0, 2.0]}}), '{}')", other.display());
    assert!(python(&["-c", &code]).status.success());
    let o = trri(&["info", other.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(stderr(&o).contains("not a result file of trri run, nor an inventory"), "{}", stderr(&o));
    // A text profile without units, described with the flags its message asks for.
    let bare = dir.join("bare.txt");
    std::fs::write(&bare, "0 1\n0.25 2\n0.5 1.5\n").unwrap();
    let o = trri(&["info", bare.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let o = trri(&["info", bare.to_str().unwrap(), "--elev-unit", "mm", "--station-unit", "m"]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).contains("3 samples"), "{}", stderr(&o));
}

/// Issue 6.10: every argument and option of every command has help text, and
/// each command an example.
#[test]
fn every_option_has_help_and_every_command_an_example() {
    for cmd in [
        "import",
        "run",
        "synth",
        "info",
        "transfer",
        "bench",
        "merge",
        "rank",
        "compare",
        "export hpms",
        "truck-vs-car",
        "fleet",
        "report",
        "plot",
    ] {
        let mut args: Vec<&str> = cmd.split(' ').collect();
        args.push("--help");
        let help = String::from_utf8_lossy(&trri(&args).stdout).into_owned();
        assert!(help.contains("Example: trri"), "{cmd}: no example\n{help}");
        // clap prints an option's help on its line, or on the next ones when long: a bare option line has nothing after it.
        let lines: Vec<&str> = help.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            let t = l.trim_start();
            // Option and argument lines; "- value: …" lines list allowed values.
            if (t.starts_with('-') || t.starts_with('<')) && !t.starts_with("- ") && !t.starts_with("-h, --help") && !t.starts_with("-V") {
                let rest = t.split_once("  ").map(|(_, r)| r.trim()).unwrap_or("");
                let next = lines.get(i + 1).map(|n| n.trim()).unwrap_or("");
                let next_is_help = !next.is_empty() && (!next.starts_with('-') || next.starts_with("- ")) && !next.starts_with('<');
                assert!(!rest.is_empty() || next_is_help, "{cmd}: '{t}' has no help text\n{help}");
            }
        }
    }
}

/// Issue 6.13: inventories with different passthrough columns run together in
/// one job; a run whose inventory lacks a column gets null there. One column
/// with two types is an error naming both files.
#[test]
fn inventories_with_different_passthrough_columns_run_in_one_job() {
    let dir = outdir("mixed-passthrough");
    std::fs::create_dir_all(&dir).unwrap();
    let (a, b, c) = (dir.join("a.parquet"), dir.join("b.parquet"), dir.join("c.parquet"));
    let code = format!(
        "import pyarrow as pa, pyarrow.parquet as pq, math\n\
         y = [0.002 * math.sin(0.3 * i) for i in range(2000)]\n\
         f = lambda: pa.field('left_elev', pa.list_(pa.float64()), metadata={{'unit': 'm'}})\n\
         pq.write_table(pa.table({{'run_id': ['a1'], 'route': ['R1'], 'dx_m': [0.1], 'left_elev': [y]}}, schema=pa.schema([('run_id', pa.string()), ('route', pa.string()), ('dx_m', pa.float64()), f()])), '{a}')\n\
         pq.write_table(pa.table({{'run_id': ['b1'], 'district': ['D7'], 'dx_m': [0.1], 'left_elev': [y]}}, schema=pa.schema([('run_id', pa.string()), ('district', pa.string()), ('dx_m', pa.float64()), f()])), '{b}')\n\
         pq.write_table(pa.table({{'run_id': ['c1'], 'route': [5], 'dx_m': [0.1], 'left_elev': [y]}}, schema=pa.schema([('run_id', pa.string()), ('route', pa.int64()), ('dx_m', pa.float64()), f()])), '{c}')\n",
        a = a.display(),
        b = b.display(),
        c = c.display()
    );
    let p = python(&["-c", &code]);
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let res = dir.join("res");
    let o = trri(&["run", a.to_str().unwrap(), b.to_str().unwrap(), "-o", res.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = crate::common::ResultTable::read(&res.join("intervals.parquet"));
    let (ids, route, district) = (t.strings("run_id"), t.strings("route"), t.strings("district"));
    for i in 0..ids.len() {
        match ids[i].as_deref() {
            Some("a1") => assert_eq!((route[i].as_deref(), district[i].as_deref()), (Some("R1"), None)),
            Some("b1") => assert_eq!((route[i].as_deref(), district[i].as_deref()), (None, Some("D7"))),
            other => panic!("unexpected run {other:?}"),
        }
    }
    assert!(ids.iter().any(|i| i.as_deref() == Some("b1")));
    let o = trri(&["run", a.to_str().unwrap(), c.to_str().unwrap(), "-o", dir.join("res2").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("c.parquet") && stderr(&o).contains("a.parquet") && stderr(&o).contains("'route'"), "{}", stderr(&o));
}

/// Issue 6.6 (and 6.3 on the run the issue names): the TxDOT .PRO file of a
/// Dynatest RSP is imported from what its header states (mil, LR, 3 in); its
/// 12.1 km in 0.1-mi rows tile the run, the 55.6 m tail in the last row; and
/// per-interval IRI equals the independent standard algorithm on its samples.
#[test]
fn txdot_pro_file_is_imported_from_its_header_and_every_metre_is_reported() {
    let dir = outdir("pro");
    std::fs::create_dir_all(&dir).unwrap();
    let src = repo_path("datasets/real/Test_Run1.PRO");
    let inv = dir.join("pro.parquet");
    let o = trri(&["import", src.to_str().unwrap(), "-o", inv.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let run = trri::io::profiles::pro::read_pro(&src).unwrap();
    let p = run.to_profile(None).unwrap();
    assert_eq!(p.len(), 159_131);
    assert!((p.dx - 0.0762).abs() < 1e-12, "3 in");
    // mil: the first row is -427, 15.
    assert!(
        (run.left.as_ref().unwrap()[0] + 427.0 * 2.54e-5).abs() < 1e-12 && (run.right.as_ref().unwrap()[0] - 15.0 * 2.54e-5).abs() < 1e-12
    );
    let res = dir.join("res");
    let o = trri(&["run", inv.to_str().unwrap(), "-o", res.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = crate::common::ResultTable::read(&res.join("intervals.parquet"));
    let (from, to) = (t.f64s("from_m"), t.f64s("to_m"));
    let end = p.end_station_m();
    assert!((to.last().unwrap().unwrap() - end).abs() < 1e-6);
    let last = to.last().unwrap().unwrap() - from.last().unwrap().unwrap();
    let tail = end - 75.0 * 160.9344;
    assert!((tail - 55.6).abs() < 0.1 && (last - (160.9344 + tail)).abs() < 1e-6, "tail {tail:.1} m, last row {last:.1} m");
    let bounds = crate::common::fixed_bounds(0.0, end, 160.9344);
    let want = crate::common::independent_iri(run.left.as_ref().unwrap(), p.dx, 0.0, &bounds);
    let got = t.f64s("iri_left_m_per_km");
    let mut worst: f64 = 0.0;
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        let e = crate::common::rel_diff(g.unwrap(), *w, 0.0);
        worst = worst.max(e);
        assert!(e < 1e-3, "interval {k}: {g:?} vs {w}");
    }
    eprintln!(
        "Test_Run1.PRO: {} rows, IRI left {:.2}–{:.2} m/km, worst rel. deviation from the independent IRI {worst:.1e}",
        got.len(),
        want.iter().cloned().fold(f64::INFINITY, f64::min),
        want.iter().cloned().fold(0.0, f64::max)
    );
    // What cannot be confirmed from a file is refused, saying what is unknown.
    let text = std::fs::read_to_string(&src).unwrap();
    let head: Vec<&str> = text.lines().take(8).collect();
    for (name, edit, needle) in [
        ("unit.PRO", head.join("\n").replace("Dynatest,mil,LR,3,i", "Dynatest,furlong,LR,3,i"), "elevation unit 'furlong' is unknown"),
        ("paths.PRO", head.join("\n").replace("Dynatest,mil,LR,3,i", "Dynatest,mil,LCR,3,i"), "path code 'LCR' is unknown"),
        ("flag.PRO", head.join("\n").replace("-414,21,0", "-414,21,7"), "the flag column"),
        ("comment.PRO", format!("{}\nComment inside\n-1,2,0\n", head.join("\n")), "line 9"),
    ] {
        let f = dir.join(name);
        std::fs::write(&f, edit).unwrap();
        let o = trri(&["import", f.to_str().unwrap(), "-o", dir.join("x.parquet").to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        assert!(stderr(&o).contains(name) && stderr(&o).contains(needle), "{name}: {}", stderr(&o));
    }
}

/// Issue 6.5: text import as users meet it — three columns (station, left,
/// right), semicolon-separated with decimal commas, left and right files of
/// one run, a long-layout CSV, a GPS line inside the data — each gives the
/// run or a message that says what is wrong, naming the line.
#[test]
fn text_import_reads_what_users_have_and_names_what_it_cannot() {
    let dir = outdir("text-import");
    std::fs::create_dir_all(&dir).unwrap();
    let rows = |f: &dyn Fn(f64) -> String| -> String { (0..200).map(|i| f(i as f64 * 0.25)).collect() };
    let import = |files: &[&Path], out: &str, extra: &[&str]| {
        let mut a: Vec<String> = vec!["import".into()];
        a.extend(files.iter().map(|f| f.display().to_string()));
        a.extend(["-o".to_string(), dir.join(out).display().to_string(), "--overwrite".to_string()]);
        a.extend(extra.iter().map(|s| s.to_string()));
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        trri(&a)
    };
    let info = |out: &str| String::from_utf8_lossy(&trri(&["info", dir.join(out).to_str().unwrap()]).stdout).into_owned();
    // station, left, right in one CSV.
    let three = dir.join("three.csv");
    std::fs::write(&three, format!("station_m,left_mm,right_mm\n{}", rows(&|x| format!("{x},{},{}\n", (x * 0.7).sin(), (x * 0.5).cos()))))
        .unwrap();
    let o = import(&[&three], "three.parquet", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = info("three.parquet");
    assert!(t.contains("1 runs (0 unusable)"), "{t}");
    let p = trri::io::profiles::text::read_text(&three, Default::default()).unwrap();
    assert!(p.left.is_some() && p.right.is_some() && (p.right.as_ref().unwrap()[0] - 0.001).abs() < 1e-12, "right = cos(0) mm");
    // Semicolons with decimal commas (a European spreadsheet's CSV).
    let semi = dir.join("semi.csv");
    std::fs::write(&semi, format!("station [m];elev [mm]\n{}", rows(&|x| format!("{};{}\n", x.to_string().replace('.', ","), "1,5"))))
        .unwrap();
    let o = import(&[&semi], "semi.parquet", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let p = trri::io::profiles::text::read_text(&semi, Default::default()).unwrap();
    assert!((p.left.as_ref().unwrap()[3] - 0.0015).abs() < 1e-12 && p.to_profile(None).unwrap().dx == 0.25);
    // Left and right files of one run.
    let (l, r) = (dir.join("sh130_left.txt"), dir.join("sh130_right.txt"));
    std::fs::write(&l, rows(&|x| format!("{x} {}\n", (x * 0.3).sin()))).unwrap();
    std::fs::write(&r, rows(&|x| format!("{x} {}\n", (x * 0.2).sin()))).unwrap();
    let o = import(&[&l, &r], "pair.parquet", &["--station-unit", "m", "--elev-unit", "mm"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let t = info("pair.parquet");
    assert!(t.contains("1 runs (0 unusable)"), "one run from two files: {t}");
    // A long-layout CSV: said so, with the way out.
    let long = dir.join("long.csv");
    std::fs::write(&long, "run_id,station_m,left_elev,right_elev\nA,0,1,1\nA,0.25,2,2\n").unwrap();
    let o = import(&[&long], "long.parquet", &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("long-layout") && stderr(&o).contains("Parquet inventory"), "{}", stderr(&o));
    // A GPS line inside the data is an error naming its line, not a sample.
    let gps = dir.join("gps.csv");
    let mut body = format!("station_m,elev_mm\n{}", rows(&|x| format!("{x},{}\n", x.sin())));
    body.insert_str(body.find("2.5,").unwrap(), "30.4000,-97.5809,637\n");
    std::fs::write(&gps, body).unwrap();
    let o = import(&[&gps], "gps.parquet", &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("gps.csv") && stderr(&o).contains("line 12") && stderr(&o).contains("not a sample"), "{}", stderr(&o));
}

/// Issue 6.14: a CSV segment table; its extra columns pass through to every
/// row of their segment (intervals and responses); rows whose run_id is in no
/// inventory are listed in a warning and counted in the summary.
#[test]
fn csv_segment_tables_pass_their_columns_through_and_report_unmatched_rows() {
    let dir = outdir("segments-csv");
    std::fs::create_dir_all(&dir).unwrap();
    let table = dir.join("segments.csv");
    std::fs::write(
        &table,
        "run_id,from_m,to_m,segment_id,surface,district\nrun-0,250,350,S2,chip seal,D7\nrun-0,0,200,S1,asphalt,D7\nrun-1,1100,1300,S3,concrete,D9\nghost-run,0,100,G1,asphalt,D1\nghost-run,100,200,G2,asphalt,D1\n",
    )
    .unwrap();
    let res = dir.join("res");
    let o = trri(&["run", &fx("wide.parquet"), "--segments", table.to_str().unwrap(), "-o", res.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("warning: 2 segment rows name run_ids that are in no inventory") && err.contains("ghost-run"), "{err}");
    assert!(err.contains("(2 segment rows unmatched)"), "the summary line counts them: {err}");
    let t = crate::common::ResultTable::read(&res.join("intervals.parquet"));
    let (ids, seg, surface, district) = (t.strings("run_id"), t.strings("segment_id"), t.strings("surface"), t.strings("district"));
    let row = |s: &str| (0..ids.len()).find(|&i| seg[i].as_deref() == Some(s)).unwrap_or_else(|| panic!("no segment {s}"));
    assert_eq!((surface[row("S1")].as_deref(), district[row("S1")].as_deref()), (Some("asphalt"), Some("D7")));
    assert_eq!(surface[row("S2")].as_deref(), Some("chip seal"));
    assert_eq!((ids[row("S3")].as_deref(), surface[row("S3")].as_deref()), (Some("run-1"), Some("concrete")));
    // A run with no segment row: null there.
    let none = (0..ids.len()).find(|&i| ids[i].as_deref() == Some("run-2")).expect("run-2 has a no_segments row");
    assert_eq!(surface[none], None);
    let r = crate::common::ResultTable::read(&res.join("responses.parquet"));
    let (rseg, rsurface) = (r.strings("segment_id"), r.strings("surface"));
    assert!(!rseg.is_empty());
    for (s, v) in rseg.iter().zip(&rsurface) {
        let want = match s.as_deref() {
            Some("S1") => "asphalt",
            Some("S2") => "chip seal",
            Some("S3") => "concrete",
            other => panic!("response row of segment {other:?}"),
        };
        assert_eq!(v.as_deref(), Some(want));
    }
}

/// Issue 6.13: `--dx` far coarser than the measured spacing warns (the demo
/// network is measured at 0.1 m).
#[test]
fn a_dx_far_coarser_than_measured_warns() {
    let out = outdir("coarse-vs-measured");
    let o = trri(&["run", repo_path("datasets/demo-network.parquet").to_str().unwrap(), "--dx", "0.5", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("more than 4× the measured spacing of 8 runs") && err.contains("0.1 m"), "{err}");
    let out2 = outdir("fine-vs-measured");
    let o = trri(&["run", repo_path("datasets/demo-network.parquet").to_str().unwrap(), "--dx", "0.2", "-o", out2.to_str().unwrap()]);
    assert!(o.status.success() && !stderr(&o).contains("measured spacing"), "{}", stderr(&o));
}

/// Issue 10 (fleet sweeps): a parameter and speed sweep expands to every
/// combination, each variant named after what varies, with its parameters in
/// `trri.config` to join back on; bad sweeps are errors naming the key.
#[test]
fn fleet_sweeps_expand_to_named_variants_that_join_back_to_their_parameters() {
    let dir = outdir("sweep");
    std::fs::create_dir_all(&dir).unwrap();
    let fleet = dir.join("sweep.toml");
    std::fs::write(
        &fleet,
        "[[vehicle]]\nname = \"truck\"\nk1 = { from = 300, to = 900, steps = 4 }\nk2 = 118\nc = { from = 4, to = 6, steps = 2 }\nmu = 0.146\nms_kg = 4536\n\
         speeds_kmh = { from = 60, to = 100, steps = 3 }\n\n[[vehicle]]\nname = \"car\"\npreset = \"golden_car\"\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--fleet", fleet.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let code = format!(
        "import json, pyarrow.parquet as pq\nt = pq.read_table('{0}/responses.parquet')\ncfg = json.loads(t.schema.metadata[b'trri.config'])\n\
         names = sorted(set(t.column('vehicle').to_pylist()))\nprint(len(names), len(cfg['fleet']))\n\
         p = {{(e['name'], e['speed_kmh']): e for e in cfg['fleet']}}\ne = p[('truck/k1=500,c=6', 80.0)]\nprint(e['k1'], e['c'], e['k2'])\n\
         import pyarrow.compute as pc\nprint(pc.sum(pc.equal(t['vehicle'], 'truck/k1=700,c=4')).as_py())",
        out.display()
    );
    let p = python(&["-c", &code]);
    let text = String::from_utf8_lossy(&p.stdout).into_owned();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let lines: Vec<&str> = text.lines().collect();
    // 4 k1 × 2 c = 8 truck variants and the car: 9 names; 8 × 3 speeds + 1 = 25 entries.
    assert_eq!(lines[0], "9 25", "{text}");
    assert_eq!(lines[1], "500.0 6.0 118.0", "{text}");
    // One variant at 3 speeds: rows = 3 × (its intervals × paths) = 3 × the car's rows.
    let car_rows: usize = {
        let q = python(&["-c", &format!("import pyarrow.parquet as pq, pyarrow.compute as pc\nt = pq.read_table('{}/responses.parquet')\nprint(pc.sum(pc.equal(t['vehicle'], 'car')).as_py())", out.display())]);
        String::from_utf8_lossy(&q.stdout).trim().parse().unwrap()
    };
    assert_eq!(lines[2].parse::<usize>().unwrap(), 3 * car_rows, "{text}");
    for (bad, needle) in [
        ("k1 = { from = 300, to = 900, steps = 0 }", "steps = 0"),
        ("k1 = { from = 300, to = 900, steps = 1 }", "steps ≥ 2"),
        ("k1 = { from = 300, to = 900, step = 3 }", "k1"),
        ("k1 = { from = 1, to = 2, steps = 100000 }", "100000 fleet entries"),
        ("k1 = { from = -100, to = 900, steps = 3 }", "k1"),
    ] {
        let f = dir.join("bad.toml");
        std::fs::write(&f, format!("[[vehicle]]\nname = \"t\"\n{bad}\nk2 = 118\nc = 4.7\nmu = 0.146\nspeeds_kmh = [60, 80]\n")).unwrap();
        let o = trri(&["run", &fx("wide.parquet"), "-o", dir.join("bad-out").to_str().unwrap(), "--fleet", f.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{bad}: {}", stderr(&o));
        assert!(!dir.join("bad-out").exists());
    }
}

/// Issue 10 (variants tables): a CSV or Parquet table with one fleet entry
/// per row gives the very results of the TOML fleet it spells out, names and
/// parameters included; a bad row is an error naming its line.
#[test]
fn fleet_variants_tables_in_csv_and_parquet_give_the_results_of_the_same_toml_fleet() {
    let dir = outdir("variants-table");
    std::fs::create_dir_all(&dir).unwrap();
    let toml = dir.join("fleet.toml");
    std::fs::write(
        &toml,
        "[[vehicle]]\nname = \"truck\"\nk1 = { from = 300, to = 900, steps = 2 }\nk2 = 118\nc = 4.7\nmu = 0.146\nms_kg = 4536\n\
         speeds_kmh = [60, 100]\n\n[[vehicle]]\nname = \"car\"\npreset = \"golden_car\"\n",
    )
    .unwrap();
    let csv = dir.join("variants.csv");
    std::fs::write(
        &csv,
        "name,preset,k1,k2,c,mu,ms_kg,speed_kmh\ntruck/k1=300,,300,118,4.7,0.146,4536,60\ntruck/k1=300,,300,118,4.7,0.146,4536,100\n\
         truck/k1=900,,900,118,4.7,0.146,4536,60\ntruck/k1=900,,900,118,4.7,0.146,4536,100\ncar,golden_car,,,,,,\n",
    )
    .unwrap();
    let parquet = dir.join("variants.parquet");
    let p = python(&[
        "-c",
        &format!(
            "import pyarrow.csv as c, pyarrow.parquet as pq\npq.write_table(c.read_csv('{}'), '{}')",
            csv.display(),
            parquet.display()
        ),
    ]);
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let outs: Vec<PathBuf> = ["toml", "csv", "parquet"].iter().map(|k| dir.join(format!("out-{k}"))).collect();
    for (fleet, out) in [&toml, &csv, &parquet].into_iter().zip(&outs) {
        let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--fleet", fleet.to_str().unwrap()]);
        assert!(o.status.success(), "{}: {}", fleet.display(), stderr(&o));
    }
    // Same rows, and the same fleet records (names, parameters, speeds) in trri.config.
    let code = format!(
        "import json, pyarrow.parquet as pq\nts = [pq.read_table(d + '/responses.parquet') for d in {:?}]\n\
         cfg = [json.loads(t.schema.metadata[b'trri.config'])['fleet'] for t in ts]\n\
         print(ts[0].num_rows, all(t.replace_schema_metadata(None).equals(ts[0].replace_schema_metadata(None)) for t in ts), cfg[1] == cfg[0] == cfg[2])",
        outs.iter().map(|o| o.display().to_string()).collect::<Vec<_>>()
    );
    let p = python(&["-c", &code]);
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let text = String::from_utf8_lossy(&p.stdout).into_owned();
    let fields: Vec<&str> = text.split_whitespace().collect();
    assert!(fields[0].parse::<usize>().unwrap() > 0 && fields[1..] == ["True", "True"], "{text}");
    // A row that gives one name two sets of parameters is refused, naming its line; nothing is written.
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "name,k1,k2,c,mu\nt,600,118,4.7,0.146\nt,650,118,4.7,0.146\n").unwrap();
    let out = dir.join("bad-out");
    let o = trri(&["run", &fx("wide.parquet"), "-o", out.to_str().unwrap(), "--fleet", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("bad.csv: line 3 ('t'): gives other parameters than line 2"), "{}", stderr(&o));
    assert!(!out.exists());
}

/// A kernel build forced by TRRI_ISA that names no build, or one the CPU
/// cannot run, stops the job before anything is written (it once fell back
/// to the CPU's best build without a word; `parse_request`'s doc test has the
/// build a CPU cannot run).
#[test]
fn an_unknown_or_unrunnable_kernel_build_is_refused_by_name() {
    let out = outdir("isa-override");
    let run = |value: &str| {
        Command::new(env!("CARGO_BIN_EXE_trri"))
            .args(["run", &fx("long.parquet"), "-o", out.to_str().unwrap(), "--interval", "50", "--backend", "cpu"])
            .env("TRRI_ISA", value)
            .output()
            .unwrap()
    };
    let o = run("avx-2");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("TRRI_ISA") && stderr(&o).contains("portable, avx2 or avx512"), "{}", stderr(&o));
    assert!(!out.exists(), "nothing written");
    // The portable build runs on every CPU.
    let o = run("portable");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("Portable"), "the backend line names the build: {}", stderr(&o));
}
