//! Opening a Parquet file defensively: its footer's counts checked, every
//! page header read before decoding, and a decoder panic on corrupt data
//! turned into an error naming the file (inventories, segment and variants
//! tables).

use std::fs::File;
use std::path::Path;

use arrow_array::RecordBatch;
use parquet::arrow::arrow_reader::{ArrowReaderOptions, ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder, RowSelection};
use parquet::arrow::ProjectionMask;
use parquet::file::metadata::PageIndexPolicy;
use parquet::file::reader::ChunkReader;

use crate::io::InputError;

/// Where an inventory's bytes are: a file, or bytes in memory (fuzzing, tests).
#[derive(Clone)]
pub(crate) enum Source {
    File,
    Bytes(bytes::Bytes),
}

/// A reader of `roots` over `bytes`, in batches of `batch` rows; with a
/// `selection`, of those rows only, using the page index to skip pages no
/// selected row is on.
pub(crate) fn reader_of<T: ChunkReader + 'static>(
    path: &Path,
    bytes: T,
    roots: &[usize],
    batch: usize,
    selection: Option<(Vec<usize>, RowSelection)>,
) -> Result<ParquetRecordBatchReader, InputError> {
    let policy = if selection.is_some() { PageIndexPolicy::Optional } else { PageIndexPolicy::Skip };
    let options = ArrowReaderOptions::new().with_page_index_policy(policy);
    let damaged = || InputError::file(path, "corrupt Parquet metadata: the decoder could not read it; the file is damaged");
    let builder = match crate::io::plumbing::guard::decode(|| ParquetRecordBatchReaderBuilder::try_new_with_options(bytes, options)) {
        Ok(Ok(b)) => b,
        Ok(Err(e)) => return Err(InputError::file(path, format!("cannot read: {e}"))),
        Err(_) => return Err(damaged()),
    };
    let mask = ProjectionMask::roots(builder.parquet_schema(), roots.iter().copied());
    let builder = builder.with_projection(mask).with_batch_size(batch);
    let builder = match selection {
        Some((groups, s)) => builder.with_row_groups(groups).with_row_selection(s),
        None => builder,
    };
    match crate::io::plumbing::guard::decode(|| builder.build()) {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(InputError::file(path, format!("cannot read: {e}"))),
        Err(_) => Err(damaged()),
    }
}

/// The footer of `source` with its page index where the file has one (a
/// selection's readers skip the pages no selected row is on).
pub(crate) fn metadata_with_page_index(
    path: &Path,
    source: &Source,
) -> Result<std::sync::Arc<parquet::file::metadata::ParquetMetaData>, InputError> {
    fn footer<T: ChunkReader + 'static>(
        bytes: T,
    ) -> Result<Result<std::sync::Arc<parquet::file::metadata::ParquetMetaData>, parquet::errors::ParquetError>, String> {
        let options = ArrowReaderOptions::new().with_page_index_policy(PageIndexPolicy::Optional);
        crate::io::plumbing::guard::decode(|| {
            ParquetRecordBatchReaderBuilder::try_new_with_options(bytes, options).map(|b| b.metadata().clone())
        })
    }
    let built = match source {
        Source::File => footer(open_file(path)?),
        Source::Bytes(b) => footer(b.clone()),
    };
    match built {
        Ok(Ok(m)) => Ok(m),
        Ok(Err(e)) => Err(InputError::file(path, format!("cannot read: {e}"))),
        Err(_) => Err(InputError::file(path, "corrupt Parquet metadata: the decoder could not read it; the file is damaged")),
    }
}

/// Opens an input file; a process out of file handles is told so (and how to raise the limit).
pub(crate) fn open_file(path: &Path) -> Result<File, InputError> {
    File::open(path).map_err(|e| {
        crate::io::too_many_open_files(path, &e.to_string()).unwrap_or_else(|| InputError::file(path, format!("cannot open: {e}")))
    })
}

pub(crate) fn open_builder(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>, InputError> {
    builder_of(path, open_file(path)?)
}

/// A reader builder over any bytes; a footer the decoder cannot read (by
/// error or by panic) is an error naming the file.
pub(crate) fn builder_of<T: ChunkReader + 'static>(path: &Path, bytes: T) -> Result<ParquetRecordBatchReaderBuilder<T>, InputError> {
    let not_parquet = |why: String| {
        InputError::file(path, format!("not a readable Parquet file ({why}); inventories are Parquet files, see `trri import` for ERD/CSV"))
    };
    match crate::io::plumbing::guard::decode(|| ParquetRecordBatchReaderBuilder::try_new(bytes)) {
        Ok(Ok(b)) => {
            check_row_counts(b.metadata()).map_err(|why| not_parquet(format!("corrupt footer metadata: {why}")))?;
            Ok(b)
        }
        Ok(Err(e)) => Err(crate::io::too_many_open_files(path, &e.to_string()).unwrap_or_else(|| not_parquet(e.to_string()))),
        Err(_panic) => Err(not_parquet("corrupt footer metadata: the decoder could not read it".to_string())),
    }
}

/// The footer's row counts agree: no row group or column chunk claims a
/// negative count, and the row groups add up to the file's rows. (Fuzzing:
/// a row group of -1 rows made the decoder ask for 5.4 GB.)
pub(crate) fn check_row_counts(metadata: &parquet::file::metadata::ParquetMetaData) -> Result<(), String> {
    let mut total = 0i64;
    for (g, group) in metadata.row_groups().iter().enumerate() {
        if group.num_rows() < 0 {
            return Err(format!("row group {g} claims {} rows", group.num_rows()));
        }
        if let Some(c) = group.columns().iter().find(|c| c.num_values() < 0) {
            return Err(format!("row group {g} claims {} values in column {}", c.num_values(), c.column_path()));
        }
        total = total.saturating_add(group.num_rows());
    }
    let claimed = metadata.file_metadata().num_rows();
    if total != claimed {
        return Err(format!("its row groups hold {total} rows, the file claims {claimed}"));
    }
    Ok(())
}

/// Record batches of a reader, a decoder panic ending them with an error naming the file.
pub(crate) fn guarded_batches(
    path: &Path,
    mut reader: ParquetRecordBatchReader,
) -> impl Iterator<Item = Result<RecordBatch, InputError>> + '_ {
    let mut done = false;
    std::iter::from_fn(move || {
        if done {
            return None;
        }
        let next = match crate::io::plumbing::guard::decode(|| reader.next()) {
            Ok(n) => n.map(|b| b.map_err(|e| e.to_string())),
            Err(_panic) => Some(Err("the decoder could not read it".to_string())),
        };
        if matches!(next, Some(Err(_)) | None) {
            done = true;
        }
        next.map(|b| {
            b.map_err(|why| {
                InputError::file(path, format!("corrupt or truncated Parquet data ({why}); the file is damaged: re-export or re-copy it"))
            })
        })
    })
}

/// Checks every page header of the columns that will be read, so that a
/// corrupt header cannot make the decoder allocate what it claims.
pub(crate) fn check_pages(
    path: &Path,
    source: &Source,
    metadata: &parquet::file::metadata::ParquetMetaData,
    roots: &[usize],
) -> Result<(), InputError> {
    let schema = metadata.file_metadata().schema_descr();
    let file = match source {
        Source::File => Some(open_file(path)?),
        Source::Bytes(_) => None,
    };
    for (g, group) in metadata.row_groups().iter().enumerate() {
        for (k, column) in group.columns().iter().enumerate() {
            if !roots.contains(&schema.get_column_root_idx(k)) {
                continue;
            }
            let checked = match source {
                Source::Bytes(b) => crate::io::plumbing::page_crc::check_chunk_pages(b, column),
                Source::File => crate::io::plumbing::page_crc::check_chunk_pages(file.as_ref().expect("opened for a file source"), column),
            };
            checked.map_err(|why| {
                InputError::column(
                    path,
                    schema.column(k).path().parts().first().map_or("?", String::as_str),
                    format!("corrupt Parquet data in row group {g}: {why}; the file is damaged: re-export or re-copy it"),
                )
            })?;
        }
    }
    Ok(())
}

/// Whether decoding `column` (a root column index) of `row_group` fails, by error or panic.
pub(crate) fn column_fails<T: ChunkReader + 'static>(builder: ParquetRecordBatchReaderBuilder<T>, row_group: usize, column: usize) -> bool {
    let mask = ProjectionMask::roots(builder.parquet_schema(), [column]);
    crate::io::plumbing::guard::decode(move || match builder.with_row_groups(vec![row_group]).with_projection(mask).build() {
        Ok(reader) => reader.into_iter().any(|b| b.is_err()),
        Err(_) => true,
    })
    .unwrap_or(true)
}
