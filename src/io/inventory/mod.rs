//! Parquet inventories (SPEC §8): the wide layout (one row per run, list
//! columns) and the long layout (one row per sample), detected from the
//! schema, streamed as record batches.

mod decode;
mod elevations;
mod selection;
mod split;

use std::collections::{HashSet, VecDeque};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, FieldRef, SchemaRef};
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder, RowSelection};
use parquet::arrow::ProjectionMask;
use parquet::file::reader::ChunkReader;

use super::{InputError, RawRun, Stations};
use crate::io::plumbing::arrays::{is_numeric, is_string, list_item, list_row_f64, string_at, to_f64, Strings};
use crate::io::plumbing::checked::{
    builder_of, check_pages, column_fails, guarded_batches, metadata_with_page_index, open_builder, reader_of, Source,
};
use crate::profile::LengthUnit;

/// What the reader expects, for error messages.
pub const EXPECTED: &str = "wide layout: run_id (utf8), left_elev and/or right_elev (list<float>), dx_m (f64) or \
station_m (list<f64>), optional start_station_m (f64); long layout: run_id (utf8), station_m (f64), left_elev and/or \
right_elev (float); elevation unit in each elevation field's metadata key 'unit' (m, mm, in, ft, mil) or --elev-unit";

/// Inventory layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    Wide,
    Long,
}

/// A run read from an inventory, or the reason it cannot be computed.
#[derive(Debug, Clone)]
pub struct RunItem {
    pub run_id: String,
    /// Position among all runs of the job's inventories, in input order (set by the job).
    pub ordinal: u64,
    pub run: Result<RawRun, String>,
    /// Passthrough values of this run, one length-1 array per passthrough field.
    pub passthrough: Vec<ArrayRef>,
}

/// Column positions in the projected batches.
#[derive(Debug, Clone, Default)]
struct Columns {
    run_id: usize,
    start: Option<usize>,
    dx: Option<usize>,
    station: Option<usize>,
    left: Option<usize>,
    right: Option<usize>,
    passthrough: Vec<usize>,
}

/// Samples of a long-layout run being collected.
struct LongRun {
    run_id: String,
    stations: Vec<f64>,
    left: Vec<f64>,
    right: Vec<f64>,
    passthrough: Vec<ArrayRef>,
}

/// Streaming reader of one inventory file.
pub struct InventoryReader {
    path: PathBuf,
    source: Source,
    pub layout: Layout,
    reader: split::BatchReader,
    /// The wide layout's elevation columns (top-level fields, left and
    /// right), read beside the batches.
    elevation_roots: [Option<usize>; 2],
    /// Rows of each row group, and the rows decoded so far (to name the row group of a decoder failure).
    row_group_rows: Vec<u64>,
    rows_read: u64,
    /// Schema indices of the projected columns, in projection order, with their names.
    projected: Vec<(usize, String)>,
    cols: Columns,
    units: [Option<LengthUnit>; 2],
    passthrough_fields: Vec<FieldRef>,
    /// What the caller should tell the user about the file (columns not passed through).
    pub notes: Vec<String>,
    pending: VecDeque<RunItem>,
    long: Option<LongRun>,
    seen: HashSet<String>,
    /// Rows in the file (runs for the wide layout, samples for the long one).
    /// Elevation values over all paths, from the file's metadata (the
    /// job's size before decoding: `--backend auto` weighs it).
    pub path_samples: u64,
    pub rows: u64,
    /// The sample spacing every run of a wide inventory has, where the
    /// footer's statistics of `dx_m` say so (one f64 value, no nulls, in every
    /// row group): a job can prepare what depends on it before the first run is decoded.
    pub uniform_dx_m: Option<f64>,
    done: bool,
    /// Schema indices of the columns read in batches (all projected ones
    /// but the wide layout's elevations), to build the reader again.
    roots: Vec<usize>,
    /// After [`InventoryReader::select_runs`] (wide layout): every run's id,
    /// passthrough values and whether it is decoded, in file order.
    selection: Option<VecDeque<(String, Vec<ArrayRef>, bool)>>,
    /// File row of the next run of `selection`.
    next_row: u64,
    /// The run id the row being decoded must have.
    expected: Option<String>,
    /// After [`InventoryReader::select_runs`] (long layout): every run's id,
    /// passthrough values and whether it is decoded, in file order, and the
    /// file rows of the decoded runs (to name a row group in errors).
    long_runs: Option<VecDeque<(String, Vec<ArrayRef>, bool)>>,
    long_ranges: Vec<std::ops::Range<u64>>,
}

/// The run of an item [`InventoryReader::select_runs`] left undecoded.
pub const NOT_SELECTED: &str = "not selected: this run belongs to another shard";

/// The longest run id an inventory may hold (ids are shown in tables and
/// messages, and repeated on every result row).
pub const MAX_RUN_ID_CHARS: usize = 1024;

fn check_run_id_length(path: &Path, id: &str) -> Result<(), InputError> {
    let n = id.chars().count();
    if n <= MAX_RUN_ID_CHARS {
        return Ok(());
    }
    let head: String = id.chars().take(40).collect();
    Err(InputError::column(
        path,
        "run_id",
        format!(
            "a run id of {n} characters ('{}…'); run ids are at most {MAX_RUN_ID_CHARS} characters: shorten them (keep long descriptions in another column, which results carry through)",
            super::printable(&head)
        ),
    ))
}

/// Unit of an elevation field: its `unit` metadata (or its list item's), else the flag.
fn field_unit(path: &Path, field: &Field, flag: Option<LengthUnit>) -> Result<LengthUnit, InputError> {
    let meta = field.metadata().get("unit").cloned().or_else(|| match field.data_type() {
        DataType::List(item) | DataType::LargeList(item) => item.metadata().get("unit").cloned(),
        _ => None,
    });
    match (meta, flag) {
        (Some(u), Some(f)) => match u.parse::<LengthUnit>() {
            Ok(m) if m == f => Ok(f),
            _ => Err(InputError::column(
                path,
                field.name(),
                format!("metadata says unit '{u}' but --elev-unit says '{f}'; drop the flag or fix the metadata"),
            )),
        },
        (None, Some(f)) => Ok(f),
        (Some(u), None) => u.parse().map_err(|e: String| InputError::column(path, field.name(), format!("metadata unit: {e}"))),
        (None, None) => Err(InputError::column(
            path,
            field.name(),
            "no elevation unit: the field has no 'unit' metadata; pass --elev-unit m|mm|in|ft|mil (units are never guessed)",
        )),
    }
}

impl InventoryReader {
    /// Opens an inventory and checks its schema. Wide-layout batches hold one
    /// row (a whole run), long-layout batches 65 536 samples.
    pub fn open(path: &Path, elev_unit: Option<LengthUnit>) -> Result<Self, InputError> {
        Self::from_builder(path, Source::File, open_builder(path)?, elev_unit)
    }

    /// [`InventoryReader::open`] over bytes in memory; `label` names them in messages.
    pub fn from_bytes(label: &Path, bytes: bytes::Bytes, elev_unit: Option<LengthUnit>) -> Result<Self, InputError> {
        let builder = builder_of(label, bytes.clone())?;
        Self::from_builder(label, Source::Bytes(bytes), builder, elev_unit)
    }

    fn from_builder<T: ChunkReader + 'static>(
        path: &Path,
        source: Source,
        builder: ParquetRecordBatchReaderBuilder<T>,
        elev_unit: Option<LengthUnit>,
    ) -> Result<Self, InputError> {
        let schema = builder.schema().clone();
        let rows = builder.metadata().file_metadata().num_rows().max(0) as u64;
        let find = |name: &str| schema.index_of(name).ok();
        let run_id = find("run_id").ok_or_else(|| InputError::column(path, "run_id", format!("missing; expected {EXPECTED}")))?;
        if !is_string(schema.field(run_id).data_type()) {
            return Err(InputError::column(path, "run_id", format!("has type {}, expected utf8", schema.field(run_id).data_type())));
        }
        let (left, right) = (find("left_elev"), find("right_elev"));
        if left.is_none() && right.is_none() {
            return Err(InputError::file(path, format!("no left_elev or right_elev column; expected {EXPECTED}")));
        }
        let elev_fields: Vec<usize> = [left, right].into_iter().flatten().collect();
        let is_list = |i: usize| list_item(schema.field(i).data_type()).is_some();
        let layout = if elev_fields.iter().all(|&i| is_list(i)) {
            Layout::Wide
        } else if elev_fields.iter().all(|&i| is_numeric(schema.field(i).data_type())) {
            Layout::Long
        } else {
            let types: Vec<String> =
                elev_fields.iter().map(|&i| format!("{}: {}", schema.field(i).name(), schema.field(i).data_type())).collect();
            return Err(InputError::file(
                path,
                format!("elevation columns are neither all lists nor all scalars ({}); expected {EXPECTED}", types.join(", ")),
            ));
        };
        for &i in &elev_fields {
            let f = schema.field(i);
            let t = match layout {
                Layout::Wide => list_item(f.data_type()).cloned().unwrap_or(DataType::Null),
                Layout::Long => f.data_type().clone(),
            };
            if !matches!(t, DataType::Float32 | DataType::Float64) {
                return Err(InputError::column(path, f.name(), format!("elevations have type {t}, expected float32 or float64")));
            }
        }
        let units = [
            left.map(|i| field_unit(path, schema.field(i), elev_unit)).transpose()?,
            right.map(|i| field_unit(path, schema.field(i), elev_unit)).transpose()?,
        ];
        let (dx, station, start) = (find("dx_m"), find("station_m"), find("start_station_m"));
        match layout {
            Layout::Wide => {
                if dx.is_none() && station.is_none() {
                    return Err(InputError::file(
                        path,
                        "wide layout needs dx_m (f64, one per run) or station_m (list<f64>) to place the samples",
                    ));
                }
                if let Some(i) = dx.filter(|&i| !is_numeric(schema.field(i).data_type())) {
                    return Err(InputError::column(path, "dx_m", format!("has type {}, expected f64", schema.field(i).data_type())));
                }
                if let Some(i) = station.filter(|&i| !list_item(schema.field(i).data_type()).is_some_and(is_numeric)) {
                    return Err(InputError::column(
                        path,
                        "station_m",
                        format!("has type {}, expected list<f64> in the wide layout", schema.field(i).data_type()),
                    ));
                }
            }
            Layout::Long => match station {
                Some(i) if is_numeric(schema.field(i).data_type()) => {}
                Some(i) => {
                    return Err(InputError::column(
                        path,
                        "station_m",
                        format!("has type {}, expected f64 in the long layout", schema.field(i).data_type()),
                    ))
                }
                None => {
                    return Err(InputError::file(
                        path,
                        format!("long layout (scalar elevations) needs a station_m column; expected {EXPECTED}"),
                    ))
                }
            },
        }
        if let Some(i) = start.filter(|&i| !is_numeric(schema.field(i).data_type())) {
            return Err(InputError::column(path, "start_station_m", format!("has type {}, expected f64", schema.field(i).data_type())));
        }
        // Passthrough: every other scalar column; nested ones cannot be repeated per interval.
        let known = ["run_id", "left_elev", "right_elev", "dx_m", "station_m", "start_station_m"];
        let mut keep: Vec<usize> = [Some(run_id), left, right, dx, station, start].into_iter().flatten().collect();
        let mut passthrough = Vec::new();
        let mut notes = Vec::new();
        for (i, f) in schema.fields().iter().enumerate() {
            if known.contains(&f.name().as_str()) {
                continue;
            }
            if f.data_type().is_nested() {
                notes.push(format!(
                    "{}: column '{}' ({}) is nested and is not passed through",
                    path.display(),
                    super::printable(f.name()),
                    f.data_type()
                ));
                continue;
            }
            passthrough.push(i);
            keep.push(i);
        }
        keep.sort_unstable();
        // The wide layout's elevations are read beside the other columns
        // (`ElevationColumn`), the rest in Arrow batches.
        let elevation_roots = match layout {
            Layout::Wide => [left, right],
            Layout::Long => [None, None],
        };
        let main_roots: Vec<usize> = keep.iter().copied().filter(|&r| !elevation_roots.contains(&Some(r))).collect();
        let pos = |i: usize| main_roots.iter().position(|&k| k == i).expect("kept column");
        let long_pos = |i: Option<usize>| i.filter(|_| layout == Layout::Long).map(pos);
        let cols = Columns {
            run_id: pos(run_id),
            start: start.map(pos),
            dx: dx.map(pos),
            station: station.map(pos),
            left: long_pos(left),
            right: long_pos(right),
            passthrough: passthrough.iter().map(|&i| pos(i)).collect(),
        };
        let passthrough_fields = passthrough.iter().map(|&i| Arc::new(schema.field(i).clone().with_nullable(true))).collect();
        let mask = ProjectionMask::roots(builder.parquet_schema(), main_roots.iter().copied());
        let batch = match layout {
            Layout::Wide => 1,
            Layout::Long => 65_536,
        };
        let row_group_rows = builder.metadata().row_groups().iter().map(|g| g.num_rows().max(0) as u64).collect();
        let path_samples = elev_fields.iter().map(|&root| elevation_values(builder.metadata(), root).unwrap_or(rows)).sum();
        let uniform_dx_m = match (layout, dx, station) {
            (Layout::Wide, Some(root), None) => uniform_f64(builder.metadata(), root),
            _ => None,
        };
        check_pages(path, &source, builder.metadata(), &keep)?;
        let projected = keep.iter().map(|&i| (i, schema.field(i).name().clone())).collect();
        let metadata = builder.metadata().clone();
        let main = match crate::io::plumbing::guard::decode(|| builder.with_projection(mask).with_batch_size(batch).build()) {
            Ok(Ok(r)) => r,
            Ok(Err(e)) => return Err(InputError::file(path, format!("cannot read: {e}"))),
            Err(_panic) => {
                return Err(InputError::file(path, "corrupt Parquet metadata: the decoder could not read it; the file is damaged"))
            }
        };
        let elevations = elevation_columns(path, &source, &metadata, elevation_roots, units, None)?;
        let reader = split::BatchReader::new(main, elevations);
        Ok(InventoryReader {
            path: path.to_path_buf(),
            source,
            row_group_rows,
            rows_read: 0,
            projected,
            layout,
            reader,
            elevation_roots,
            cols,
            units,
            passthrough_fields,
            notes,
            pending: VecDeque::new(),
            long: None,
            seen: HashSet::new(),
            rows,
            path_samples,
            uniform_dx_m,
            done: false,
            roots: main_roots,
            selection: None,
            next_row: 0,
            expected: None,
            long_runs: None,
            long_ranges: Vec::new(),
        })
    }
}

/// The wide layout's elevation columns `roots` (left, right), each in metres by its unit.
fn elevation_columns(
    path: &Path,
    source: &Source,
    metadata: &Arc<parquet::file::metadata::ParquetMetaData>,
    roots: [Option<usize>; 2],
    units: [Option<LengthUnit>; 2],
    selection: Option<&(Vec<usize>, RowSelection)>,
) -> Result<[Option<elevations::ElevationColumn>; 2], InputError> {
    let open = |k: usize| {
        let scale = units[k].map_or(1.0, LengthUnit::to_m);
        roots[k].map(|root| elevations::ElevationColumn::open(path, source, metadata.clone(), root, scale, selection.cloned())).transpose()
    };
    Ok([open(0)?, open(1)?])
}

/// A decoder of the top-level fields `roots` of the file or bytes `source`.
fn open_source(
    path: &Path,
    source: &Source,
    roots: &[usize],
    batch: usize,
    selection: Option<(Vec<usize>, RowSelection)>,
) -> Result<ParquetRecordBatchReader, InputError> {
    match source {
        Source::File => {
            let file = crate::io::plumbing::checked::open_file(path)?;
            reader_of(path, file, roots, batch, selection)
        }
        Source::Bytes(b) => reader_of(path, b.clone(), roots, batch, selection),
    }
}

impl InventoryReader {
    /// Decoders of this reader's projection over `selection`: the batches
    /// and, in the wide layout, the elevation columns (with the page index,
    /// to skip the pages of rows not selected).
    fn open_batches(&self, batch: usize, selection: Option<(Vec<usize>, RowSelection)>) -> Result<split::BatchReader, InputError> {
        let elevations = match self.elevation_roots {
            [None, None] => [None, None],
            roots => {
                let metadata = metadata_with_page_index(&self.path, &self.source)?;
                elevation_columns(&self.path, &self.source, &metadata, roots, self.units, selection.as_ref())?
            }
        };
        let main = open_source(&self.path, &self.source, &self.roots, batch, selection)?;
        Ok(split::BatchReader::new(main, elevations))
    }
}

/// Values of the leaf column under top-level field `root`, from the
/// row groups' metadata (`None` when the field has no single leaf).
fn elevation_values(md: &parquet::file::metadata::ParquetMetaData, root: usize) -> Option<u64> {
    let leaf = single_leaf(md.file_metadata().schema_descr(), root)?;
    Some(md.row_groups().iter().map(|g| g.column(leaf).num_values().max(0) as u64).sum())
}

/// The one value of a required-or-null-free f64 column, from the footer's
/// statistics: `None` unless every row group records the same minimum and
/// maximum and no null (a file without statistics says nothing).
fn uniform_f64(md: &parquet::file::metadata::ParquetMetaData, root: usize) -> Option<f64> {
    use parquet::file::statistics::Statistics;
    let leaf = single_leaf(md.file_metadata().schema_descr(), root)?;
    let mut value: Option<f64> = None;
    for g in md.row_groups().iter().filter(|g| g.num_rows() > 0) {
        let Some(Statistics::Double(s)) = g.column(leaf).statistics() else { return None };
        let (Some(&lo), Some(&hi), Some(0)) = (s.min_opt(), s.max_opt(), s.null_count_opt()) else { return None };
        if lo.to_bits() != hi.to_bits() || value.is_some_and(|v| v.to_bits() != lo.to_bits()) {
            return None;
        }
        value = Some(lo);
    }
    value
}

/// The leaf column under top-level field `root`, `None` unless it has exactly one.
fn single_leaf(schema: &parquet::schema::types::SchemaDescriptor, root: usize) -> Option<usize> {
    let mut leaves = (0..schema.num_columns()).filter(|&c| schema.get_column_root_idx(c) == root);
    match (leaves.next(), leaves.next()) {
        (Some(leaf), None) => Some(leaf),
        _ => None,
    }
}

impl InventoryReader {
    /// Fields passed through to the results.
    pub fn passthrough_fields(&self) -> &[FieldRef] {
        &self.passthrough_fields
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The error for data the decoder cannot read: the row group being
    /// read and, found by decoding each column of it alone, the column.
    fn corrupt(&self, why: &str) -> InputError {
        let mut first = 0u64;
        let row = self.file_row(self.rows_read);
        let group = self.row_group_rows.iter().position(|&n| {
            first += n;
            row < first
        });
        let Some(group) = group else {
            return InputError::file(&self.path, format!("corrupt or truncated Parquet data ({why})"));
        };
        let failing = self.projected.iter().find(|(i, _)| match &self.source {
            Source::File => {
                File::open(&self.path).ok().and_then(|f| builder_of(&self.path, f).ok()).is_none_or(|b| column_fails(b, group, *i))
            }
            Source::Bytes(b) => builder_of(&self.path, b.clone()).ok().is_none_or(|b| column_fails(b, group, *i)),
        });
        match failing {
            Some((_, name)) => InputError::column(
                &self.path,
                name,
                format!("corrupt Parquet page in row group {group} ({why}); the file is damaged: re-export or re-copy it"),
            ),
            None => InputError::file(
                &self.path,
                format!("corrupt Parquet data in row group {group} ({why}); the file is damaged: re-export or re-copy it"),
            ),
        }
    }

    fn check_unique(&mut self, item: &mut RunItem) {
        if !self.seen.insert(item.run_id.clone()) && item.run.is_ok() {
            item.run = Err(format!("duplicate run_id '{}': run ids must be unique (the first occurrence was computed)", item.run_id));
        }
    }
}

impl Iterator for InventoryReader {
    type Item = Result<RunItem, InputError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(item) = self.pending.pop_front() {
                return Some(Ok(item));
            }
            if self.done {
                return None;
            }
            if let Some(runs) = self.selection.as_mut() {
                match runs.pop_front() {
                    None => {
                        self.done = true;
                        continue;
                    }
                    Some((run_id, passthrough, false)) => {
                        self.next_row += 1;
                        self.rows_read = self.next_row;
                        let mut item = RunItem { run_id, ordinal: 0, run: Err(NOT_SELECTED.into()), passthrough };
                        self.check_unique(&mut item);
                        return Some(Ok(item));
                    }
                    // The next selected row is this run: decoded below.
                    Some((run_id, _, true)) => {
                        self.rows_read = self.next_row;
                        self.next_row += 1;
                        self.expected = Some(run_id);
                    }
                }
            }
            let next = self.reader.next_batch();
            match next {
                Err(_panic) => {
                    self.done = true;
                    return Some(Err(self.corrupt("the decoder could not read it")));
                }
                Ok(Some(Ok(split::Step { batch, elevations }))) => {
                    self.rows_read = if self.selection.is_some() { self.next_row } else { self.rows_read + batch.num_rows() as u64 };
                    let mut r = match self.layout {
                        Layout::Wide => self.wide_row(&batch, elevations),
                        Layout::Long => self.long_batch(&batch),
                    };
                    // A selected row is the run its id said (else the page index misled the reader).
                    if let (Ok(()), Some(id)) = (&r, self.expected.take()) {
                        if self.pending.back().is_none_or(|item| item.run_id != id && !id.is_empty()) {
                            r = Err(self.corrupt(&format!("the row read for run '{}' is another run's", super::printable(&id))));
                        }
                    }
                    if let Err(e) = r {
                        self.done = true;
                        return Some(Err(e));
                    }
                }
                Ok(Some(Err(e))) => {
                    self.done = true;
                    return Some(Err(self.corrupt(&e.to_string())));
                }
                Ok(None) if self.selection.is_some() => {
                    self.done = true;
                    return Some(Err(InputError::file(
                        &self.path,
                        "fewer rows than its run ids; the file is damaged: re-export or re-copy it",
                    )));
                }
                Ok(None) => {
                    self.done = true;
                    self.finish_long();
                    self.place_long_run(None);
                }
            }
        }
    }
}

/// Schema summary for `trri info`.
pub fn describe(path: &Path) -> Result<String, InputError> {
    let builder = open_builder(path)?;
    let schema: SchemaRef = builder.schema().clone();
    let md = builder.metadata();
    let mut out = format!("{}: Parquet, {} rows in {} row groups\n", path.display(), md.file_metadata().num_rows(), md.num_row_groups());
    for f in schema.fields() {
        let meta: Vec<String> = f.metadata().iter().map(|(k, v)| format!("{k}={v}")).collect();
        out += &format!("  {:<24} {:<28} {}\n", f.name(), f.data_type().to_string(), meta.join(" "));
    }
    if let Some(kv) = md.file_metadata().key_value_metadata() {
        for e in kv.iter().filter(|e| e.key.starts_with("trri.")) {
            let v = e.value.clone().unwrap_or_default();
            let short: String = v.chars().take(400).collect();
            out += &format!("  metadata {}: {}{}\n", e.key, short, if short.len() < v.len() { "…" } else { "" });
        }
    }
    Ok(out)
}

/// Any scalar as a string (segment ids may be numbers).
pub(crate) fn value_string(a: &dyn Array, i: usize) -> String {
    string_at(a, i).or_else(|| to_f64(&a.slice(i, 1)).map(|v| format!("{}", v[0]))).unwrap_or_default()
}
