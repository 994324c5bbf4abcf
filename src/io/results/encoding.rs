//! How every Parquet file of a result set is encoded: zstd and dictionaries
//! where values repeat, the indices' own bytes (they do not compress), row
//! groups of at most 131 072 rows.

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
    // and strings repeat, and keep theirs. Nor does zstd shrink them (5 %
    // of a fleet's responses, for 5 % of a fleet-only job's CPU time): they
    // are stored as they are, and readers skip decompressing them.
    for f in fields {
        if schema::lookup(f.name()).is_some_and(|c| c.index) {
            let path = parquet::schema::types::ColumnPath::from(f.name().as_str());
            props = props.set_column_dictionary_enabled(path.clone(), false).set_column_compression(path, Compression::UNCOMPRESSED);
        }
    }
    props.build()
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_schema::DataType;
    use parquet::schema::types::ColumnPath;

    #[test]
    fn index_columns_are_stored_uncompressed_without_a_dictionary_and_the_rest_zstd_with_one() {
        let fields = [
            Field::new("run_id", DataType::Utf8, false),
            Field::new("from_m", DataType::Float64, false),
            Field::new("ars_m_per_km", DataType::Float64, true),
            Field::new("iri_left_m_per_km", DataType::Float64, true),
        ];
        let props = writer_properties(&fields);
        for index in ["ars_m_per_km", "iri_left_m_per_km"] {
            let c = ColumnPath::from(index);
            assert_eq!(props.compression(&c), Compression::UNCOMPRESSED, "{index}");
            assert!(!props.dictionary_enabled(&c), "{index}");
        }
        for other in ["run_id", "from_m"] {
            let c = ColumnPath::from(other);
            assert!(matches!(props.compression(&c), Compression::ZSTD(_)), "{other}");
            assert!(props.dictionary_enabled(&c), "{other}");
        }
        assert_eq!(props.max_row_group_row_count(), Some(MAX_ROW_GROUP_ROWS));
    }
}
