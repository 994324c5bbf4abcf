//! A Parquet writer that encodes a batch's columns in parallel (one
//! `ArrowColumnWriter` per leaf column, on a small rayon pool of its own),
//! then splices the finished column chunks in order, each page header
//! carrying its page's CRC32: the file `ArrowWriter` writes, with checksums,
//! in one pass and a fraction of the writer thread's time. The file's own
//! CRC32 is taken as its bytes pass, for the result set's manifest.

use std::collections::HashMap;
use std::fs::File;
use std::io::Write;
use std::sync::{Arc, Mutex, OnceLock};

use arrow_array::RecordBatch;
use arrow_schema::{Schema, SchemaRef};
use bytes::Bytes;
use parquet::arrow::arrow_writer::{
    compute_leaves, ArrowColumnChunk, ArrowColumnWriter, ArrowLeafColumn, ArrowRowGroupWriterFactory, PageKey, PageStore, PageStoreArgs,
    PageStoreFactory,
};
use parquet::arrow::{encode_arrow_schema, ArrowSchemaConverter, ARROW_SCHEMA_META_KEY};
use parquet::column::writer::ColumnCloseResult;
use parquet::errors::{ParquetError, Result};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use rayon::prelude::*;

/// The encoding pool, shared by every writer of the process. Not the global
/// pool: the computation's workers may be waiting on the writer, and the
/// writer must not wait on them.
fn pool() -> &'static rayon::ThreadPool {
    static POOL: OnceLock<rayon::ThreadPool> = OnceLock::new();
    POOL.get_or_init(|| {
        let n = std::thread::available_parallelism().map_or(2, |n| n.get()).min(8);
        rayon::ThreadPoolBuilder::new().num_threads(n).thread_name(|i| format!("trri-encode-{i}")).build().expect("an encoding thread pool")
    })
}

/// CPU time the encoding threads have used so far [s] (every writer of the process).
pub fn encode_cpu_seconds() -> f64 {
    pool().broadcast(|_| crate::usage::thread_cpu_seconds()).into_iter().sum()
}

/// One column chunk's serialized pages, as its column writer produced them.
type PageBlobs = Arc<Mutex<Vec<Bytes>>>;

/// Keeps each column chunk's page blobs where the splice can take them
/// (the Arrow writer's own splice copies them out with the headers as
/// encoded, without checksums): per leaf column of the open row group.
#[derive(Debug, Default)]
struct CapturedPages {
    columns: Mutex<Vec<PageBlobs>>,
}

impl CapturedPages {
    /// The blobs of leaf column `k` of the open row group, taken.
    fn take(&self, k: usize) -> Result<Vec<Bytes>> {
        let columns = self.columns.lock().unwrap_or_else(|p| p.into_inner());
        let blobs = columns.get(k).ok_or_else(|| ParquetError::General(format!("no pages captured for leaf column {k}")))?;
        let taken = std::mem::take(&mut *blobs.lock().unwrap_or_else(|p| p.into_inner()));
        Ok(taken)
    }
}

impl PageStoreFactory for CapturedPages {
    fn create(&self, args: &PageStoreArgs<'_>) -> Result<Box<dyn PageStore>> {
        let blobs = PageBlobs::default();
        let mut columns = self.columns.lock().unwrap_or_else(|p| p.into_inner());
        let k = args.column_index();
        if columns.len() <= k {
            columns.resize_with(k + 1, PageBlobs::default);
        }
        columns[k] = Arc::clone(&blobs);
        Ok(Box::new(CapturingStore { blobs, bytes: 0 }))
    }
}

/// A column writer's page store: its blobs kept, in order, for the checksumming splice.
struct CapturingStore {
    blobs: PageBlobs,
    bytes: usize,
}

impl PageStore for CapturingStore {
    fn put(&mut self, value: Bytes) -> Result<PageKey> {
        self.bytes += value.len();
        let mut blobs = self.blobs.lock().unwrap_or_else(|p| p.into_inner());
        blobs.push(value);
        Ok(PageKey::new(blobs.len() as u64 - 1))
    }

    fn take(&mut self, _key: PageKey) -> Result<Bytes> {
        Err(ParquetError::General("internal error: a captured chunk is spliced with its checksums, not by the Arrow writer".into()))
    }

    fn memory_size(&self) -> usize {
        self.bytes
    }
}

/// A file being written, with the CRC32 and length of what has passed.
struct HashingFile {
    file: File,
    crc: crc32fast::Hasher,
    bytes: u64,
}

impl Write for HashingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.crc.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// Asks the kernel to start writing `file`'s dirty pages to disk, without
/// waiting for the writes to finish (it may wait for room in a congested
/// device queue; on NFS it sends the writes at once). Only a head start for
/// the fsync that makes a result set durable (`publish`), so a failure here
/// is of no consequence.
fn start_writeback(file: &File) {
    #[cfg(target_os = "linux")]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: the descriptor is open for the call's duration (borrowed from `file`); the call reads no memory of ours.
        let _ = unsafe { libc::sync_file_range(file.as_raw_fd(), 0, 0, libc::SYNC_FILE_RANGE_WRITE) };
    }
    #[cfg(not(target_os = "linux"))]
    let _ = file;
}

/// What a closed [`ParallelWriter`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WrittenFile {
    /// CRC32 of the whole file.
    pub crc32: u32,
    pub bytes: u64,
}

pub struct ParallelWriter {
    file: SerializedFileWriter<HashingFile>,
    pages: Arc<CapturedPages>,
    schema: SchemaRef,
    factory: ArrowRowGroupWriterFactory,
    /// The open row group's column writers and its rows so far.
    columns: Option<Vec<ArrowColumnWriter>>,
    rows_in_group: usize,
    row_groups: usize,
    max_rows_per_group: usize,
}

impl ParallelWriter {
    pub fn try_new(file: File, schema: SchemaRef, props: WriterProperties, max_rows_per_group: usize) -> Result<Self> {
        let props = Arc::new(props);
        let parquet_schema = ArrowSchemaConverter::new().with_coerce_types(props.coerce_types()).convert(&schema)?;
        let file = HashingFile { file, crc: crc32fast::Hasher::new(), bytes: 0 };
        let file = SerializedFileWriter::new(file, parquet_schema.root_schema_ptr(), props)?;
        let pages = Arc::new(CapturedPages::default());
        let factory = ArrowRowGroupWriterFactory::try_new(&file, Arc::clone(&schema))?
            .with_page_store_factory(Arc::clone(&pages) as Arc<dyn PageStoreFactory>);
        Ok(ParallelWriter {
            file,
            pages,
            schema,
            factory,
            columns: None,
            rows_in_group: 0,
            row_groups: 0,
            max_rows_per_group: max_rows_per_group.max(1),
        })
    }

    /// Encodes a batch, starting a new row group every `max_rows_per_group` rows.
    pub fn write(&mut self, batch: &RecordBatch) -> Result<()> {
        let mut offset = 0;
        while offset < batch.num_rows() {
            let take = (self.max_rows_per_group - self.rows_in_group).min(batch.num_rows() - offset);
            let part = batch.slice(offset, take);
            if self.columns.is_none() {
                self.columns = Some(self.factory.create_column_writers(self.row_groups)?);
            }
            let mut leaves: Vec<ArrowLeafColumn> = Vec::new();
            for (field, array) in self.schema.fields().iter().zip(part.columns()) {
                leaves.extend(compute_leaves(field, array)?);
            }
            let columns = self.columns.as_mut().expect("opened above");
            if columns.len() != leaves.len() {
                return Err(ParquetError::General(format!("{} leaf columns for {} writers", leaves.len(), columns.len())));
            }
            pool().install(|| columns.par_iter_mut().zip(leaves.par_iter()).try_for_each(|(w, leaf)| w.write(leaf)))?;
            self.rows_in_group += take;
            offset += take;
            if self.rows_in_group == self.max_rows_per_group {
                self.close_row_group()?;
            }
        }
        Ok(())
    }

    /// Finishes the open row group's chunks in parallel, checksums their
    /// pages (in parallel too) and appends them in column order.
    fn close_row_group(&mut self) -> Result<()> {
        let Some(columns) = self.columns.take() else { return Ok(()) };
        let chunks: Vec<ArrowColumnChunk> =
            pool().install(|| columns.into_par_iter().map(ArrowColumnWriter::close).collect::<Result<_>>())?;
        let captured: Vec<(Vec<Bytes>, ColumnCloseResult)> =
            chunks.iter().enumerate().map(|(k, chunk)| Ok((self.pages.take(k)?, chunk.close().clone()))).collect::<Result<_>>()?;
        // The chunks hold no pages (the captured store has them).
        drop(chunks);
        let spliced: Vec<(Bytes, ColumnCloseResult)> = pool().install(|| {
            captured
                .into_par_iter()
                .map(|(blobs, close)| crate::io::plumbing::page_crc::checksum_encoded_chunk(&blobs, close))
                .collect::<Result<_>>()
        })?;
        let mut group = self.file.next_row_group()?;
        for (bytes, close) in spliced {
            group.append_column(&bytes, close)?;
        }
        group.close()?;
        self.rows_in_group = 0;
        self.row_groups += 1;
        // The group's bytes on their way to disk now, not at publication's
        // fsync: that then waits for the last group alone.
        self.file.flush()?;
        start_writeback(&self.file.inner().file);
        Ok(())
    }

    /// Closes the file with `value` under `key` in its footer's key-value
    /// metadata, and `schema` (the one readers are to see: plain strings
    /// where the writer's are dictionaries) embedded as Arrow's, the same
    /// entry in its metadata (readers that show a schema's metadata, pyarrow,
    /// polars and DuckDB, then show it).
    pub fn close_with(mut self, schema: &Schema, key: &str, value: &str) -> Result<WrittenFile> {
        self.file.append_key_value_metadata(KeyValue::new(key.to_string(), value.to_string()));
        let with_value = schema.clone().with_metadata(HashMap::from([(key.to_string(), value.to_string())]));
        self.file.append_key_value_metadata(KeyValue::new(ARROW_SCHEMA_META_KEY.to_string(), encode_arrow_schema(&with_value)));
        self.close()
    }

    /// Closes the last row group and writes the footer (through to the
    /// kernel); returns the file's CRC32 and length.
    pub fn close(mut self) -> Result<WrittenFile> {
        self.close_row_group()?;
        let out = self.file.into_inner()?;
        Ok(WrittenFile { crc32: out.crc.finalize(), bytes: out.bytes })
    }
}
