//! A wide inventory's elevation column (`list<float32|float64>`), decoded a
//! run (a row) at a time straight into the run's samples in metres.
//!
//! Arrow's list reader builds an Arrow list of each run: a pass over every
//! level to rebuild the list's offsets and validity, a validity bitmap of
//! the items, then a pass to convert. That was 14 % of an IRI job's CPU
//! and 6 % of a season's. Here the Parquet column reader decodes the run's
//! levels and values into buffers reused from run to run, and one pass
//! converts and scales them (`v as f64 * scale`, null items as NaN, as
//! before); a run with no null item needs no pass over its levels.

use std::collections::VecDeque;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use parquet::arrow::arrow_reader::{RowSelection, RowSelector};
use parquet::basic::Repetition;
use parquet::column::page::PageReader;
use parquet::column::reader::{get_column_reader, ColumnReader, ColumnReaderImpl};
use parquet::data_type::{DoubleType, FloatType};
use parquet::errors::ParquetError;
use parquet::file::metadata::ParquetMetaData;
use parquet::file::properties::ReaderProperties;
use parquet::file::serialized_reader::SerializedPageReader;
use parquet::schema::types::{ColumnDescPtr, Type};

use crate::io::plumbing::checked::Source;
use crate::io::InputError;

/// One run's elevations: `None` for a null list, else its samples (null items as NaN).
pub(super) type Elevations = Option<Vec<f64>>;

/// What a definition level means in a list column of numbers (Parquet's
/// three-level lists, the two-level legacy form, or a top-level repeated
/// field): a level below `null_below` is a null list, below `item_from` an
/// empty one, at or above `value_at` a value, in between a null item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct ListLevels {
    null_below: i16,
    item_from: i16,
    value_at: i16,
}

impl ListLevels {
    /// The levels of the list under `root`, `None` unless it is a list of
    /// one primitive (what Arrow reads as a list of numbers).
    pub(super) fn of(root: &Type) -> Option<Self> {
        let adds = |t: &Type| i16::from(t.get_basic_info().repetition() != Repetition::REQUIRED);
        let single = |t: &Type| match t.get_fields() {
            [only] if t.is_group() => Some(only.clone()),
            _ => None,
        };
        let root_rep = root.get_basic_info().has_repetition().then(|| root.get_basic_info().repetition());
        // A top-level repeated primitive: a required list of required items.
        if root.is_primitive() {
            return (root_rep == Some(Repetition::REPEATED)).then_some(ListLevels { null_below: 0, item_from: 1, value_at: 1 });
        }
        let null_below = adds(root);
        let repeated = single(root)?;
        if repeated.get_basic_info().repetition() != Repetition::REPEATED {
            return None;
        }
        let item_from = null_below + 1;
        if repeated.is_primitive() {
            return Some(ListLevels { null_below, item_from, value_at: item_from });
        }
        let item = single(&repeated)?;
        if !item.is_primitive() || item.get_basic_info().repetition() == Repetition::REPEATED {
            return None;
        }
        Some(ListLevels { null_below, item_from, value_at: item_from + adds(&item) })
    }

    /// The run of `defs` (its levels) and `values` (its values present, in
    /// order), each converted by `conv`.
    fn assemble<T: Copy>(&self, defs: &[i16], values: &[T], conv: impl Fn(T) -> f64) -> Result<Elevations, String> {
        if let ([d], []) = (defs, values) {
            if *d < self.null_below {
                return Ok(None);
            }
            if *d < self.item_from {
                return Ok(Some(Vec::new()));
            }
        }
        if values.len() == defs.len() {
            // Every item present (the common case): no pass over the levels.
            return Ok(Some(values.iter().map(|&v| conv(v)).collect()));
        }
        let mut out = Vec::with_capacity(defs.len());
        let mut next = values.iter();
        for &d in defs {
            if d >= self.value_at {
                out.push(conv(*next.next().ok_or("fewer values than its levels say")?));
            } else if d >= self.item_from {
                out.push(f64::NAN);
            } else {
                return Err("a list boundary inside a row".into());
            }
        }
        Ok(Some(out))
    }
}

/// The bytes the column's pages are read from.
enum Chunks {
    File(Arc<File>),
    Bytes(Arc<bytes::Bytes>),
}

/// The column reader of one row group, by the elevations' physical type,
/// with its reused value buffer.
enum Typed {
    F32(ColumnReaderImpl<FloatType>, Vec<f32>),
    F64(ColumnReaderImpl<DoubleType>, Vec<f64>),
}

/// One elevation column of a wide inventory, a run at a time.
pub(super) struct ElevationColumn {
    /// The column's name, for messages.
    name: String,
    chunks: Chunks,
    metadata: Arc<ParquetMetaData>,
    descr: ColumnDescPtr,
    leaf: usize,
    levels: ListLevels,
    /// The unit's factor to metres.
    scale: f64,
    /// Row groups still to open.
    groups: VecDeque<usize>,
    reader: Option<Typed>,
    /// Rows of the open row group not yet read or skipped.
    rows_left: usize,
    /// The open row group, and the levels read from it while none was
    /// skipped (at its end they must be all the column chunk holds).
    group: usize,
    group_levels: Option<u64>,
    /// With a selection: the rows to skip and to read, over the chosen row groups in order.
    plan: Option<VecDeque<RowSelector>>,
    defs: Vec<i16>,
    reps: Vec<i16>,
}

impl ElevationColumn {
    /// The column under top-level field `root`, in metres by `scale`; with
    /// a `selection`, the chosen row groups' selected rows only (`metadata`
    /// then with its page index, so that pages of skipped rows are not read).
    pub(super) fn open(
        path: &Path,
        source: &Source,
        metadata: Arc<ParquetMetaData>,
        root: usize,
        scale: f64,
        selection: Option<(Vec<usize>, RowSelection)>,
    ) -> Result<Self, InputError> {
        let schema = metadata.file_metadata().schema_descr_ptr();
        let name = schema.root_schema().get_fields().get(root).map_or("?".to_string(), |f| f.name().to_string());
        let unreadable = |why: &str| InputError::column(path, &name, why.to_string());
        let leaf =
            super::single_leaf(&schema, root).ok_or_else(|| unreadable("is not a list of numbers (it has no single leaf column)"))?;
        let levels = ListLevels::of(schema.get_column_root(leaf))
            .ok_or_else(|| unreadable("is not a list of numbers in a layout this reader knows (a list of one primitive)"))?;
        let descr = schema.column(leaf);
        if descr.max_rep_level() != 1 || descr.max_def_level() != levels.value_at {
            return Err(unreadable("has list levels this reader does not know (a list nested in another?)"));
        }
        let chunks = match source {
            Source::File => Chunks::File(Arc::new(crate::io::plumbing::checked::open_file(path)?)),
            Source::Bytes(b) => Chunks::Bytes(Arc::new(b.clone())),
        };
        let (groups, plan) = match selection {
            Some((groups, s)) => (groups.into(), Some(VecDeque::from(s))),
            None => ((0..metadata.num_row_groups()).collect(), None),
        };
        Ok(ElevationColumn {
            name: crate::io::printable(&name).into_owned(),
            chunks,
            metadata,
            descr,
            leaf,
            levels,
            scale,
            groups,
            reader: None,
            rows_left: 0,
            group: 0,
            group_levels: None,
            plan,
            defs: Vec::new(),
            reps: Vec::new(),
        })
    }

    /// The next run's elevations, `Ok(None)` after the last. An error is
    /// the decoder's (damaged data), naming the column: the caller names
    /// the row group.
    pub(super) fn next_run(&mut self) -> Result<Option<Elevations>, String> {
        self.next().map_err(|e| format!("column {}: {e}", self.name))
    }

    fn next(&mut self) -> Result<Option<Elevations>, String> {
        while let Some(plan) = self.plan.as_mut() {
            let Some(s) = plan.front_mut() else { return Ok(None) };
            if s.row_count > 0 && !s.skip {
                s.row_count -= 1;
                break;
            }
            let (n, skip) = (s.row_count, s.skip);
            plan.pop_front();
            if skip {
                self.skip(n)?;
            }
        }
        if !self.open_group()? {
            return match self.plan {
                Some(_) => Err("fewer rows than the selection".into()),
                None => Ok(None),
            };
        }
        self.read_run().map(Some)
    }

    /// Opens the next row group with rows left, if none is open: `false` when none is left.
    fn open_group(&mut self) -> Result<bool, String> {
        while self.reader.is_none() || self.rows_left == 0 {
            self.reader = None;
            let Some(g) = self.groups.pop_front() else { return Ok(false) };
            let group = self.metadata.row_group(g);
            self.rows_left = group.num_rows().max(0) as usize;
            (self.group, self.group_levels) = (g, Some(0));
            let column = group.column(self.leaf);
            let locations = self.plan.as_ref().and_then(|_| self.metadata.page_index_for_row_group(g).page_locations(self.leaf).cloned());
            let props = Arc::new(ReaderProperties::builder().build());
            let pages: Box<dyn PageReader> = match &self.chunks {
                Chunks::File(f) => {
                    Box::new(SerializedPageReader::new_with_properties(f.clone(), column, self.rows_left, locations, props).map_err(msg)?)
                }
                Chunks::Bytes(b) => {
                    Box::new(SerializedPageReader::new_with_properties(b.clone(), column, self.rows_left, locations, props).map_err(msg)?)
                }
            };
            self.reader = Some(match get_column_reader(self.descr.clone(), pages) {
                ColumnReader::FloatColumnReader(r) => Typed::F32(r, Vec::new()),
                ColumnReader::DoubleColumnReader(r) => Typed::F64(r, Vec::new()),
                _ => return Err(format!("elevations stored as {}, expected FLOAT or DOUBLE", self.descr.physical_type())),
            });
        }
        Ok(true)
    }

    /// Skips `n` rows (a selection's), across row groups.
    fn skip(&mut self, mut n: usize) -> Result<(), String> {
        while n > 0 {
            if !self.open_group()? {
                return Err("fewer rows than the selection".into());
            }
            let k = n.min(self.rows_left);
            if k < self.rows_left {
                let skipped = match self.reader.as_mut().expect("opened") {
                    Typed::F32(r, _) => r.skip_records(k),
                    Typed::F64(r, _) => r.skip_records(k),
                }
                .map_err(msg)?;
                if skipped != k {
                    return Err(format!("skipped {skipped} of {k} rows: the column holds fewer rows than its row group"));
                }
            }
            // Skipping a group's last rows: the group is done without reading them.
            self.rows_left -= k;
            self.group_levels = None;
            n -= k;
        }
        Ok(())
    }

    /// Reads the open group's next row.
    fn read_run(&mut self) -> Result<Elevations, String> {
        self.defs.clear();
        self.reps.clear();
        let (defs, reps, levels, scale) = (&mut self.defs, &mut self.reps, self.levels, self.scale);
        let (records, read) = match self.reader.as_mut().expect("opened") {
            Typed::F32(r, values) => {
                values.clear();
                let (records, _, read) = r.read_records(1, Some(defs), Some(reps), values).map_err(msg)?;
                (records, read)
            }
            Typed::F64(r, values) => {
                values.clear();
                let (records, _, read) = r.read_records(1, Some(defs), Some(reps), values).map_err(msg)?;
                (records, read)
            }
        };
        // A row ends at the next row's first level, the last row of a group at the group's end.
        if records != 1 && !(records == 0 && read > 0 && self.rows_left == 1) {
            return Err(format!("the column ends {} rows before its row group", self.rows_left));
        }
        if self.reps.first() != Some(&0) {
            return Err("a row that does not begin a list (its first repetition level is not 0)".into());
        }
        self.rows_left -= 1;
        // A group read whole holds no levels beyond its rows' (else its rows were miscounted).
        if let Some(n) = self.group_levels.as_mut() {
            *n += read as u64;
            let chunk = self.metadata.row_group(self.group).column(self.leaf).num_values().max(0) as u64;
            if self.rows_left == 0 && *n != chunk {
                return Err(format!("its rows hold {n} values, the column chunk {chunk}: the rows are miscounted"));
            }
        }
        match self.reader.as_ref().expect("opened") {
            Typed::F32(_, values) => levels.assemble(&self.defs, values, |v| v as f64 * scale),
            Typed::F64(_, values) => levels.assemble(&self.defs, values, |v| v * scale),
        }
    }
}

fn msg(e: ParquetError) -> String {
    e.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use parquet::schema::parser::parse_message_type;

    fn levels_of(message: &str) -> Option<ListLevels> {
        let schema = parse_message_type(message).unwrap();
        ListLevels::of(&schema.get_fields()[0])
    }

    #[test]
    fn list_levels_of_each_list_layout() {
        let three = levels_of("message m { optional group e (LIST) { repeated group list { optional float item; } } }");
        assert_eq!(three, Some(ListLevels { null_below: 1, item_from: 2, value_at: 3 }));
        let required_items = levels_of("message m { optional group e (LIST) { repeated group list { required double item; } } }");
        assert_eq!(required_items, Some(ListLevels { null_below: 1, item_from: 2, value_at: 2 }));
        let required_list = levels_of("message m { required group e (LIST) { repeated group list { optional float item; } } }");
        assert_eq!(required_list, Some(ListLevels { null_below: 0, item_from: 1, value_at: 2 }));
        let two_level = levels_of("message m { optional group e (LIST) { repeated float item; } }");
        assert_eq!(two_level, Some(ListLevels { null_below: 1, item_from: 2, value_at: 2 }));
        let repeated_root = levels_of("message m { repeated float e; }");
        assert_eq!(repeated_root, Some(ListLevels { null_below: 0, item_from: 1, value_at: 1 }));
        assert_eq!(levels_of("message m { optional float e; }"), None);
        let of_structs = "message m { optional group e (LIST) { repeated group list { optional group item { optional float a; } } } }";
        assert_eq!(levels_of(of_structs), None);
    }

    #[test]
    fn assemble_null_empty_and_null_items() {
        let l = ListLevels { null_below: 1, item_from: 2, value_at: 3 };
        let id = |v: f32| v as f64;
        assert_eq!(l.assemble(&[0], &[] as &[f32], id), Ok(None));
        assert_eq!(l.assemble(&[1], &[] as &[f32], id), Ok(Some(vec![])));
        let one_null = l.assemble(&[2], &[] as &[f32], id).unwrap().unwrap();
        assert!(one_null.len() == 1 && one_null[0].is_nan());
        let mixed = l.assemble(&[3, 2, 3], &[1.5f32, 2.5], |v| v as f64 * 2.0).unwrap().unwrap();
        assert_eq!((mixed[0], mixed[2]), (3.0, 5.0));
        assert!(mixed[1].is_nan());
        assert!(l.assemble(&[3, 1, 3], &[1.0f32, 2.0], id).is_err());
        assert_eq!(l.assemble(&[3, 3], &[1.0f32, 2.0], id), Ok(Some(vec![1.0, 2.0])));
    }
}
