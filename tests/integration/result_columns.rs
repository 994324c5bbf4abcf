//! The writer takes every column's value from the result by the column table,
//! never by position: rows whose every value is distinct are written and each
//! column is read back by its name (issue 19). Swapping two columns of the
//! table, or two accessors, fails here. The expected values are spelled out
//! below from the result rows' fields, not from the table.

use std::collections::HashMap;
use std::path::Path;

use arrow_array::{Array, Float64Array, RecordBatch, StringArray, UInt32Array};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use trri::indices::{IntervalResult, IntervalStatus, MissingIndex, PathKind, ResponseRow, ResponseStatus, RunResult};
use trri::io::results::{ResultSink, RunOutcome, SinkColumns};
use trri::model::{FleetEntry, Vehicle};

const BASES_M: [f64; 3] = [0.1524, 1.2192, 4.8768];
const TAGS: [&str; 3] = ["6in", "4ft", "16ft"];

fn read(path: &Path) -> RecordBatch {
    let file = std::fs::File::open(path).unwrap();
    let reader = ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap();
    let batches: Vec<RecordBatch> = reader.map(Result::unwrap).collect();
    arrow_select::concat::concat_batches(&batches[0].schema(), &batches).unwrap()
}

fn numbers(b: &RecordBatch, name: &str) -> Vec<Option<f64>> {
    let c = b.column_by_name(name).unwrap_or_else(|| panic!("no column {name}"));
    let c = c.as_any().downcast_ref::<Float64Array>().unwrap_or_else(|| panic!("{name} is not f64"));
    (0..c.len()).map(|i| c.is_valid(i).then(|| c.value(i))).collect()
}

fn strings(b: &RecordBatch, name: &str) -> Vec<Option<String>> {
    let c = b.column_by_name(name).unwrap_or_else(|| panic!("no column {name}"));
    let c = arrow_cast_utf8(c.as_ref());
    (0..c.len()).map(|i| c.is_valid(i).then(|| c.value(i).to_string())).collect()
}

fn arrow_cast_utf8(a: &dyn Array) -> StringArray {
    a.as_any().downcast_ref::<StringArray>().cloned().unwrap_or_else(|| panic!("a string column reads back as {}", a.data_type()))
}

/// Interval `k`'s values: each field its own number (k·1000 + field).
fn interval(k: usize) -> IntervalResult {
    let v = |field: usize| Some((k * 1000 + field) as f64);
    IntervalResult {
        from_m: (k * 1000 + 1) as f64,
        to_m: (k * 1000 + 2) as f64,
        valid_fraction: (k * 1000 + 3) as f64,
        status: if k == 0 { IntervalStatus::Ok } else { IntervalStatus::Partial(vec![MissingIndex::RmsvaShort]) },
        flags: if k == 0 { "single_path".into() } else { "lead_in_short,trri_interpolated".into() },
        iri_left: v(4),
        iri_right: v(5),
        mri: v(6),
        hri: v(7),
        trri: v(8),
        trri_td: v(9),
        rmsva: (0..3).map(|b| [v(10 + 2 * b), v(11 + 2 * b)]).collect(),
        mava: (0..3).map(|b| [v(20 + 2 * b), v(21 + 2 * b)]).collect(),
        iso_gd_n0: v(30),
        iso_class: Some(if k == 0 { "B" } else { "D" }),
    }
}

/// Response row `k`: each metric its own number (k·1000 + 100 + metric).
fn response(k: usize, interval: usize, fleet: usize, path: PathKind) -> ResponseRow {
    let v = |m: usize| Some((k * 1000 + 100 + m) as f64);
    ResponseRow {
        interval,
        fleet,
        path,
        ars_m_per_km: v(1),
        arv_m_s: v(2),
        stroke_rate_rms_m_s: v(3),
        accel_rms: v(4),
        accel_wk_rms: None,
        vdv: None,
        accel_peak: v(5),
        dlc: v(6),
        dyn_load_rms_kn: v(7),
        road_stress_factor: v(8),
        status: if k == 2 { ResponseStatus::NoData } else { ResponseStatus::Ok },
        flags: if k == 1 { "time,wheel_lift_off" } else { "time" },
    }
}

#[test]
fn every_result_column_reads_back_by_name() {
    let dir = crate::common::scratch().join(format!("trri-result-columns-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let car = Vehicle { name: "car_b".into(), ..Vehicle::golden_car() };
    let fleet = vec![FleetEntry { vehicle: Vehicle::trri_truck(), speed_kmh: 71.0 }, FleetEntry { vehicle: car, speed_kmh: 83.0 }];
    let responses = vec![response(0, 0, 0, PathKind::Left), response(1, 1, 1, PathKind::Right), response(2, 1, 0, PathKind::Mean)];
    let result = RunResult {
        intervals: vec![interval(0), interval(1)],
        responses,
        rmsva_bases_used_m: BASES_M.to_vec(),
        samples: 10,
        localized: None,
        spectra: Vec::new(),
    };
    let mut sink = ResultSink::create(
        &dir,
        false,
        &SinkColumns {
            passthrough: &[],
            segments: false,
            segment_extra: &[],
            rmsva_bases_m: &BASES_M,
            fleet: &fleet,
            milepost_unit: None,
            continuous_base_m: None,
            hotspots: false,
            indices: Default::default(),
            psd: None,
        },
    )
    .unwrap();
    let outcome = RunOutcome::Computed { result, dx_m: 0.0625, segment_ids: None, with_intervals: true, milepost: None };
    sink.write_run("R1", &[], None, &outcome, &fleet).unwrap();
    sink.write_run("R2", &[], None, &RunOutcome::NoIntervals { status: "failed: no samples".into() }, &fleet).unwrap();
    sink.finish("{}", false).unwrap();

    // intervals.parquet: two interval rows of R1, one status row of R2.
    let iv = read(&dir.join("intervals.parquet"));
    assert_eq!(iv.num_rows(), 3);
    let mut expect: HashMap<String, [Option<f64>; 2]> = HashMap::new();
    let at = |field: usize| [Some(field as f64), Some((1000 + field) as f64)];
    for (name, field) in [
        ("from_m", 1),
        ("to_m", 2),
        ("valid_fraction", 3),
        ("iri_left_m_per_km", 4),
        ("iri_right_m_per_km", 5),
        ("mri_m_per_km", 6),
        ("hri_m_per_km", 7),
        ("trri_m_s2", 8),
        ("trri_td_m_s2", 9),
        ("iso8608_gd_n0_m3", 30),
    ] {
        expect.insert(name.into(), at(field));
    }
    for (b, tag) in TAGS.iter().enumerate() {
        for (side, side_name) in ["left", "right"].iter().enumerate() {
            expect.insert(format!("rmsva_{tag}_{side_name}_per_m"), at(10 + 2 * b + side));
            expect.insert(format!("mava_{tag}_{side_name}_per_m"), at(20 + 2 * b + side));
        }
    }
    expect.insert("dx_m".into(), [Some(0.0625), Some(0.0625)]);
    let float_columns: Vec<String> =
        iv.schema().fields().iter().filter(|f| f.data_type() == &arrow_schema::DataType::Float64).map(|f| f.name().clone()).collect();
    assert_eq!(float_columns.len(), expect.len(), "every number column of intervals.parquet is checked: {float_columns:?}");
    for (name, want) in &expect {
        let got = numbers(&iv, name);
        assert_eq!(&got[..2], want, "intervals.parquet column {name}");
        assert_eq!(got[2], None, "the failed run's row has no {name}");
    }
    assert_eq!(strings(&iv, "run_id"), [Some("R1".into()), Some("R1".into()), Some("R2".into())]);
    assert_eq!(strings(&iv, "status"), [Some("ok".into()), Some("partial: rmsva_short".into()), Some("failed: no samples".into())]);
    assert_eq!(strings(&iv, "flags"), [Some("single_path".into()), Some("lead_in_short,trri_interpolated".into()), None]);
    assert_eq!(strings(&iv, "iso8608_class"), [Some("B".into()), Some("D".into()), None]);
    let index = iv.column_by_name("interval_index").unwrap().as_any().downcast_ref::<UInt32Array>().unwrap().clone();
    assert_eq!((0..3).map(|i| index.is_valid(i).then(|| index.value(i))).collect::<Vec<_>>(), [Some(0), Some(1), None]);

    // responses.parquet: three rows of R1, each metric its own number, keyed by interval.
    let rs = read(&dir.join("responses.parquet"));
    assert_eq!(rs.num_rows(), 3);
    for (name, metric) in [
        ("ars_m_per_km", 1),
        ("arv_m_s", 2),
        ("stroke_rate_rms_m_s", 3),
        ("accel_rms_m_s2", 4),
        ("accel_peak_m_s2", 5),
        ("dlc", 6),
        ("dyn_load_rms_kn", 7),
        ("road_stress_factor", 8),
    ] {
        let want: Vec<Option<f64>> = (0..3).map(|k| Some((k * 1000 + 100 + metric) as f64)).collect();
        assert_eq!(numbers(&rs, name), want, "responses.parquet column {name}");
    }
    assert_eq!(numbers(&rs, "from_m"), [Some(1.0), Some(1001.0), Some(1001.0)], "a response row's interval start");
    assert_eq!(numbers(&rs, "to_m"), [Some(2.0), Some(1002.0), Some(1002.0)], "a response row's interval end");
    assert_eq!(numbers(&rs, "speed_kmh"), [Some(71.0), Some(83.0), Some(71.0)]);
    assert_eq!(strings(&rs, "vehicle"), [Some("trri_truck".into()), Some("car_b".into()), Some("trri_truck".into())]);
    assert_eq!(strings(&rs, "wheel_path"), [Some("left".into()), Some("right".into()), Some("mean".into())]);
    assert_eq!(strings(&rs, "status"), [Some("ok".into()), Some("ok".into()), Some("no_data".into())]);
    assert_eq!(strings(&rs, "flags"), [Some("time".into()), Some("time,wheel_lift_off".into()), Some("time".into())]);
    let _ = std::fs::remove_dir_all(&dir);
}
