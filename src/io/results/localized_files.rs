//! The optional files of a result set written under `--continuous` (SPEC
//! §8): `continuous.parquet`, the continuous IRI at every station of every
//! run, and `localized.parquet`, one row per area of localized roughness.
//! Keyed like the other files (run_id, the passthrough columns), with the
//! route measure of both window edges where the runs have one.

use std::collections::HashMap;
use std::fs::File;
use std::path::PathBuf;
use std::sync::Arc;

use arrow_array::types::Int32Type;
use arrow_array::{Array, ArrayRef, DictionaryArray, Float64Array, Int32Array, RecordBatch, StringArray, UInt32Array};
use arrow_schema::{DataType, Field, FieldRef, Schema, SchemaRef};

use super::encoding::{writer_properties, MAX_ROW_GROUP_ROWS};
use super::job_columns::RunMilepost;
use super::publish::SetFile;
use super::{out_err, OutputError, CONFIG_KEY};
pub use super::{CONTINUOUS_FILE, LOCALIZED_FILE};
use crate::indices::localized::Localized;
use crate::io::plumbing::column_writer::ParallelWriter;
use crate::io::plumbing::dict_column::dictionary_of_utf8;

pub(super) fn field(name: &str, ty: DataType, nullable: bool, unit: Option<&str>, description: &str) -> Field {
    let mut meta = HashMap::from([("description".to_string(), description.to_string())]);
    if let Some(u) = unit {
        meta.insert("unit".to_string(), u.to_string());
    }
    Field::new(name, ty, nullable).with_metadata(meta)
}

/// How an optional file is encoded (by the job, and by `trri merge`): as
/// the others, but stations and values are all distinct, so numbers get no
/// dictionary.
pub(crate) fn properties_of(fields: &[Field]) -> parquet::file::properties::WriterProperties {
    let mut props = writer_properties(fields).into_builder();
    for f in fields.iter().filter(|f| f.data_type().is_numeric()) {
        props = props.set_column_dictionary_enabled(parquet::schema::types::ColumnPath::from(f.name().as_str()), false);
    }
    props.build()
}

/// One optional file being written.
pub(super) struct OptionalPart {
    name: &'static str,
    /// The file in the set being staged.
    pub(super) path: PathBuf,
    writer: Option<ParallelWriter>,
    /// As readers see it (strings as utf8), and as it is written (strings as dictionaries: hashed once per row group).
    schema: SchemaRef,
    write_schema: SchemaRef,
    rows: u64,
}

/// A string column of `n` rows of one value (a run's id or passthrough string): one dictionary entry.
pub(super) fn repeated_text(value: Option<&str>, n: usize) -> ArrayRef {
    let keys = Int32Array::from(vec![value.map(|_| 0); n]);
    let values: ArrayRef = Arc::new(StringArray::from(vec![value.unwrap_or("")]));
    Arc::new(DictionaryArray::<Int32Type>::try_new(keys, values).expect("keys index the one value"))
}

/// A short string column as a dictionary.
pub(super) fn text<'a>(values: impl Iterator<Item = Option<&'a str>>) -> ArrayRef {
    Arc::new(values.collect::<DictionaryArray<Int32Type>>())
}

/// A run's passthrough value (one row) repeated `n` times.
pub(super) fn repeat_value(a: &ArrayRef, n: usize, file: &std::path::Path) -> Result<ArrayRef, OutputError> {
    if let Some(s) = a.as_any().downcast_ref::<StringArray>() {
        return Ok(repeated_text(s.is_valid(0).then(|| s.value(0)), n));
    }
    arrow_select::take::take(a.as_ref(), &UInt32Array::from(vec![0u32; n]), None).map_err(|e| out_err(file, e.to_string()))
}

impl OptionalPart {
    pub(super) fn open(staging: &super::publish::Staging, name: &'static str, fields: Vec<Field>) -> Result<Self, OutputError> {
        let path = staging.path(name);
        let file = File::create(&path).map_err(|e| out_err(&path, format!("cannot write in the output directory: {e}")))?;
        let props = properties_of(&fields);
        let write_fields: Vec<Field> = fields
            .iter()
            .map(|f| if *f.data_type() == DataType::Utf8 { f.clone().with_data_type(dictionary_of_utf8()) } else { f.clone() })
            .collect();
        let schema = Arc::new(Schema::new(fields));
        let write_schema = Arc::new(Schema::new(write_fields));
        let writer =
            ParallelWriter::try_new(file, write_schema.clone(), props, MAX_ROW_GROUP_ROWS).map_err(|e| out_err(&path, e.to_string()))?;
        Ok(OptionalPart { name, path, writer: Some(writer), schema, write_schema, rows: 0 })
    }

    pub(super) fn write(&mut self, columns: Vec<ArrayRef>) -> Result<(), OutputError> {
        let batch = RecordBatch::try_new(self.write_schema.clone(), columns).map_err(|e| out_err(&self.path, e.to_string()))?;
        self.rows += batch.num_rows() as u64;
        self.writer.as_mut().expect("open until finish").write(&batch).map_err(|e| out_err(&self.path, e.to_string()))
    }

    /// Closes the file with the job's configuration in its footer and schema (its pages checksummed as written).
    pub(super) fn finish(&mut self, config_json: &str) -> Result<SetFile, OutputError> {
        let w = self.writer.take().expect("open until finish");
        let written =
            w.close_with(&self.schema, CONFIG_KEY, config_json).map_err(|e| out_err(&self.path, format!("cannot finish the file: {e}")))?;
        Ok(SetFile { name: self.name, rows: self.rows, written })
    }
}

/// Writer of the optional files of a job: `continuous.parquet` under
/// `--continuous`, `localized.parquet` under it or `--hotspots`.
pub struct LocalizedSink {
    continuous: Option<OptionalPart>,
    localized: OptionalPart,
    milepost: bool,
}

impl LocalizedSink {
    /// Opens the files (`continuous`: the continuous IRI's too); `milepost_unit`: the runs' `start_mp` unit (adds `from_mp`/`to_mp`).
    pub fn create(
        staging: &super::publish::Staging,
        passthrough: &[FieldRef],
        milepost_unit: Option<&str>,
        continuous: bool,
    ) -> Result<Self, OutputError> {
        let head = || {
            let mut f = vec![field("run_id", DataType::Utf8, false, None, "the run's id")];
            f.extend(passthrough.iter().map(|p| p.as_ref().clone()));
            f
        };
        let mp = |f: &mut Vec<Field>| {
            if let Some(u) = milepost_unit {
                f.push(field("from_mp", DataType::Float64, true, Some(u), "route measure of the window's (area's) start"));
                f.push(field("to_mp", DataType::Float64, true, Some(u), "route measure of the window's (area's) end"));
            }
        };
        let mut c = head();
        c.push(field("station_m", DataType::Float64, false, Some("m"), "station of the window's centre"));
        mp(&mut c);
        for (name, what) in [("iri_left_m_per_km", "left wheel path"), ("iri_right_m_per_km", "right wheel path")] {
            c.push(field(
                name,
                DataType::Float64,
                true,
                Some("m/km"),
                &format!("continuous IRI of the {what} over the base (null: a dropout in the window)"),
            ));
        }
        c.push(field("mri_m_per_km", DataType::Float64, true, Some("m/km"), "continuous MRI: the mean of both paths' continuous IRI"));
        let mut l = head();
        l.push(field("area_index", DataType::UInt32, false, None, "the area's number within the run and metric"));
        l.push(field(
            "metric",
            DataType::Utf8,
            false,
            None,
            "what exceeds the limit: mri, iri_left, iri_right (continuous IRI); dlc, lift_off (a truck hot spot)",
        ));
        l.push(field("wheel_path", DataType::Utf8, false, None, "left, right, or both (MRI)"));
        l.push(field("vehicle", DataType::Utf8, true, None, "the fleet entry of a truck hot spot (null: the IRI's car)"));
        l.push(field("speed_kmh", DataType::Float64, true, Some("km/h"), "the fleet entry's speed (null: the IRI's 80 km/h)"));
        l.push(field("from_m", DataType::Float64, false, Some("m"), "window edge of the area's first exceeding station"));
        l.push(field("to_m", DataType::Float64, false, Some("m"), "window edge of the area's last exceeding station"));
        mp(&mut l);
        l.push(field("length_m", DataType::Float64, false, Some("m"), "to_m − from_m"));
        l.push(field("peak_station_m", DataType::Float64, false, Some("m"), "station of the highest continuous value"));
        // One column for every metric: its unit is the metric's.
        l.push(field(
            "peak_value",
            DataType::Float64,
            false,
            None,
            "the highest continuous value in the area: m/km for mri and iri_*, per static tyre load for dlc and lift_off",
        ));
        l.push(field(
            "mean_value",
            DataType::Float64,
            false,
            None,
            "mean of the continuous values from the first to the last exceeding station (the unit of peak_value)",
        ));
        l.push(field(
            "peak_tyre_force_ratio",
            DataType::Float64,
            true,
            None,
            "a truck hot spot's highest tyre force in the area, per static tyre load (1: static; null: an IRI area)",
        ));
        l.push(field(
            "peak_tyre_force_kn",
            DataType::Float64,
            true,
            Some("kN"),
            "a truck hot spot's highest tyre force in the area (the fleet entry's ms_kg × (1 + mu) × g × the ratio)",
        ));
        Ok(LocalizedSink {
            continuous: if continuous { Some(OptionalPart::open(staging, CONTINUOUS_FILE, c)?) } else { None },
            localized: OptionalPart::open(staging, LOCALIZED_FILE, l)?,
            milepost: milepost_unit.is_some(),
        })
    }

    /// Appends one run's stations and areas.
    pub fn write_run(
        &mut self,
        run_id: &str,
        passthrough: &[ArrayRef],
        loc: &Localized,
        base_m: f64,
        milepost: Option<&RunMilepost>,
        fleet: &[crate::model::FleetEntry],
    ) -> Result<(), OutputError> {
        let path = self.localized.path.clone();
        let repeat = |a: &ArrayRef, n: usize| repeat_value(a, n, &path);
        let with_mp = self.milepost;
        let mps = |from: &[f64], to: &[f64]| -> Vec<ArrayRef> {
            if !with_mp {
                return Vec::new();
            }
            let at =
                |x: &[f64]| -> ArrayRef { Arc::new(Float64Array::from(x.iter().map(|&s| milepost.map(|m| m.at(s))).collect::<Vec<_>>())) };
            vec![at(from), at(to)]
        };
        let t = &loc.trace;
        let n = t.station_m.len();
        if let (true, Some(part)) = (n > 0, self.continuous.as_mut()) {
            let mut cols: Vec<ArrayRef> = vec![repeated_text(Some(run_id), n)];
            for a in passthrough {
                cols.push(repeat(a, n)?);
            }
            cols.push(Arc::new(Float64Array::from(t.station_m.clone())));
            let from: Vec<f64> = t.station_m.iter().map(|s| s - 0.5 * base_m).collect();
            let to: Vec<f64> = t.station_m.iter().map(|s| s + 0.5 * base_m).collect();
            cols.extend(mps(&from, &to));
            for v in [&t.iri_left, &t.iri_right, &t.mri] {
                cols.push(Arc::new(Float64Array::from(v.clone())));
            }
            part.write(cols)?;
        }
        let a = &loc.areas;
        if !a.is_empty() {
            let m = a.len();
            let mut cols: Vec<ArrayRef> = vec![repeated_text(Some(run_id), m)];
            for p in passthrough {
                cols.push(repeat(p, m)?);
            }
            let mut index = Vec::with_capacity(m);
            for (k, area) in a.iter().enumerate() {
                index.push(a[..k].iter().filter(|b| b.metric == area.metric).count() as u32);
            }
            cols.push(Arc::new(UInt32Array::from(index)));
            cols.push(text(a.iter().map(|x| Some(x.metric))));
            cols.push(text(a.iter().map(|x| Some(x.wheel_path))));
            let entry = |x: &crate::indices::localized::Area| x.fleet_entry.and_then(|e| fleet.get(e));
            cols.push(text(a.iter().map(|x| entry(x).map(|e| e.vehicle.name.as_str()))));
            cols.push(Arc::new(Float64Array::from(a.iter().map(|x| entry(x).map(|e| e.speed_kmh)).collect::<Vec<_>>())));
            let (from, to): (Vec<f64>, Vec<f64>) = a.iter().map(|x| (x.from_m, x.to_m)).unzip();
            cols.push(Arc::new(Float64Array::from(from.clone())));
            cols.push(Arc::new(Float64Array::from(to.clone())));
            cols.extend(mps(&from, &to));
            type Of = fn(&crate::indices::localized::Area) -> f64;
            let values: [Of; 4] = [|x| x.length_m(), |x| x.peak_station_m, |x| x.peak_value, |x| x.mean_value];
            for f in values {
                cols.push(Arc::new(Float64Array::from(a.iter().map(f).collect::<Vec<_>>())));
            }
            cols.push(Arc::new(Float64Array::from(a.iter().map(|x| x.peak_tyre_force).collect::<Vec<_>>())));
            let kn = |x: &crate::indices::localized::Area| {
                let v = &entry(x)?.vehicle;
                Some(v.ms_kg * v.static_load() * x.peak_tyre_force? / 1000.0)
            };
            cols.push(Arc::new(Float64Array::from(a.iter().map(kn).collect::<Vec<_>>())));
            self.localized.write(cols)?;
        }
        Ok(())
    }

    /// Closes the files; their names and rows for the set's manifest.
    pub fn finish(mut self, config_json: &str) -> Result<Vec<SetFile>, OutputError> {
        let mut out = Vec::new();
        if let Some(c) = self.continuous.as_mut() {
            out.push(c.finish(config_json)?);
        }
        out.push(self.localized.finish(config_json)?);
        Ok(out)
    }
}
