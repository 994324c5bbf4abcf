//! How every Parquet file of a result set is encoded: zstd, dictionaries
//! where values repeat, row groups of at most 131 072 rows.

use arrow_schema::Field;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

use super::schema;

/// Rows per row group: 131 072, about DuckDB's own (122 880). A row
/// group's encoded pages wait in memory until it closes and is written, so
/// with a million rows a job's responses reached the file only at its end,
/// one core writing them and the disk then flushing them while the other
/// idled (the last 10 % of a fleet-only spectral job); now all but the last
/// group go out, and start to disk ([`ParallelWriter`]), as the job runs.
///
/// [`ParallelWriter`]: crate::io::plumbing::column_writer::ParallelWriter
pub(crate) const MAX_ROW_GROUP_ROWS: usize = 1 << 17;

/// How both result files are encoded (the merged files of `trri merge` too).
pub(crate) fn writer_properties(fields: &[Field]) -> WriterProperties {
    let mut props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(1).expect("valid level")))
        .set_dictionary_enabled(true)
        .set_max_row_group_row_count(Some(MAX_ROW_GROUP_ROWS));
    // The indices are nearly all distinct: a dictionary would be built,
    // hashed and abandoned for every page of them. Ids, stations, speeds
    // and strings repeat, and keep theirs.
    for f in fields {
        if schema::lookup(f.name()).is_some_and(|c| c.index) {
            props = props.set_column_dictionary_enabled(parquet::schema::types::ColumnPath::from(f.name().as_str()), false);
        }
    }
    props.build()
}
