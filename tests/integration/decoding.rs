//! A wide inventory's elevations, decoded a run at a time from the Parquet
//! levels (issue 24), are Arrow's list reader's values exactly: null lists,
//! empty lists and null items; runs across pages and row groups; float32
//! and float64; dictionary pages or none; and a shard's selection, whose
//! skipped rows are other runs' pages.

use std::sync::Arc;

use arrow_array::builder::{Float32Builder, Float64Builder, ListBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type};
use arrow_array::{Array, ArrayRef, Float64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::file::properties::WriterProperties;

/// A run's samples of one path: `None` a null list, NaN a null item.
type Path = Option<Vec<f64>>;

/// 57 runs of 0 to 2 999 samples: every fifth left path has null items,
/// run 3's left list is null, run 4's right one empty, run 5's both null.
fn inventory() -> RecordBatch {
    let n = 57;
    let mut left = ListBuilder::new(Float32Builder::new()).with_field(Field::new("item", DataType::Float32, true));
    let mut right = ListBuilder::new(Float64Builder::new()).with_field(Field::new("item", DataType::Float64, true));
    let mut seed = 0x2545_f491u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    for r in 0..n {
        let len = (next() % 3000) as usize;
        for (path, nulls) in [(0, r % 5 == 0), (1, false)] {
            let null_list = (path == 0 && (r == 3 || r == 5)) || (path == 1 && r == 5);
            let empty = path == 1 && r == 4;
            let values: Vec<Option<f64>> = (0..if empty { 0 } else { len })
                .map(|i| (!(nulls && next() % 7 == 0)).then(|| (next() % 20_000) as f64 / 7.0 - 1000.0 + i as f64 * 1e-3))
                .collect();
            match path {
                0 => {
                    for v in &values {
                        left.values().append_option(v.map(|v| v as f32));
                    }
                    left.append(!null_list);
                }
                _ => {
                    for v in &values {
                        right.values().append_option(*v);
                    }
                    right.append(!null_list);
                }
            }
        }
    }
    let unit = |u: &str| std::collections::HashMap::from([("unit".to_string(), u.to_string())]);
    let (left, right): (ArrayRef, ArrayRef) = (Arc::new(left.finish()), Arc::new(right.finish()));
    let schema = Schema::new(vec![
        Field::new("run_id", DataType::Utf8, false),
        Field::new("dx_m", DataType::Float64, false),
        Field::new("left_elev", left.data_type().clone(), true).with_metadata(unit("mm")),
        Field::new("right_elev", right.data_type().clone(), true).with_metadata(unit("m")),
    ]);
    let ids = StringArray::from_iter_values((0..n).map(|r| format!("run-{r:02}")));
    RecordBatch::try_new(Arc::new(schema), vec![Arc::new(ids), Arc::new(Float64Array::from(vec![0.25; n])), left, right]).unwrap()
}

fn write(batch: &RecordBatch, props: WriterProperties) -> bytes::Bytes {
    let mut buf = Vec::new();
    let mut w = ArrowWriter::try_new(&mut buf, batch.schema(), Some(props)).unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
    bytes::Bytes::from(buf)
}

/// Each run's paths as Arrow's list reader decodes them, converted as the engine always did.
fn by_arrow(bytes: &bytes::Bytes) -> Vec<(String, Path, Path)> {
    let reader = ParquetRecordBatchReaderBuilder::try_new(bytes.clone()).unwrap().build().unwrap();
    let mut runs = Vec::new();
    for b in reader {
        let b = b.unwrap();
        let ids = b.column(0).as_string::<i32>();
        let path = |col: usize, i: usize, scale: f64| -> Path {
            let list = b.column(col).as_list::<i32>();
            if list.is_null(i) {
                return None;
            }
            let items = list.value(i);
            let conv = |k: usize, v: f64| if items.is_null(k) { f64::NAN } else { v * scale };
            Some(match items.data_type() {
                DataType::Float32 => {
                    items.as_primitive::<Float32Type>().values().iter().enumerate().map(|(k, &v)| conv(k, v as f64)).collect()
                }
                _ => items.as_primitive::<Float64Type>().values().iter().enumerate().map(|(k, &v)| conv(k, v)).collect(),
            })
        };
        for i in 0..b.num_rows() {
            runs.push((ids.value(i).to_string(), path(2, i, 1e-3), path(3, i, 1.0)));
        }
    }
    runs
}

fn same(a: &Path, b: &Path) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
        _ => false,
    }
}

/// The engine's reader over `bytes`, with `keep` selecting the runs it decodes.
fn check(label: &str, bytes: bytes::Bytes, keep: Option<&dyn Fn(&str) -> bool>) {
    let expected = by_arrow(&bytes);
    let mut reader = trri::io::inventory::InventoryReader::from_bytes(std::path::Path::new(label), bytes, None).unwrap();
    if let Some(keep) = keep {
        assert!(reader.select_runs(&|id, _| keep(id)).unwrap(), "{label}: the selection is used");
    }
    let items: Vec<_> = reader.map(|i| i.unwrap()).collect();
    assert_eq!(items.len(), expected.len(), "{label}: runs");
    let mut decoded = 0;
    for (item, (id, left, right)) in items.iter().zip(&expected) {
        assert_eq!(&item.run_id, id, "{label}: run order");
        match &item.run {
            Ok(run) => {
                assert!(same(&run.left, left) && same(&run.right, right), "{label}: run {id} differs from Arrow's reading");
                decoded += 1;
            }
            Err(e) if e == trri::io::inventory::NOT_SELECTED => assert!(!keep.unwrap()(id), "{label}: run {id} was selected"),
            Err(e) => assert!(left.is_none() && right.is_none(), "{label}: run {id}: {e}"),
        }
    }
    assert!(decoded > 10, "{label}: {decoded} runs decoded");
}

#[test]
fn elevations_read_by_levels_are_arrows_values_exactly() {
    let batch = inventory();
    let pages = |dictionary: bool| {
        WriterProperties::builder()
            .set_max_row_group_row_count(Some(7))
            .set_data_page_size_limit(2048)
            .set_write_batch_size(256)
            .set_dictionary_enabled(dictionary)
            .build()
    };
    let plain = write(&batch, pages(false));
    let dictionary = write(&batch, pages(true));
    let whole = write(&batch, WriterProperties::builder().build());
    let pages_of = |b: &bytes::Bytes| {
        let reader = parquet::file::serialized_reader::SerializedFileReader::new(b.clone()).unwrap();
        parquet::file::reader::FileReader::metadata(&reader).num_row_groups()
    };
    assert!(pages_of(&plain) > 5, "several row groups");
    for (label, bytes) in [("small pages", &plain), ("dictionary pages", &dictionary), ("one row group", &whole)] {
        check(label, bytes.clone(), None);
        // A shard: every third run, and a stretch, so that skips span pages and row groups.
        let keep = |id: &str| {
            let r: usize = id[4..].parse().unwrap();
            r % 3 == 1 || (20..34).contains(&r)
        };
        check(&format!("{label}, selected"), bytes.clone(), Some(&keep));
    }
}
