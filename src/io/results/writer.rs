//! The writer of a result set's files (SPEC §8): `intervals.parquet` and `responses.parquet`,
//! zstd-compressed and dictionary-encoded, a `unit` in each numeric field's
//! metadata and the job configuration as JSON under `trri.config`, page
//! CRC32s in every page header. Rows stream to the files in row groups as
//! runs finish; the pair is published as one set ([`crate::io::results::publish`]).

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, StringBuilder, UInt32Builder};
use arrow_array::{ArrayRef, RecordBatch, UInt32Array};
use arrow_schema::{DataType, Field, FieldRef, Schema, SchemaRef};

pub use super::job_columns::{base_tag, metres_per_mp_unit, passthrough_fields, RunMilepost, START_MP};
use super::publish::SetFile;
use super::schema::{self, IntervalRow, ResponseView, ResultColumn, Value};
use super::{out_err, OutputError, CONFIG_KEY, INTERVALS_FILE, RESPONSES_FILE};
use crate::indices::{ResponseRow, RunResult};
use crate::io::plumbing::dict_column::{dictionary_of_utf8, DictColumn};
use crate::model::FleetEntry;

pub(crate) use super::encoding::{writer_properties, MAX_ROW_GROUP_ROWS};

/// Rows buffered before a record batch is written. 16 k, not 64 k: the
/// builders and Arrow's levels of a batch are the writer's working memory,
/// and each fresh page of it a page fault (the fleet-only spectral job's
/// peak 0.19 → 0.17 GB, the season's 0.21 → 0.19 GB; the same values).
const FLUSH_ROWS: usize = 16_384;

/// The Arrow field of a column of the table: its `unit` and `description` in the field's metadata.
fn field_of(c: &schema::ResultColumn) -> Field {
    let t = match c.ty {
        schema::ColumnType::Utf8 => DataType::Utf8,
        schema::ColumnType::Float64 => DataType::Float64,
        schema::ColumnType::UInt32 => DataType::UInt32,
    };
    let mut meta = HashMap::from([("description".to_string(), c.description.to_string())]);
    if let Some(u) = c.unit {
        meta.insert("unit".to_string(), u.to_string());
    }
    // Every row has these (the writers never leave them null).
    let nullable = !matches!(c.name, "run_id" | "status" | "vehicle" | "wheel_path");
    Field::new(c.name, t, nullable).with_metadata(meta)
}

/// What a run produced: its results, or why it has none.
pub enum RunOutcome {
    Computed {
        result: RunResult,
        dx_m: f64,
        segment_ids: Option<Vec<String>>,
        /// Where its intervals lie on the route's measure (with `from_mp`/`to_mp` columns; `None`: null there).
        milepost: Option<RunMilepost>,
        /// Whether to write the interval rows (false for a later slice of the fleet: responses only).
        with_intervals: bool,
    },
    /// One row with this status and null indices (`failed: …`, `no_segments`, …).
    NoIntervals { status: String },
}

/// Builder of a column after the key columns: numbers, or strings as a dictionary.
enum Builder {
    Numbers(Float64Builder),
    Text(DictColumn),
}

/// A column after the key columns, and how its value is taken ([`schema::Value`]).
struct TailColumn {
    name: String,
    value: Value,
    builder: Builder,
}

impl TailColumn {
    fn numbers(&mut self) -> &mut Float64Builder {
        match &mut self.builder {
            Builder::Numbers(b) => b,
            Builder::Text(_) => unreachable!("checked when the sink was created: {} holds numbers", self.name),
        }
    }
    fn text(&mut self) -> &mut DictColumn {
        match &mut self.builder {
            Builder::Text(b) => b,
            Builder::Numbers(_) => unreachable!("checked when the sink was created: {} holds strings", self.name),
        }
    }
}

/// Column builders of one output file.
struct Columns {
    run_id: DictColumn,
    passthrough: Vec<Vec<ArrayRef>>,
    segment_id: Option<StringBuilder>,
    /// The segment table's own extra columns (after segment_id).
    segment_extra: Vec<Vec<ArrayRef>>,
    index: UInt32Builder,
    tail: Vec<TailColumn>,
    rows: usize,
}

impl Columns {
    fn new(n_pass: usize, segments: bool, n_extra: usize, tail: &[(String, ResultColumn)]) -> Self {
        Columns {
            run_id: DictColumn::default(),
            passthrough: vec![Vec::new(); n_pass],
            segment_id: segments.then(StringBuilder::new),
            segment_extra: vec![Vec::new(); n_extra],
            index: UInt32Builder::new(),
            tail: tail
                .iter()
                .map(|(name, c)| TailColumn {
                    name: name.clone(),
                    value: c.value,
                    builder: if c.ty == schema::ColumnType::Utf8 {
                        Builder::Text(DictColumn::default())
                    } else {
                        Builder::Numbers(Float64Builder::new())
                    },
                })
                .collect(),
            rows: 0,
        }
    }

    /// The key columns of one interval row.
    fn push_key(&mut self, run_id: &str, segment_id: Option<&str>, index: Option<u32>) {
        self.run_id.push(Some(run_id));
        if let Some(s) = self.segment_id.as_mut() {
            s.append_option(segment_id);
        }
        self.index.append_option(index);
        self.rows += 1;
    }

    /// One interval row: every tail column's value, as the table says.
    fn push_interval(&mut self, run_id: &str, segment_id: Option<&str>, index: u32, row: &IntervalRow<'_>, mp: Option<&RunMilepost>) {
        self.push_key(run_id, segment_id, Some(index));
        for c in &mut self.tail {
            match c.value {
                Value::Station(f) => c.numbers().append_value(f(row.iv)),
                Value::Milepost(f) => c.numbers().append_option(mp.map(|m| m.at(f(row.iv)))),
                Value::Interval(f) => c.numbers().append_option(f(row)),
                Value::IntervalText(f) => c.text().push(f(row).as_deref()),
                Value::Va { mava, base, side } => {
                    let stat = if mava { &row.iv.mava } else { &row.iv.rmsva };
                    c.numbers().append_option(stat.get(base).and_then(|p| p[side]));
                }
                Value::Key | Value::Response(_) | Value::ResponseText(_) => {
                    unreachable!("checked when the sink was created: {} is not an interval column", c.name)
                }
            }
        }
    }

    /// The one row of a run without intervals: its status, every other value null.
    fn push_status_only(&mut self, run_id: &str, status: &str) {
        self.push_key(run_id, None, None);
        for c in &mut self.tail {
            let status = (c.name == schema::STATUS).then_some(status);
            match &mut c.builder {
                Builder::Text(b) => b.push(status),
                Builder::Numbers(b) => b.append_null(),
            }
        }
    }
}

/// One output file being written.
struct Part {
    name: &'static str,
    /// The file in the set being staged.
    path: PathBuf,
    writer: Option<crate::io::plumbing::column_writer::ParallelWriter>,
    /// The schema readers see (embedded at `finish`).
    schema: SchemaRef,
    /// The same with the result's own string columns as dictionaries (what the batches hold).
    write_schema: SchemaRef,
    cols: Columns,
    rows_written: u64,
}

impl Part {
    fn flush(&mut self) -> Result<(), OutputError> {
        if self.cols.rows == 0 {
            return Ok(());
        }
        let c = &mut self.cols;
        let path = &self.path;
        // Columns gathered as slices per run: joined once per flush.
        let join = |parts: &mut Vec<ArrayRef>, what: &str, k: usize| -> Result<ArrayRef, OutputError> {
            let refs: Vec<&dyn arrow_array::Array> = parts.iter().map(|a| a.as_ref()).collect();
            let joined = arrow_select::concat::concat(&refs).map_err(|e| out_err(path, format!("{what} column {k}: {e}")))?;
            parts.clear();
            Ok(joined)
        };
        let mut arrays: Vec<ArrayRef> = vec![c.run_id.finish()];
        for (k, parts) in c.passthrough.iter_mut().enumerate() {
            arrays.push(join(parts, "passthrough", k)?);
        }
        if let Some(s) = c.segment_id.as_mut() {
            arrays.push(Arc::new(s.finish()));
        }
        for (k, parts) in c.segment_extra.iter_mut().enumerate() {
            arrays.push(join(parts, "segment table", k)?);
        }
        arrays.push(Arc::new(c.index.finish()));
        for c in c.tail.iter_mut() {
            arrays.push(match &mut c.builder {
                Builder::Text(b) => b.finish(),
                Builder::Numbers(b) => Arc::new(b.finish()),
            });
        }
        self.rows_written += c.rows as u64;
        c.rows = 0;
        let batch = RecordBatch::try_new(self.write_schema.clone(), arrays)
            .map_err(|e| out_err(&self.path, format!("internal schema mismatch: {e}")))?;
        self.writer.as_mut().expect("open until finish").write(&batch).map_err(|e| out_err(&self.path, format!("write failed: {e}")))
    }
}

/// A response row with its interval and fleet entry.
fn view<'a>(row: &'a ResponseRow, result: &'a RunResult, fleet: &'a [FleetEntry]) -> ResponseView<'a> {
    ResponseView { row, iv: &result.intervals[row.interval], entry: &fleet[row.fleet] }
}

/// Appends a run's response rows column by column: the run id once; string
/// columns by the id of their value where the table gives one (fleet entry,
/// wheel path, status), never compared or hashed row by row.
fn push_responses<'a>(
    r: &mut Columns,
    run_id: &str,
    seg: &dyn Fn(usize) -> Option<&'a str>,
    result: &RunResult,
    fleet: &[FleetEntry],
    mp: Option<&RunMilepost>,
) {
    let rows = &result.responses;
    r.run_id.push_repeated(run_id, rows.len());
    if let Some(b) = r.segment_id.as_mut() {
        rows.iter().for_each(|row| b.append_option(seg(row.interval)));
    }
    // A run's rows at once: the builders reserve for them (growing per
    // value was 2 % of a 256-entry fleet-only job).
    r.index.extend_from_iter_option(rows.iter().map(|row| Some(row.interval as u32)));
    for c in &mut r.tail {
        match c.value {
            Value::Station(f) => {
                let b = c.numbers();
                b.extend_from_iter_option(rows.iter().map(|row| Some(f(&result.intervals[row.interval]))));
            }
            Value::Milepost(f) => {
                let b = c.numbers();
                b.extend_from_iter_option(rows.iter().map(|row| mp.map(|m| m.at(f(&result.intervals[row.interval])))));
            }
            Value::Response(f) => {
                let b = c.numbers();
                b.extend_from_iter_option(rows.iter().map(|row| f(&view(row, result, fleet))));
            }
            Value::ResponseText(f) => {
                let b = c.text();
                for row in rows {
                    match f(&view(row, result, fleet)) {
                        (Some(id), text) => b.push_by_id(id, || text),
                        (None, text) => b.push(Some(text)),
                    }
                }
            }
            Value::Key | Value::Interval(_) | Value::IntervalText(_) | Value::Va { .. } => {
                unreachable!("checked when the sink was created: {} is not a response column", c.name)
            }
        }
    }
    r.rows += rows.len();
}

/// What a job's result files hold beside the table's fixed columns.
#[derive(Debug, Clone, Copy)]
pub struct SinkColumns<'a> {
    /// The inventories' passthrough columns, after `run_id`.
    pub passthrough: &'a [FieldRef],
    /// Whether there is a segment table (`segment_id`), and its own columns.
    pub segments: bool,
    pub segment_extra: &'a [FieldRef],
    /// RMSVA/MAVA bases [m] (their columns).
    pub rmsva_bases_m: &'a [f64],
    /// The fleet (the sprung masses in `dyn_load_rms_kn`'s metadata).
    pub fleet: &'a [FleetEntry],
    /// The unit of `start_mp` (`mi`, `km`), where the runs have one: adds `from_mp`/`to_mp`.
    pub milepost_unit: Option<&'a str>,
    /// The continuous IRI's base [m] (`--continuous`): adds `continuous.parquet` and `localized.parquet`.
    pub continuous_base_m: Option<f64>,
    /// Truck hot spots (`--hotspots`): adds `localized.parquet`.
    pub hotspots: bool,
    /// The indices the job computes (`--indices`): the others' columns are absent.
    pub indices: crate::indices::selection::IndexSet,
    /// The road's spectrum in these bands (`--psd`): adds `psd.parquet`.
    pub psd: Option<crate::indices::road_spectrum::BandWidth>,
}

/// Writer of both result files of a job.
pub struct ResultSink {
    intervals: Part,
    responses: Part,
    /// Types of the segment table's extra columns (for null rows).
    segment_extra_types: Vec<DataType>,
    /// `continuous.parquet` and `localized.parquet` (`--continuous`), and the base.
    localized: Option<(super::localized_files::LocalizedSink, f64)>,
    psd: Option<super::psd_file::PsdSink>,
    /// The set being written; dropped unpublished, it removes itself.
    staging: crate::io::results::publish::Staging,
}

impl ResultSink {
    /// Leftovers of interrupted jobs removed from the output directory when it was staged.
    pub fn leftovers_removed(&self) -> usize {
        self.staging.stale_removed
    }

    /// Checks the output directory and opens both files under temporary names.
    pub fn create(outdir: &Path, overwrite: bool, columns: &SinkColumns<'_>) -> Result<Self, OutputError> {
        let SinkColumns {
            passthrough,
            segments,
            segment_extra,
            rmsva_bases_m,
            fleet,
            milepost_unit,
            continuous_base_m,
            hotspots,
            indices,
            psd,
        } = *columns;
        for f in segment_extra {
            let name = f.name().as_str();
            if schema::lookup(name).is_some() || passthrough.iter().any(|p| p.name() == name) {
                return Err(out_err(
                    outdir,
                    format!("the segment table's column '{name}' clashes with a result or inventory column of that name; rename it in the segment table"),
                ));
            }
        }
        let bases: Vec<String> = rmsva_bases_m.iter().map(|&b| base_tag(b)).collect();
        let staging = crate::io::results::publish::Staging::open(outdir, overwrite)?;
        // The key columns: run_id, the passthrough, the segment table's, interval_index.
        let head = |fields: &mut Vec<Field>| {
            fields.push(field_of(&schema::RUN_ID));
            fields.extend(passthrough.iter().map(|f| f.as_ref().clone()));
            let [segment_id, interval_index, ..] = &schema::ID_COLUMNS;
            if segments {
                fields.push(field_of(segment_id));
                fields.extend(segment_extra.iter().map(|f| f.as_ref().clone()));
            }
            fields.push(field_of(interval_index));
        };
        let n_extra = if segments { segment_extra.len() } else { 0 };
        let head_len = 2 + passthrough.len() + usize::from(segments) + n_extra;
        let named = |c: &schema::ResultColumn| (c.name.to_string(), *c);
        // from_m, to_m, and the route measure of both where the runs have one.
        let mileposts = schema::MILEPOST_COLUMNS.iter().filter(|_| milepost_unit.is_some());
        let stations = schema::ID_COLUMNS[2..].iter().chain(mileposts).map(named);
        let field_of = |c: &schema::ResultColumn| {
            let f = field_of(c);
            match (c.value, milepost_unit) {
                (Value::Milepost(_), Some(u)) => {
                    let mut m = f.metadata().clone();
                    m.insert("unit".to_string(), u.to_string());
                    f.with_metadata(m)
                }
                _ => f,
            }
        };
        // intervals.parquet: the stations, the interval columns, the RMSVA/MAVA family, ISO 8608.
        let tail: Vec<(String, schema::ResultColumn)> = stations
            .clone()
            .chain(schema::INTERVAL_COLUMNS.iter().map(named))
            .chain(schema::va_columns(&bases))
            .chain(schema::INTERVAL_TAIL_COLUMNS.iter().map(named))
            .filter(|(_, c)| c.written_with(&indices))
            .collect();
        let mut f = Vec::new();
        head(&mut f);
        f.extend(tail.iter().map(|(name, c)| field_of(c).with_name(name)));
        let intervals = Self::part(&staging, INTERVALS_FILE, f, &tail, head_len, passthrough.len(), segments, n_extra)?;

        // responses.parquet: the stations and the response columns.
        let tail: Vec<(String, schema::ResultColumn)> =
            stations.chain(schema::RESPONSE_COLUMNS.iter().map(named)).filter(|(_, c)| c.written_with(&indices)).collect();
        let mut f = Vec::new();
        head(&mut f);
        for (name, c) in &tail {
            let mut field = field_of(c).with_name(name);
            if c.name == "dyn_load_rms_kn" {
                // Which sprung mass turned each vehicle's load per unit mass into kN.
                let masses: serde_json::Map<String, serde_json::Value> =
                    fleet.iter().map(|e| (e.vehicle.name.clone(), serde_json::json!(e.vehicle.ms_kg))).collect();
                let mut m = field.metadata().clone();
                m.insert("sprung_mass_kg".to_string(), serde_json::Value::Object(masses).to_string());
                field = field.with_metadata(m);
            }
            f.push(field);
        }
        let responses = Self::part(&staging, RESPONSES_FILE, f, &tail, head_len, passthrough.len(), segments, n_extra)?;
        let segment_extra_types = if segments { segment_extra.iter().map(|f| f.data_type().clone()).collect() } else { Vec::new() };
        let localized = match (continuous_base_m, hotspots) {
            (None, false) => None,
            (base, _) => Some((
                super::localized_files::LocalizedSink::create(&staging, passthrough, milepost_unit, base.is_some())?,
                base.unwrap_or(0.0),
            )),
        };
        let psd = psd.map(|w| super::psd_file::PsdSink::create(&staging, passthrough, milepost_unit, w)).transpose()?;
        Ok(ResultSink { intervals, responses, segment_extra_types, localized, psd, staging })
    }

    /// Opens one file; columns after the first `head_len` are `tail`'s.
    #[allow(clippy::too_many_arguments)]
    fn part(
        staging: &crate::io::results::publish::Staging,
        name: &'static str,
        fields: Vec<Field>,
        tail: &[(String, schema::ResultColumn)],
        head_len: usize,
        n_pass: usize,
        segments: bool,
        n_extra: usize,
    ) -> Result<Part, OutputError> {
        let path = staging.path(name);
        let file = File::create(&path).map_err(|e| out_err(&path, format!("cannot write in the output directory: {e}")))?;
        let props = writer_properties(&fields);
        let schema = Arc::new(Schema::new(fields));
        // run_id, the passthrough and the tail's string columns go in as dictionary arrays.
        let write_fields: Vec<Field> = schema
            .fields()
            .iter()
            .enumerate()
            .map(|(k, f)| {
                let own_string = (k <= n_pass || k >= head_len) && *f.data_type() == DataType::Utf8;
                if own_string {
                    f.as_ref().clone().with_data_type(dictionary_of_utf8())
                } else {
                    f.as_ref().clone()
                }
            })
            .collect();
        let write_schema = Arc::new(Schema::new_with_metadata(write_fields, schema.metadata().clone()));
        // The Arrow schema is embedded at `finish`, with `trri.config` in its
        // metadata (known only then), so that readers that show the schema's
        // metadata (pyarrow, polars, DuckDB) see the configuration.
        let writer = crate::io::plumbing::column_writer::ParallelWriter::try_new(file, write_schema.clone(), props, MAX_ROW_GROUP_ROWS)
            .map_err(|e| out_err(&path, e.to_string()))?;
        // A column whose value does not fit its file or type is a bug of the table: refused before a row is written.
        let in_intervals = name == INTERVALS_FILE;
        for (column, c) in tail {
            let numbers = c.ty == schema::ColumnType::Float64;
            let fits = match c.value {
                Value::Station(_) | Value::Milepost(_) => numbers,
                Value::Interval(_) | Value::Va { .. } => in_intervals && numbers,
                Value::IntervalText(_) => in_intervals && !numbers,
                Value::Response(_) => !in_intervals && numbers,
                Value::ResponseText(_) => !in_intervals && !numbers,
                Value::Key => false,
            };
            if !fits {
                return Err(out_err(&path, format!("internal error: column {column} ({:?}) cannot be written to {name}", c.value)));
            }
        }
        Ok(Part {
            name,
            path,
            writer: Some(writer),
            schema,
            write_schema,
            cols: Columns::new(n_pass, segments, n_extra, tail),
            rows_written: 0,
        })
    }

    /// Appends one run's rows to both files.
    pub fn write_run(
        &mut self,
        run_id: &str,
        passthrough: &[ArrayRef],
        segment_extra: Option<&[ArrayRef]>,
        outcome: &RunOutcome,
        fleet: &[FleetEntry],
    ) -> Result<(), OutputError> {
        let repeat = |a: &ArrayRef, n: usize| -> Result<ArrayRef, OutputError> {
            // A run's one string value, n times: n keys of one dictionary value.
            if *a.data_type() == DataType::Utf8 {
                let keys = arrow_array::Int32Array::from(vec![a.is_valid(0).then_some(0); n]);
                return Ok(Arc::new(
                    arrow_array::DictionaryArray::<arrow_array::types::Int32Type>::try_new(keys, a.clone())
                        .map_err(|e| out_err(&self.intervals.path, e.to_string()))?,
                ));
            }
            let idx = UInt32Array::from(vec![0u32; n]);
            arrow_select::take::take(a.as_ref(), &idx, None).map_err(|e| out_err(&self.intervals.path, e.to_string()))
        };
        match outcome {
            RunOutcome::NoIntervals { status } => {
                let c = &mut self.intervals.cols;
                for (k, a) in passthrough.iter().enumerate() {
                    c.passthrough[k].push(repeat(a, 1)?);
                }
                for (k, t) in self.segment_extra_types.iter().enumerate() {
                    c.segment_extra[k].push(arrow_array::new_null_array(t, 1));
                }
                c.push_status_only(run_id, status);
            }
            RunOutcome::Computed { result, dx_m, segment_ids, with_intervals, milepost } => {
                let seg = |i: usize| segment_ids.as_ref().map(|ids| ids[i].as_str());
                let n = result.intervals.len();
                // The segment table's columns: one value per segment (= interval row).
                let extra: Vec<ArrayRef> = match segment_extra {
                    Some(e) => e.to_vec(),
                    None => self.segment_extra_types.iter().map(|t| arrow_array::new_null_array(t, n)).collect(),
                };
                let c = &mut self.intervals.cols;
                if *with_intervals {
                    for (k, a) in passthrough.iter().enumerate() {
                        c.passthrough[k].push(repeat(a, n)?);
                    }
                    for (k, a) in extra.iter().enumerate() {
                        c.segment_extra[k].push(a.clone());
                    }
                }
                for (i, iv) in result.intervals.iter().enumerate().filter(|_| *with_intervals) {
                    c.push_interval(run_id, seg(i), i as u32, &IntervalRow { iv, dx_m: *dx_m }, milepost.as_ref());
                }
                if let (Some((sink, base)), Some(loc), true) = (&mut self.localized, &result.localized, *with_intervals) {
                    sink.write_run(run_id, passthrough, loc, *base, milepost.as_ref(), fleet)?;
                }
                if let (Some(sink), true) = (&mut self.psd, *with_intervals) {
                    sink.write_run(run_id, passthrough, result, milepost.as_ref())?;
                }
                let r = &mut self.responses.cols;
                let m = result.responses.len();
                for (k, a) in passthrough.iter().enumerate() {
                    r.passthrough[k].push(repeat(a, m)?);
                }
                if !extra.is_empty() {
                    let idx = UInt32Array::from(result.responses.iter().map(|row| row.interval as u32).collect::<Vec<_>>());
                    for (k, a) in extra.iter().enumerate() {
                        let rows =
                            arrow_select::take::take(a.as_ref(), &idx, None).map_err(|e| out_err(&self.responses.path, e.to_string()))?;
                        r.segment_extra[k].push(rows);
                    }
                }
                push_responses(r, run_id, &seg, result, fleet, milepost.as_ref());
            }
        }
        if self.intervals.cols.rows >= FLUSH_ROWS {
            self.intervals.flush()?;
        }
        if self.responses.cols.rows >= FLUSH_ROWS {
            self.responses.flush()?;
        }
        Ok(())
    }

    /// Writes the configuration, closes both files (their pages checksummed as written) and
    /// publishes the pair as the directory's current result set.
    pub fn finish(mut self, config_json: &str, overwrite: bool) -> Result<Vec<PathBuf>, OutputError> {
        let mut files = Vec::new();
        for part in [&mut self.intervals, &mut self.responses] {
            part.flush()?;
            let w = part.writer.take().expect("open until finish");
            let written = w
                .close_with(&part.schema, CONFIG_KEY, config_json)
                .map_err(|e| out_err(&part.path, format!("cannot finish the file: {e}")))?;
            files.push(SetFile { name: part.name, rows: part.rows_written, written });
        }
        if let Some((sink, _)) = self.localized.take() {
            files.extend(sink.finish(config_json)?);
        }
        if let Some(sink) = self.psd.take() {
            files.push(sink.finish(config_json)?);
        }
        self.staging.publish(&files, config_json, overwrite)
    }
}
