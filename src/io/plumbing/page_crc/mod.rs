//! Page CRC32 checksums for the Parquet files the project writes.
//!
//! The Parquet format lets every page header carry a checksum (`PageHeader`
//! field 4, `crc`, an optional i32): the standard CRC32 (polynomial
//! 0x04C11DB7, as in gzip) of the page exactly as stored on disk after its
//! header, i.e. of its `compressed_page_size` bytes, after compression. That
//! covers v1 data pages (levels and values) and dictionary pages, and for v2
//! data pages the levels followed by the values. Readers that verify it
//! (the `parquet` crate with its `crc` feature, Arrow C++/pyarrow with
//! `page_checksum_verification=True`, parquet-java) then catch a flipped bit
//! in the page instead of decoding garbage or failing inside a decompressor.
//!
//! The `parquet` crate verifies these checksums on read but never writes them
//! (`crc: None` in its page writer), and its Thrift types are private. Two
//! ways in, one mechanism ([`checksum_chunk`]): the result writer
//! (`column_writer::ParallelWriter`) hands each column chunk's encoded pages,
//! as its column writer produced them, to [`checksum_encoded_chunk`] before it
//! splices the chunk into the file (no second file, no rewrite); files
//! written by the parquet crate's own writer (`import`, `synth`, `transfer`)
//! go through [`add_page_checksums`], which rewrites a finished file: it walks each column
//! chunk's pages with the small Thrift compact-protocol reader below, re-emits
//! each page header with field 4 set (every other field is copied verbatim),
//! copies the page bytes unchanged and splices the chunk into a new file with
//! [`SerializedFileWriter`] through [`SerializedRowGroupWriter::append_column`],
//! which also rewrites the footer: the column chunk metadata (sizes and page
//! offsets grown by the longer headers) and the offset index (page
//! locations). Column indexes, statistics, the schema, the key/value metadata
//! (`ARROW:schema`, `trri.config`), `created_by` and the format version are
//! carried over. Bloom filters are not (the project writes none), and
//! encrypted files are not supported (their page headers are encrypted).
//!
//! The rewrite's memory is bounded by one column chunk: chunks are read,
//! rewritten and written one at a time (the result writer holds a row
//! group's encoded pages, which it holds anyway).
//!
//! [`SerializedRowGroupWriter::append_column`]: parquet::file::writer::SerializedRowGroupWriter::append_column

use std::fs::File;
use std::io::BufWriter;
use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use bytes::Bytes;
use parquet::column::writer::ColumnCloseResult;
use parquet::errors::ParquetError;
use parquet::file::metadata::{ColumnChunkMetaData, PageIndexPolicy, ParquetMetaData, ParquetMetaDataReader};
use parquet::file::page_index::offset_index::{OffsetIndexMetaData, PageLocation};
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterVersion};
use parquet::file::reader::{ChunkReader, Length};
use parquet::file::writer::SerializedFileWriter;

type Result<T> = std::result::Result<T, ParquetError>;

fn err(msg: impl Into<String>) -> ParquetError {
    ParquetError::General(msg.into())
}

/// What [`add_page_checksums`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PageCrcStats {
    /// Pages (dictionary and data) that now carry a checksum.
    pub pages: u64,
    /// Size of the source file [bytes].
    pub bytes_in: u64,
    /// Size of the rewritten file [bytes].
    pub bytes_out: u64,
}

/// Rewrites a closed Parquet file so that every page header carries the CRC32 of its page bytes.
///
/// `dst` is created (or truncated) and, on error, removed again; it must not
/// be `src`. Page bytes are copied unchanged, so the data read back is the
/// same. A page that already has a checksum keeps it if it matches its bytes;
/// one that does not match is an error (the source is damaged, and a fresh
/// checksum would hide that).
pub fn add_page_checksums(src: &Path, dst: &Path) -> Result<PageCrcStats> {
    if let (Ok(a), Ok(b)) = (src.canonicalize(), dst.canonicalize()) {
        if a == b {
            return Err(err(format!("{}: cannot add page checksums in place (source and destination are the same file)", src.display())));
        }
    }
    let result = rewrite(src, dst);
    if result.is_err() {
        let _ = std::fs::remove_file(dst);
    }
    result
}

fn rewrite(src: &Path, dst: &Path) -> Result<PageCrcStats> {
    let input = File::open(src).map_err(|e| err(format!("{}: cannot open: {e}", src.display())))?;
    let bytes_in = input.len();
    let metadata = ParquetMetaDataReader::new()
        .with_page_index_policy(PageIndexPolicy::Optional)
        .parse_and_finish(&input)
        .map_err(|e| err(format!("{}: cannot read the Parquet footer: {e}", src.display())))?;

    let output = File::create(dst).map_err(|e| err(format!("{}: cannot create: {e}", dst.display())))?;
    let schema = metadata.file_metadata().schema_descr().root_schema_ptr();
    let mut writer = SerializedFileWriter::new(BufWriter::new(output), schema, Arc::new(writer_properties(&metadata)))?;

    let mut pages = 0u64;
    for (rg_idx, row_group) in metadata.row_groups().iter().enumerate() {
        let rows = u64::try_from(row_group.num_rows())
            .map_err(|_| err(format!("{}: row group {rg_idx} has a negative row count", src.display())))?;
        let mut rg_writer = writer.next_row_group()?;
        for (col_idx, column) in row_group.columns().iter().enumerate() {
            let at = || format!("{}: row group {rg_idx}, column '{}'", src.display(), column.column_path());
            let (start, len) = chunk_range(column, bytes_in).map_err(|e| err(format!("{}: {e}", at())))?;
            let chunk = input.get_bytes(start, len)?;
            let page_index = metadata.page_index_for_row_group(rg_idx);
            let rewritten =
                checksum_chunk(&chunk, start, column, page_index.offset_index(col_idx)).map_err(|e| err(format!("{}: {e}", at())))?;
            pages += rewritten.pages;
            let close = ColumnCloseResult {
                bytes_written: rewritten.bytes.len() as u64,
                rows_written: rows,
                metadata: rewritten.metadata,
                bloom_filter: None,
                column_index: page_index.column_index(col_idx).cloned(),
                offset_index: rewritten.offset_index,
            };
            rg_writer.append_column(&Bytes::from(rewritten.bytes), close)?;
        }
        rg_writer.close()?;
    }
    writer.close()?;
    let bytes_out = std::fs::metadata(dst).map_err(|e| err(format!("{}: {e}", dst.display())))?.len();
    Ok(PageCrcStats { pages, bytes_in, bytes_out })
}

/// Properties that reproduce the source's file-level metadata. The encoding
/// settings do not matter: the pages are spliced in already encoded.
fn writer_properties(metadata: &ParquetMetaData) -> WriterProperties {
    let file = metadata.file_metadata();
    let version = if file.version() >= 2 { WriterVersion::PARQUET_2_0 } else { WriterVersion::PARQUET_1_0 };
    let has_offset_index = metadata.page_index().is_some_and(|index| {
        (0..metadata.num_row_groups()).any(|rg| (0..metadata.row_group(rg).num_columns()).any(|c| index.offset_index(rg, c).is_some()))
    });
    let mut builder = WriterProperties::builder()
        .set_writer_version(version)
        .set_key_value_metadata(file.key_value_metadata().cloned())
        .set_sorting_columns(metadata.row_groups().first().and_then(|rg| rg.sorting_columns().cloned()))
        // Without an offset index in the source there is none to write; page
        // statistics would force one on (and they are not computed here anyway).
        .set_offset_index_disabled(!has_offset_index)
        .set_statistics_enabled(EnabledStatistics::Chunk);
    if let Some(created_by) = file.created_by() {
        builder = builder.set_created_by(created_by.to_string());
    }
    builder.build()
}

/// Largest page, decompressed, that a reader accepts [bytes]: writers cut
/// pages at about 1 MiB, so anything near this is a corrupt header (which
/// would make the decoder allocate what it claims).
pub const MAX_PAGE_BYTES: i64 = 256 << 20;

/// Checks, before anything is decoded, that the page headers of a column
/// chunk tile it and claim plausible sizes: each page at most
/// [`MAX_PAGE_BYTES`] decompressed and no more than the footer's total for
/// the chunk. Reads only the headers (a small window per page).
pub fn check_chunk_pages<R: parquet::file::reader::ChunkReader>(
    reader: &R,
    column: &ColumnChunkMetaData,
) -> std::result::Result<(), String> {
    // A chunk the footer places oddly (some writers record a dictionary
    // offset of 0) is left to the decoder, which reads it its own way; one
    // that runs past the end of the file is refused (fuzzing: the decoder
    // read a dictionary page's header from what was there and believed it).
    let (start, len) = match chunk_range(column, reader.len()) {
        Ok(range) => range,
        Err(_) if chunk_ends_inside(column, reader.len()) => return Ok(()),
        Err(why) => return Err(format!("{why}: the file is truncated")),
    };
    let total_uncompressed = column.uncompressed_size();
    if total_uncompressed > MAX_PAGE_BYTES.saturating_mul(1 << 12) || total_uncompressed < 0 {
        return Err(format!("the footer claims {total_uncompressed} bytes decompressed for one column chunk, an implausible size"));
    }
    let mut pos = 0usize;
    while pos < len {
        // Headers are small (statistics are truncated by writers); widen the window if one is not.
        let mut window = 4096usize;
        let header = loop {
            let n = window.min(len - pos);
            let bytes = reader.get_bytes(start + pos as u64, n).map_err(|e| format!("cannot read a page header: {e}"))?;
            match PageHeader::parse(&bytes) {
                Ok(h) => break h,
                Err(_) if n < len - pos && window < (1 << 20) => window *= 16,
                Err(e) => return Err(format!("page header at offset {}: {e}", start + pos as u64)),
            }
        };
        let (u, c) = (i64::from(header.uncompressed_page_size), i64::from(header.compressed_page_size));
        if u < 0 || c < 0 || u > MAX_PAGE_BYTES || u > total_uncompressed {
            return Err(format!(
                "a page at offset {} claims {u} bytes decompressed ({c} stored), beyond {} (the chunk's total is {total_uncompressed})",
                start + pos as u64,
                if u > MAX_PAGE_BYTES { format!("the {MAX_PAGE_BYTES}-byte limit on a page") } else { "its column chunk".to_string() }
            ));
        }
        // A dictionary page is decoded whole, into a buffer of as many values
        // as its header claims: they must fit in its bytes (PLAIN: a boolean
        // is a bit, a byte array at least its 4-byte length). Fuzzing: a
        // dictionary of 134 M doubles in a few bytes asked for 1 GB.
        if let (2, Some(n)) = (header.page_type, header.dictionary_values) {
            use parquet::basic::Type as Physical;
            let bits_per_value: i64 = match column.column_type() {
                Physical::BOOLEAN => 1,
                Physical::INT32 | Physical::FLOAT | Physical::BYTE_ARRAY => 32,
                Physical::INT64 | Physical::DOUBLE => 64,
                Physical::INT96 => 96,
                Physical::FIXED_LEN_BYTE_ARRAY => 8 * i64::from(column.column_descr().type_length().max(1)),
            };
            if n < 0 || i64::from(n) * bits_per_value > 8 * u {
                return Err(format!(
                    "a dictionary page at offset {} claims {n} values in {u} bytes, more than its bytes can hold",
                    start + pos as u64
                ));
            }
        }
        pos = pos
            .checked_add(header.len + c as usize)
            .filter(|&end| end <= len)
            .ok_or_else(|| format!("a page at offset {} runs past the end of its column chunk", start + pos as u64))?;
    }
    Ok(())
}

/// Whether a chunk's recorded bytes end inside the file (wherever it starts).
fn chunk_ends_inside(column: &ColumnChunkMetaData, file_len: u64) -> bool {
    let start = column.dictionary_page_offset().unwrap_or_else(|| column.data_page_offset());
    match (u64::try_from(start), u64::try_from(column.compressed_size())) {
        (Ok(s), Ok(l)) => s.checked_add(l).is_some_and(|end| end <= file_len),
        _ => false,
    }
}

/// `(start, length)` of a column chunk in a file of `file_len` bytes: from its
/// dictionary page (else its first data page), as `append_column` expects.
fn chunk_range(column: &ColumnChunkMetaData, file_len: u64) -> std::result::Result<(u64, usize), String> {
    let start = column.dictionary_page_offset().unwrap_or_else(|| column.data_page_offset());
    let len = column.compressed_size();
    match (u64::try_from(start), u64::try_from(len)) {
        (Ok(s), Ok(l)) if s >= 4 && s.checked_add(l).is_some_and(|end| end <= file_len) => {
            let l = usize::try_from(l).map_err(|_| format!("column chunk of {l} bytes does not fit in memory"))?;
            Ok((s, l))
        }
        _ => Err(format!("column chunk at offset {start} of {len} bytes lies outside the file ({file_len} bytes)")),
    }
}

/// A column chunk with checksummed page headers, in a frame where the chunk
/// starts at offset 0 (`append_column` reads the chunk at its recorded start
/// offset from the buffer it is given, then moves every offset to the chunk's
/// place in the output file).
struct RewrittenChunk {
    bytes: Vec<u8>,
    metadata: ColumnChunkMetaData,
    offset_index: Option<OffsetIndexMetaData>,
    pages: u64,
}

/// Where one page went: its offset in the source chunk, its offset and total
/// length (header and data) in the rewritten one.
#[derive(Debug, Clone, Copy)]
struct Moved {
    old: usize,
    new: usize,
    new_len: usize,
}

/// Adds checksums to the pages of one chunk (`chunk`, read at `start` in the
/// source) and rebuilds its metadata and offset index to match.
fn checksum_chunk(
    chunk: &[u8],
    start: u64,
    column: &ColumnChunkMetaData,
    offset_index: Option<&OffsetIndexMetaData>,
) -> std::result::Result<RewrittenChunk, String> {
    let mut out = Vec::with_capacity(chunk.len() + chunk.len() / 64 + 64);
    let mut moved = Vec::new();
    for page in walk_pages(chunk)? {
        let data = &chunk[page.data.clone()];
        let crc = crc32fast::hash(data) as i32;
        let new = out.len();
        match page.header.crc {
            Some(c) if c == crc => out.extend_from_slice(&chunk[page.offset..page.data.start]),
            Some(c) => {
                return Err(format!(
                    "page at offset {} already carries CRC {:#010x} but its bytes hash to {:#010x}: the file is damaged",
                    start + page.offset as u64,
                    c as u32,
                    crc as u32
                ))
            }
            None => out.extend_from_slice(&page.header.with_crc(&chunk[page.offset..], crc)?),
        }
        out.extend_from_slice(data);
        moved.push(Moved { old: page.offset, new, new_len: out.len() - new });
    }

    let start = i64::try_from(start).map_err(|_| format!("chunk offset {start} overflows"))?;
    // Maps an absolute source offset that must be a page start to the rewritten chunk.
    let map = |offset: i64, what: &str| -> std::result::Result<Moved, String> {
        let rel = offset.checked_sub(start).and_then(|r| usize::try_from(r).ok());
        rel.and_then(|r| moved.binary_search_by_key(&r, |m| m.old).ok().map(|i| moved[i]))
            .ok_or_else(|| format!("{what} {offset} is not the start of a page of the chunk"))
    };
    let to_i64 = |v: usize| i64::try_from(v).map_err(|_| format!("offset {v} overflows"));

    let data_page = map(column.data_page_offset(), "data page offset")?.new;
    let dictionary_page = column.dictionary_page_offset().map(|d| map(d, "dictionary page offset").map(|m| m.new)).transpose()?;
    // Header bytes added (re-encoding could in principle also shorten a header).
    let growth = to_i64(out.len())? - to_i64(chunk.len())?;
    let metadata = column
        .clone()
        .into_builder()
        .set_total_compressed_size(to_i64(out.len())?)
        // Both totals count the page headers.
        .set_total_uncompressed_size(column.uncompressed_size().checked_add(growth).ok_or("uncompressed size overflows")?)
        .set_data_page_offset(to_i64(data_page)?)
        .set_dictionary_page_offset(dictionary_page.map(to_i64).transpose()?)
        .build()
        .map_err(|e| e.to_string())?;

    let offset_index = match offset_index {
        None => None,
        Some(index) => {
            let mut page_locations = Vec::with_capacity(index.page_locations().len());
            for loc in index.page_locations() {
                let m = map(loc.offset, "offset index page location")?;
                page_locations.push(PageLocation {
                    offset: to_i64(m.new)?,
                    compressed_page_size: i32::try_from(m.new_len).map_err(|_| format!("page of {} bytes is too large", m.new_len))?,
                    first_row_index: loc.first_row_index,
                });
            }
            Some(OffsetIndexMetaData { page_locations, unencoded_byte_array_data_bytes: index.unencoded_byte_array_data_bytes().cloned() })
        }
    };
    Ok(RewrittenChunk { pages: moved.len() as u64, bytes: out, metadata, offset_index })
}

/// A column chunk as the Arrow writer encoded it, made the chunk as stored.
/// `blobs` are its serialized pages in the order the writer produced them,
/// each page's header then its data (a dictionary page comes after the data
/// pages it serves); `close` is what closing its column writer returned. The
/// result is the chunk with the dictionary page first and every page header
/// carrying its page's CRC32, and `close` with the chunk's sizes, page offsets
/// and offset index to match, in a frame where the chunk starts at offset 0:
/// what [`SerializedRowGroupWriter::append_column`] splices into a file.
///
/// [`SerializedRowGroupWriter::append_column`]: parquet::file::writer::SerializedRowGroupWriter::append_column
pub fn checksum_encoded_chunk(blobs: &[Bytes], close: ColumnCloseResult) -> Result<(Bytes, ColumnCloseResult)> {
    let column = close.metadata.column_path().to_string();
    let fail = |why: String| err(format!("column '{column}': {why}"));
    if !blobs.len().is_multiple_of(2) {
        return Err(fail(format!("{} page blobs, not header and data pairs", blobs.len())));
    }
    let (mut dictionary, mut data): (Vec<&[Bytes]>, Vec<&[Bytes]>) = (Vec::new(), Vec::new());
    for pair in blobs.chunks(2) {
        let header = PageHeader::parse(&pair[0]).map_err(|e| fail(format!("an encoded page header: {e}")))?;
        if header.len != pair[0].len() || usize::try_from(header.compressed_page_size).ok() != Some(pair[1].len()) {
            return Err(fail(format!(
                "an encoded page's header ({} bytes, {} claimed after it) does not frame its data ({} bytes)",
                pair[0].len(),
                header.compressed_page_size,
                pair[1].len()
            )));
        }
        match header.page_type {
            DICTIONARY_PAGE => dictionary.push(pair),
            _ => data.push(pair),
        }
    }
    let dictionary_len = dictionary.iter().flat_map(|p| p.iter()).map(Bytes::len).sum();
    let close = close.update_dictionary_location(dictionary_len)?;
    let mut chunk = Vec::with_capacity(blobs.iter().map(Bytes::len).sum());
    for blob in dictionary.iter().chain(&data).flat_map(|p| p.iter()) {
        chunk.extend_from_slice(blob);
    }
    let rewritten = checksum_chunk(&chunk, 0, &close.metadata, close.offset_index.as_ref()).map_err(fail)?;
    let close = ColumnCloseResult {
        bytes_written: rewritten.bytes.len() as u64,
        metadata: rewritten.metadata,
        offset_index: rewritten.offset_index,
        ..close
    };
    Ok((Bytes::from(rewritten.bytes), close))
}

/// `PageType::DICTIONARY_PAGE` in a page header.
const DICTIONARY_PAGE: i32 = 2;

/// One page of a column chunk: where its header starts, the header, and its
/// data (`compressed_page_size` bytes right after the header), as positions in
/// the chunk.
#[derive(Debug)]
struct PageSpan {
    offset: usize,
    header: PageHeader,
    data: Range<usize>,
}

/// Splits a column chunk into its pages, which must tile it exactly.
fn walk_pages(chunk: &[u8]) -> std::result::Result<Vec<PageSpan>, String> {
    let mut pages = Vec::new();
    let mut pos = 0;
    while pos < chunk.len() {
        let header = PageHeader::parse(&chunk[pos..]).map_err(|e| format!("page header at chunk offset {pos}: {e}"))?;
        let data_start = pos + header.len;
        let size = usize::try_from(header.compressed_page_size)
            .map_err(|_| format!("page at chunk offset {pos} has a negative size {}", header.compressed_page_size))?;
        let data_end = data_start
            .checked_add(size)
            .filter(|&end| end <= chunk.len())
            .ok_or_else(|| format!("page at chunk offset {pos} ({size} bytes) runs past the end of the chunk ({} bytes)", chunk.len()))?;
        pages.push(PageSpan { offset: pos, header, data: data_start..data_end });
        pos = data_end;
    }
    Ok(pages)
}

/// The fields of a Thrift `PageHeader` this module needs, and where each of
/// its top-level fields lies, so the header can be re-emitted.
#[derive(Debug, Clone, PartialEq)]
struct PageHeader {
    /// Field 1, `PageType` (0 data, 1 index, 2 dictionary, 3 data v2).
    page_type: i32,
    /// Field 2: bytes of the page once decompressed.
    uncompressed_page_size: i32,
    /// Field 3: bytes of page data after the header.
    compressed_page_size: i32,
    /// Field 4.
    crc: Option<i32>,
    /// Field 7's field 1: the values a dictionary page claims to hold.
    dictionary_values: Option<i32>,
    /// Top-level fields in their encoded order.
    fields: Vec<Field>,
    /// Encoded length of the header, through its stop byte.
    len: usize,
}

/// A top-level field: its id, compact type and the bytes of its value
/// (relative to the header's start; empty for booleans, whose value is the type).
#[derive(Debug, Clone, PartialEq)]
struct Field {
    id: i16,
    ty: u8,
    value: Range<usize>,
}

const CRC_FIELD: i16 = 4;

impl PageHeader {
    /// Parses the header at the start of `buf` (which may go on past it).
    fn parse(buf: &[u8]) -> std::result::Result<PageHeader, String> {
        let mut r = compact::Reader::new(buf);
        let mut fields: Vec<Field> = Vec::new();
        let (mut page_type, mut uncompressed, mut compressed, mut crc) = (None, None, None, None);
        let mut dictionary_values = None;
        let mut last = 0i16;
        while let Some((id, ty)) = r.field_header(last)? {
            if fields.iter().any(|f| f.id == id) {
                return Err(format!("field {id} occurs twice"));
            }
            let begin = r.pos();
            if id == 7 && ty == compact::STRUCT {
                // DictionaryPageHeader: its num_values sizes the decoder's dictionary buffer.
                let mut inner_last = 0i16;
                while let Some((inner, inner_ty)) = r.field_header(inner_last)? {
                    if inner == 1 && inner_ty == compact::I32 {
                        dictionary_values = Some(r.i32()?);
                    } else {
                        r.skip_field(inner_ty)?;
                    }
                    inner_last = inner;
                }
                fields.push(Field { id, ty, value: begin..r.pos() });
                last = id;
                continue;
            }
            let slot = match id {
                1 => Some(&mut page_type),
                2 => Some(&mut uncompressed),
                3 => Some(&mut compressed),
                CRC_FIELD => Some(&mut crc),
                _ => None,
            };
            match slot {
                Some(slot) if ty == compact::I32 => *slot = Some(r.i32()?),
                Some(_) => return Err(format!("field {id} has compact type {ty}, not i32")),
                None => r.skip_field(ty)?,
            }
            fields.push(Field { id, ty, value: begin..r.pos() });
            last = id;
        }
        let missing = |name: &str, v: Option<i32>| v.ok_or_else(|| format!("required field '{name}' is missing"));
        let page_type = missing("type", page_type)?;
        let uncompressed_page_size = missing("uncompressed_page_size", uncompressed)?;
        let compressed_page_size = missing("compressed_page_size", compressed)?;
        Ok(PageHeader { page_type, uncompressed_page_size, compressed_page_size, crc, dictionary_values, fields, len: r.pos() })
    }

    /// The header re-encoded with field 4 set to `crc`, placed in field-id
    /// order (before the first field with a larger id). `src` holds the encoded
    /// header this was parsed from; every other field's value is copied from it.
    fn with_crc(&self, src: &[u8], crc: i32) -> std::result::Result<Vec<u8>, String> {
        let src = src.get(..self.len).ok_or("header source too short")?;
        let mut out = Vec::with_capacity(self.len + 6);
        let mut last = 0i16;
        let mut placed = false;
        for f in self.fields.iter().filter(|f| f.id != CRC_FIELD) {
            if !placed && f.id > CRC_FIELD {
                compact::write_field_header(&mut out, CRC_FIELD, compact::I32, last);
                compact::write_i32(&mut out, crc);
                last = CRC_FIELD;
                placed = true;
            }
            compact::write_field_header(&mut out, f.id, f.ty, last);
            out.extend_from_slice(src.get(f.value.clone()).ok_or("field outside the header")?);
            last = f.id;
        }
        if !placed {
            compact::write_field_header(&mut out, CRC_FIELD, compact::I32, last);
            compact::write_i32(&mut out, crc);
        }
        out.push(compact::STOP);
        Ok(out)
    }
}

mod compact;

#[cfg(test)]
#[allow(clippy::print_stderr)] // says which pyarrow verified the CRCs
mod tests {
    use super::*;
    use crate::io::plumbing::column_writer::{ParallelWriter, WrittenFile};

    use std::path::PathBuf;
    use std::process::Command;

    use arrow_array::types::Int32Type;
    use arrow_array::{ArrayRef, DictionaryArray, Float64Array, RecordBatch, StringArray, UInt32Array};
    use arrow_schema::{DataType, Field as ArrowField, Schema};
    use parquet::arrow::arrow_reader::{ArrowReaderOptions, ParquetRecordBatchReaderBuilder, RowSelection, RowSelector};
    use parquet::arrow::ArrowWriter;
    use parquet::basic::Encoding;
    use parquet::basic::{Compression, ZstdLevel};
    use parquet::file::metadata::{KeyValue, SortingColumn};
    use parquet::file::properties::WriterPropertiesBuilder;

    const ROWS: usize = 10_000;

    /// A per-test scratch directory, removed on drop.
    struct Scratch(PathBuf);

    impl Scratch {
        fn new(name: &str) -> Self {
            let dir = std::env::temp_dir().join(format!("trri-page-crc-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).expect("scratch dir");
            Scratch(dir)
        }
        fn path(&self, file: &str) -> PathBuf {
            self.0.join(file)
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn batch(offset: usize, n: usize) -> RecordBatch {
        let rows = offset..offset + n;
        let road: StringArray = rows.clone().map(|i| (i % 7 != 3).then(|| format!("road-{}", i % 23))).collect();
        let status: DictionaryArray<Int32Type> =
            rows.clone().map(|i| if i % 11 == 0 { None } else { Some(["ok", "short", "dropout"][i % 3]) }).collect();
        let trri: Float64Array = rows.clone().map(|i| (i % 13 != 5).then(|| (i as f64 * 0.37).sin() * 4.0)).collect();
        let idx: UInt32Array = rows.map(|i| i as u32).collect();
        let schema = Arc::new(Schema::new(vec![
            ArrowField::new("road", DataType::Utf8, true),
            ArrowField::new("status", DataType::Dictionary(Box::new(DataType::Int32), Box::new(DataType::Utf8)), true),
            ArrowField::new("trri", DataType::Float64, true),
            ArrowField::new("idx", DataType::UInt32, false),
        ]));
        let cols: Vec<ArrayRef> = vec![Arc::new(road), Arc::new(status), Arc::new(trri), Arc::new(idx)];
        RecordBatch::try_new(schema, cols).expect("batch")
    }

    /// Several row groups of several pages each, zstd, a dictionary for the
    /// string columns, the default offset index, `trri.config` metadata.
    fn write_source(path: &Path, tweak: impl FnOnce(WriterPropertiesBuilder) -> WriterPropertiesBuilder) {
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).expect("level")))
            .set_max_row_group_row_count(Some(3_000))
            .set_data_page_row_count_limit(700)
            .set_write_batch_size(256);
        let props = tweak(props).build();
        let file = File::create(path).expect("create source");
        let mut w = ArrowWriter::try_new(file, batch(0, 1).schema(), Some(props)).expect("writer");
        for start in (0..ROWS).step_by(1_000) {
            w.write(&batch(start, 1_000)).expect("write");
        }
        w.append_key_value_metadata(KeyValue::new("trri.config".to_string(), CONFIG.to_string()));
        w.close().expect("close");
    }

    fn read_all(path: &Path) -> std::result::Result<Vec<RecordBatch>, String> {
        let file = File::open(path).map_err(|e| e.to_string())?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| e.to_string())?.build().map_err(|e| e.to_string())?;
        reader.collect::<std::result::Result<Vec<_>, _>>().map_err(|e| e.to_string())
    }

    fn footer(path: &Path) -> ParquetMetaData {
        let file = File::open(path).expect("open");
        ParquetMetaDataReader::new().with_page_index_policy(PageIndexPolicy::Optional).parse_and_finish(&file).expect("footer")
    }

    /// Every page of every chunk: (absolute offset, header, absolute data range).
    fn all_pages(path: &Path) -> Vec<(u64, PageHeader, Range<u64>)> {
        let bytes = std::fs::read(path).expect("read");
        let meta = footer(path);
        let mut pages = Vec::new();
        for rg in meta.row_groups() {
            for col in rg.columns() {
                let (start, len) = chunk_range(col, bytes.len() as u64).expect("chunk range");
                let s = start as usize;
                for p in walk_pages(&bytes[s..s + len]).expect("walk") {
                    let abs = |r: usize| start + r as u64;
                    pages.push((abs(p.offset), p.header, abs(p.data.start)..abs(p.data.end)));
                }
            }
        }
        pages
    }

    /// Rewrites `src`, then checks the data, the footer and every page checksum.
    fn rewrite_and_check(src: &Path, dst: &Path) -> PageCrcStats {
        let stats = add_page_checksums(src, dst).expect("add checksums");
        assert_eq!(read_all(dst).expect("read rewritten"), read_all(src).expect("read source"));

        let (a, b) = (footer(src), footer(dst));
        let (fa, fb) = (a.file_metadata(), b.file_metadata());
        assert_eq!(fb.key_value_metadata(), fa.key_value_metadata());
        let keys: Vec<&str> = fb.key_value_metadata().expect("kv").iter().map(|kv| kv.key.as_str()).collect();
        assert!(keys.contains(&"ARROW:schema") && keys.contains(&"trri.config"), "{keys:?}");
        assert_eq!(fb.created_by(), fa.created_by());
        assert_eq!(fb.version(), fa.version());
        assert_eq!(fb.num_rows(), fa.num_rows());
        assert_eq!(fb.schema_descr().root_schema(), fa.schema_descr().root_schema());
        assert_eq!(b.num_row_groups(), a.num_row_groups());
        assert!(a.num_row_groups() >= 3);
        for (ra, rb) in a.row_groups().iter().zip(b.row_groups()) {
            assert_eq!(rb.num_rows(), ra.num_rows());
            assert_eq!(rb.sorting_columns(), ra.sorting_columns());
            for (ca, cb) in ra.columns().iter().zip(rb.columns()) {
                assert_eq!(cb.num_values(), ca.num_values());
                assert_eq!(cb.statistics(), ca.statistics());
                assert_eq!(cb.compression(), ca.compression());
                assert_eq!(cb.dictionary_page_offset().is_some(), ca.dictionary_page_offset().is_some());
                assert_eq!(
                    cb.uncompressed_size() - cb.compressed_size(),
                    ca.uncompressed_size() - ca.compressed_size(),
                    "both totals grow by the headers"
                );
            }
        }

        let (pa, pb) = (all_pages(src), all_pages(dst));
        assert_eq!(stats.pages, pa.len() as u64);
        assert_eq!(pb.len(), pa.len());
        assert!(pa.iter().all(|(_, h, _)| h.crc.is_none()), "upstream writes no CRC");
        let bytes = std::fs::read(dst).expect("read");
        for ((_, ha, ra), (_, hb, rb)) in pa.iter().zip(&pb) {
            let crc = crc32fast::hash(&bytes[rb.start as usize..rb.end as usize]) as i32;
            assert_eq!(hb.crc, Some(crc));
            assert_eq!((hb.page_type, hb.compressed_page_size), (ha.page_type, ha.compressed_page_size));
            assert_eq!(rb.end - rb.start, ra.end - ra.start);
        }
        assert!(pb.iter().any(|(_, h, _)| h.page_type == 2), "a dictionary page");
        assert_eq!(stats.bytes_in, std::fs::metadata(src).expect("stat").len());
        assert_eq!(stats.bytes_out, bytes.len() as u64);

        // The offset index points at the rewritten page headers, with their new sizes.
        let starts: std::collections::HashMap<u64, u64> = pb.iter().map(|(o, _, r)| (*o, r.end - o)).collect();
        let mut located = 0;
        if let Some(index) = b.page_index() {
            for rg in 0..b.num_row_groups() {
                for c in 0..b.row_group(rg).num_columns() {
                    for loc in index.offset_index(rg, c).map(|o| o.page_locations().as_slice()).unwrap_or_default() {
                        assert_eq!(starts.get(&(loc.offset as u64)), Some(&(loc.compressed_page_size as u64)), "{loc:?}");
                        located += 1;
                    }
                    assert_eq!(index.column_index(rg, c), a.page_index().and_then(|i| i.column_index(rg, c)));
                }
            }
        }
        let had_offset_index = a.page_index().is_some_and(|i| i.has_offset_indexes());
        assert_eq!(located > 0, had_offset_index);
        stats
    }

    /// Reads rows 4_100..4_400 through the page index (skipping pages).
    fn read_selection(path: &Path) -> Vec<RecordBatch> {
        let file = File::open(path).expect("open");
        let options = ArrowReaderOptions::new().with_page_index_policy(PageIndexPolicy::Required);
        let selection = RowSelection::from(vec![RowSelector::skip(4_100), RowSelector::select(300)]);
        let builder = ParquetRecordBatchReaderBuilder::try_new_with_options(file, options).expect("builder");
        let reader = builder.with_row_selection(selection).build().expect("reader");
        reader.collect::<std::result::Result<Vec<_>, _>>().expect("read selection")
    }

    fn corrupt_copy(src: &Path, dst: &Path, at: u64) {
        let mut bytes = std::fs::read(src).expect("read");
        bytes[at as usize] ^= 0x5a;
        std::fs::write(dst, bytes).expect("write");
    }

    /// A byte in the middle of the payload of the `nth` page of type `page_type`.
    fn payload_byte(path: &Path, page_type: i32, nth: usize) -> u64 {
        let pages = all_pages(path);
        let (_, _, data) = pages.iter().filter(|(_, h, _)| h.page_type == page_type).nth(nth).expect("such a page");
        assert!(data.end > data.start);
        data.start + (data.end - data.start) / 2
    }

    #[test]
    fn page_crc_rewrite_keeps_data_and_metadata() {
        let dir = Scratch::new("rewrite");
        let (src, dst) = (dir.path("src.parquet"), dir.path("dst.parquet"));
        write_source(&src, |p| p);
        let stats = rewrite_and_check(&src, &dst);
        assert!(stats.pages > 20, "{stats:?}");
        assert!(stats.bytes_out > stats.bytes_in);
        let expect = arrow_select::concat::concat_batches(&batch(0, 1).schema(), &[batch(4_100, 300)]).expect("concat");
        let got = read_selection(&dst);
        let got = arrow_select::concat::concat_batches(&got[0].schema(), &got).expect("concat");
        assert_eq!(got, expect);

        // Idempotent: pages with matching checksums are kept as they are.
        let again = dir.path("again.parquet");
        let stats2 = add_page_checksums(&dst, &again).expect("second pass");
        assert_eq!(stats2.pages, stats.pages);
        assert_eq!(std::fs::read(&again).expect("read"), std::fs::read(&dst).expect("read"));
    }

    #[test]
    fn page_crc_data_page_v2_and_page_statistics() {
        let dir = Scratch::new("v2");
        let (src, dst) = (dir.path("src.parquet"), dir.path("dst.parquet"));
        let sorted = vec![SortingColumn { column_idx: 3, descending: false, nulls_first: false }];
        write_source(&src, |p| {
            p.set_writer_version(WriterVersion::PARQUET_2_0)
                .set_write_page_header_statistics(true)
                .set_created_by("trri page-crc test".to_string())
                .set_sorting_columns(Some(sorted.clone()))
        });
        assert!(all_pages(&src).iter().any(|(_, h, _)| h.page_type == 3), "v2 data pages");
        rewrite_and_check(&src, &dst);
        let meta = footer(&dst);
        assert_eq!(meta.file_metadata().created_by(), Some("trri page-crc test"));
        assert_eq!(meta.file_metadata().version(), 2);
        assert_eq!(meta.row_group(0).sorting_columns(), Some(&sorted));
    }

    #[test]
    fn page_crc_without_offset_index() {
        let dir = Scratch::new("nooffset");
        let (src, dst) = (dir.path("src.parquet"), dir.path("dst.parquet"));
        write_source(&src, |p| p.set_statistics_enabled(EnabledStatistics::Chunk).set_offset_index_disabled(true));
        assert!(footer(&src).page_index().is_none_or(|i| !i.has_offset_indexes()));
        rewrite_and_check(&src, &dst);
    }

    #[test]
    fn page_crc_corruption_is_detected() {
        let dir = Scratch::new("corrupt");
        let (src, dst) = (dir.path("src.parquet"), dir.path("dst.parquet"));
        write_source(&src, |p| p);
        add_page_checksums(&src, &dst).expect("add checksums");

        for (name, page_type, nth) in [("data", 0, 5), ("dictionary", 2, 1)] {
            let bad = dir.path(&format!("bad-{name}.parquet"));
            corrupt_copy(&dst, &bad, payload_byte(&dst, page_type, nth));
            let e = read_all(&bad).expect_err("a corrupted page must not read");
            assert!(e.contains("CRC"), "{name} page: {e}");
            // A second pass refuses the damaged file rather than re-checksumming it.
            let e = add_page_checksums(&bad, &dir.path("relaundered.parquet")).expect_err("damaged source");
            assert!(e.to_string().contains("damaged"), "{e}");
            assert!(!dir.path("relaundered.parquet").exists());
        }
    }

    /// [`write_source`]'s rows and metadata through the job's writer, which
    /// checksums each chunk's pages as it splices them (and hashes the file).
    fn write_parallel(path: &Path, tweak: impl FnOnce(WriterPropertiesBuilder) -> WriterPropertiesBuilder) -> WrittenFile {
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(ZstdLevel::try_new(3).expect("level")))
            .set_data_page_row_count_limit(700)
            .set_write_batch_size(256);
        let file = File::create(path).expect("create");
        let mut w = ParallelWriter::try_new(file, batch(0, 1).schema(), tweak(props).build(), 3_000).expect("writer");
        for start in (0..ROWS).step_by(1_000) {
            w.write(&batch(start, 1_000)).expect("write");
        }
        // As the job's writers do: the configuration in the footer and in the embedded schema's metadata.
        w.close_with(&batch(0, 1).schema(), "trri.config", CONFIG).expect("close")
    }

    const CONFIG: &str = r#"{"format_version":1,"dx_m":0.25}"#;

    /// The checksums written while encoding give the file the rewrite gives
    /// the same rows from the Arrow writer: every page where the rewrite puts
    /// it, with the same header and CRC, the same offsets and offset index.
    #[test]
    fn page_crc_written_while_splicing_matches_the_rewrite_of_the_arrow_writers_file() {
        let dir = Scratch::new("parallel");
        // "fallback": dictionaries of 64 bytes, so that chunks give theirs up
        // part-way (dictionary-encoded pages, then plain ones, in one chunk).
        for (name, v2, small_dictionaries) in [("v1", false, false), ("v2", true, false), ("fallback", false, true)] {
            let version = if v2 { WriterVersion::PARQUET_2_0 } else { WriterVersion::PARQUET_1_0 };
            let props = |p: WriterPropertiesBuilder| {
                let p = p.set_writer_version(version);
                if small_dictionaries {
                    p.set_dictionary_page_size_limit(64)
                } else {
                    p
                }
            };
            let (plain, rewritten, direct) = (
                dir.path(&format!("{name}-plain.parquet")),
                dir.path(&format!("{name}-rewritten.parquet")),
                dir.path(&format!("{name}-direct.parquet")),
            );
            write_source(&plain, props);
            add_page_checksums(&plain, &rewritten).expect("add checksums");
            let written = write_parallel(&direct, props);
            let bytes = std::fs::read(&direct).expect("read");
            assert_eq!(written, WrittenFile { crc32: crc32fast::hash(&bytes), bytes: bytes.len() as u64 }, "{name}");
            assert_eq!(read_all(&direct).expect("read direct"), read_all(&plain).expect("read plain"), "{name}");
            let reference = std::fs::read(&rewritten).expect("read");
            let (pd, pr) = (all_pages(&direct), all_pages(&rewritten));
            assert!(pd.len() > 20 && pd.iter().any(|(_, h, _)| h.page_type == 2), "{name}: pages and a dictionary");
            assert_eq!(pd.len(), pr.len(), "{name}");
            for ((od, hd, rd), (or, hr, rr)) in pd.iter().zip(&pr) {
                assert_eq!((od, hd), (or, hr), "{name}: page header at {od}");
                let data = &bytes[rd.start as usize..rd.end as usize];
                assert_eq!(data, &reference[rr.start as usize..rr.end as usize], "{name}: page at {od}");
                assert_eq!(hd.crc, Some(crc32fast::hash(data) as i32), "{name}: page at {od}");
            }
            let (a, b) = (footer(&rewritten), footer(&direct));
            assert_eq!(b.num_row_groups(), a.num_row_groups());
            assert!(b.num_row_groups() >= 3);
            let gave_up = b.row_groups().iter().flat_map(|rg| rg.columns()).any(|c| {
                c.dictionary_page_offset().is_some()
                    && c.page_encoding_stats_mask().is_some_and(|m| m.is_set(Encoding::PLAIN) && m.is_set(Encoding::RLE_DICTIONARY))
            });
            assert_eq!(gave_up, small_dictionaries, "{name}: a chunk with dictionary-encoded and plain data pages");
            for (rg, (ra, rb)) in a.row_groups().iter().zip(b.row_groups()).enumerate() {
                for (c, (ca, cb)) in ra.columns().iter().zip(rb.columns()).enumerate() {
                    let at = |m: &ColumnChunkMetaData| {
                        (m.data_page_offset(), m.dictionary_page_offset(), m.compressed_size(), m.uncompressed_size())
                    };
                    assert_eq!(at(cb), at(ca), "{name}: row group {rg}, column {c}");
                    assert_eq!(cb.statistics(), ca.statistics());
                    let index =
                        |m: &ParquetMetaData| m.page_index().and_then(|i| i.offset_index(rg, c)).map(|o| o.page_locations().to_vec());
                    assert_eq!(index(&b), index(&a), "{name}: offset index of row group {rg}, column {c}");
                }
            }
            // Read through the page index (skipping pages): the locations are right.
            let expect = arrow_select::concat::concat_batches(&batch(0, 1).schema(), &[batch(4_100, 300)]).expect("concat");
            let got = read_selection(&direct);
            assert_eq!(arrow_select::concat::concat_batches(&got[0].schema(), &got).expect("concat"), expect);
        }
    }

    #[test]
    fn page_crc_pyarrow_verifies() {
        // pyarrow is an independent reader of the checksums: without it the test fails, never passes untested.
        assert!(
            Command::new("python3").args(["-c", "import pyarrow"]).status().is_ok_and(|s| s.success()),
            "page_crc_pyarrow_verifies needs python3 with pyarrow (python3 -m pip install pyarrow; .ci/run installs it)"
        );
        let dir = Scratch::new("pyarrow");
        let (src, dst, bad) = (dir.path("src.parquet"), dir.path("dst.parquet"), dir.path("bad.parquet"));
        write_source(&src, |p| p);
        add_page_checksums(&src, &dst).expect("add checksums");
        corrupt_copy(&dst, &bad, payload_byte(&dst, 0, 3));
        // What a job writes: checksummed as the chunks are spliced.
        let (direct, bad_direct) = (dir.path("direct.parquet"), dir.path("bad-direct.parquet"));
        write_parallel(&direct, |p| p);
        corrupt_copy(&direct, &bad_direct, payload_byte(&direct, 2, 1));
        let script = r#"
import sys, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1], page_checksum_verification=True)
assert t.num_rows == int(sys.argv[3]), t.num_rows
assert pq.read_table(sys.argv[1]).equals(t)
assert b"trri.config" in pq.read_metadata(sys.argv[1]).metadata
try:
    pq.read_table(sys.argv[2], page_checksum_verification=True)
except Exception as e:
    print("corrupt:", e)
    sys.exit(0 if "crc" in str(e).lower() else 3)
sys.exit(2)
"#;
        for (good, bad) in [(&dst, &bad), (&direct, &bad_direct)] {
            let out = Command::new("python3").arg("-c").arg(script).arg(good).arg(bad).arg(ROWS.to_string()).output().expect("run python3");
            let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
            assert!(out.status.success(), "pyarrow check of {} failed ({}): {text}", good.display(), out.status);
            eprintln!("pyarrow: {}", text.trim());
        }
    }

    #[test]
    fn page_crc_same_path_is_refused() {
        let dir = Scratch::new("same");
        let src = dir.path("src.parquet");
        write_source(&src, |p| p);
        let before = std::fs::read(&src).expect("read");
        assert!(add_page_checksums(&src, &src).is_err());
        assert_eq!(std::fs::read(&src).expect("read"), before);
    }

    // --- the compact protocol and header rewriting, on hand-made headers ---

    fn zigzag(out: &mut Vec<u8>, v: i64) {
        compact::write_varint(out, ((v << 1) ^ (v >> 63)) as u64);
    }

    /// A header with every compact type in its nested fields, a long-form
    /// field id and an unknown trailing field.
    fn odd_header() -> Vec<u8> {
        let mut h = Vec::new();
        // 1: type = DATA_PAGE, 2: uncompressed = 300, 3: compressed = 5
        for (delta, v) in [(1u8, 0i64), (1, 300), (1, 5)] {
            h.push((delta << 4) | compact::I32);
            zigzag(&mut h, v);
        }
        // 5: data_page_header (delta 2 from 3), a struct with odd members.
        h.push((2 << 4) | compact::STRUCT);
        {
            h.push((1 << 4) | compact::I32); // 1: num_values = -7 (zigzag)
            zigzag(&mut h, -7);
            h.push((1 << 4) | compact::BOOL_TRUE); // 2: bool field, no payload
            h.push((1 << 4) | compact::BYTE); // 3: byte
            h.push(0xfe);
            h.push((1 << 4) | compact::I16); // 4: i16
            zigzag(&mut h, -300);
            h.push((1 << 4) | compact::I64); // 5: i64
            zigzag(&mut h, i64::MIN);
            h.push((1 << 4) | compact::DOUBLE); // 6: double
            h.extend_from_slice(&1.5f64.to_le_bytes());
            h.push((1 << 4) | compact::BINARY); // 7: binary
            compact::write_varint(&mut h, 3);
            h.extend_from_slice(b"abc");
            h.push((1 << 4) | compact::LIST); // 8: list<bool> of 3, short form
            h.push((3 << 4) | compact::BOOL_TRUE);
            h.extend_from_slice(&[1, 2, 1]);
            h.push((1 << 4) | compact::SET); // 9: set<i32> of 20, long form
            h.push((15 << 4) | compact::I32);
            compact::write_varint(&mut h, 20);
            for i in 0..20 {
                zigzag(&mut h, i * 1000);
            }
            h.push((1 << 4) | compact::MAP); // 10: map<binary, struct> of 2
            compact::write_varint(&mut h, 2);
            h.push((compact::BINARY << 4) | compact::STRUCT);
            for k in [b"k1", b"k2"] {
                compact::write_varint(&mut h, 2);
                h.extend_from_slice(k);
                h.push((1 << 4) | compact::BOOL_FALSE);
                h.push(compact::STOP);
            }
            h.push((1 << 4) | compact::MAP); // 11: empty map
            h.push(0);
            h.push((1 << 4) | compact::UUID); // 12: uuid
            h.extend_from_slice(&[7; 16]);
            h.push(compact::I32); // long-form id 40
            zigzag(&mut h, 40);
            zigzag(&mut h, 1);
            h.push(compact::STOP);
        }
        // long-form id 300 (delta too large): list<struct> of 1
        h.push(compact::LIST);
        zigzag(&mut h, 300);
        h.push((1 << 4) | compact::STRUCT);
        h.push(compact::STOP);
        h.push(compact::STOP);
        h
    }

    #[test]
    fn page_crc_compact_protocol_header_rewrite() {
        let mut bytes = odd_header();
        let header_len = bytes.len();
        bytes.extend_from_slice(b"hello");
        let h = PageHeader::parse(&bytes).expect("parse");
        assert_eq!(h.len, header_len);
        assert_eq!((h.page_type, h.compressed_page_size, h.crc), (0, 5, None));
        assert_eq!(h.fields.iter().map(|f| f.id).collect::<Vec<_>>(), [1, 2, 3, 5, 300]);

        let crc = crc32fast::hash(b"hello") as i32;
        let mut out = h.with_crc(&bytes, crc).expect("with crc");
        let h2 = PageHeader::parse(&out).expect("reparse");
        assert_eq!(h2.crc, Some(crc));
        assert_eq!(h2.fields.iter().map(|f| f.id).collect::<Vec<_>>(), [1, 2, 3, 4, 5, 300]);
        for id in [1, 2, 3, 5, 300] {
            let (a, b) = (h.fields.iter().find(|f| f.id == id).expect("a"), h2.fields.iter().find(|f| f.id == id).expect("b"));
            assert_eq!(bytes[a.value.clone()], out[b.value.clone()], "field {id} copied verbatim");
        }
        // The only change: the crc field; field 5's delta header is re-based on 4.
        let f5 = h.fields.iter().find(|f| f.id == 5).expect("5");
        let mut crc_value = Vec::new();
        compact::write_i32(&mut crc_value, crc);
        let crc_field_len = 1 + crc_value.len();
        assert_eq!(out.len(), header_len + crc_field_len);
        assert_eq!(out[f5.value.start - 1 + crc_field_len], (1 << 4) | compact::STRUCT);

        // The chunk walk sees one page; re-adding a crc changes nothing.
        out.extend_from_slice(b"hello");
        let pages = walk_pages(&out).expect("walk");
        assert_eq!(pages.len(), 1);
        assert_eq!(&out[pages[0].data.clone()], b"hello");
        let h3 = PageHeader::parse(&out).expect("parse");
        assert_eq!(h3.with_crc(&out, crc).expect("again"), out[..h3.len]);
    }

    #[test]
    fn page_crc_compact_protocol_rejects_bad_headers() {
        let good = odd_header();
        for cut in [1, 5, good.len() / 2, good.len() - 1] {
            assert!(PageHeader::parse(&good[..cut]).is_err(), "truncated at {cut}");
        }
        // Missing compressed_page_size.
        let mut h = Vec::new();
        for v in [0i64, 10] {
            h.push((1 << 4) | compact::I32);
            zigzag(&mut h, v);
        }
        h.push(compact::STOP);
        assert!(PageHeader::parse(&h).unwrap_err().contains("compressed_page_size"));
        // Unknown type, over-long varint, a huge list, an out-of-range i32.
        assert!(PageHeader::parse(&[0x5e, 0]).unwrap_err().contains("unknown"));
        assert!(PageHeader::parse(&[0x15, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f]).is_err());
        assert!(PageHeader::parse(&[0x59, 0xf5, 0xff, 0xff, 0xff, 0x0f, 0]).unwrap_err().contains("exceeds"));
        let mut big = vec![0x15];
        zigzag(&mut big, 1 << 40);
        assert!(PageHeader::parse(&big).unwrap_err().contains("out of range"));
        // A page running past its chunk.
        let mut chunk = good.clone();
        chunk.extend_from_slice(b"hell");
        assert!(walk_pages(&chunk).unwrap_err().contains("past the end"));
        // Varint round trips.
        for v in [0u64, 1, 127, 128, 300, u32::MAX as u64, u64::MAX] {
            let mut buf = Vec::new();
            compact::write_varint(&mut buf, v);
            assert_eq!(compact::Reader::new(&buf).varint(), Ok(v));
        }
        for v in [0i32, -1, 1, i32::MIN, i32::MAX] {
            let mut buf = Vec::new();
            compact::write_i32(&mut buf, v);
            assert_eq!(compact::Reader::new(&buf).i32(), Ok(v));
        }
    }
}
