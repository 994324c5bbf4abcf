//! `trri merge`: joins the result sets of `trri run --shard K/N` (every K of
//! one N) into the set one machine writes: the same rows, in the same order
//! (runs in the job's input order, each run's rows as computed), one
//! configuration that records the shards. Runs stream through one batch per
//! shard at a time, so memory does not grow with the season.

use std::collections::HashSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{Array, RecordBatch, StringArray};
use arrow_schema::SchemaRef;
use parquet::arrow::arrow_reader::ParquetRecordBatchReader;
use thiserror::Error;

use crate::io::results::config::ResultConfig;
use crate::io::results::publish::SetFile;
use crate::io::results::{CONFIG_KEY, INTERVALS_FILE, OPTIONAL_SET_FILES, RESPONSES_FILE};
use crate::shard::{MergedRecord, ShardRecord};

/// Why shards cannot be merged, naming the shard.
#[derive(Debug, Error)]
pub enum MergeError {
    #[error("{dir}: {msg}")]
    Shard { dir: PathBuf, msg: String },
    #[error("{0}")]
    Shards(String),
    #[error(transparent)]
    Input(#[from] crate::io::InputError),
    #[error(transparent)]
    Output(#[from] crate::io::results::OutputError),
    #[error(transparent)]
    Interrupted(#[from] crate::interrupt::Interrupted),
}

/// What a merge wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Merged {
    pub shards: usize,
    pub runs: usize,
    pub interval_rows: u64,
    pub response_rows: u64,
    /// The optional files the shards hold (`continuous.parquet`, `localized.parquet`), with their rows.
    pub optional_rows: Vec<(&'static str, u64)>,
}

/// One shard's published set.
struct ShardSet {
    dir: PathBuf,
    files: crate::io::results::verify::Verified,
    config: ResultConfig,
    record: ShardRecord,
}

impl ShardSet {
    /// The optional files this shard holds, in the set's order.
    fn optional_files(&self) -> Vec<&'static str> {
        OPTIONAL_SET_FILES.into_iter().filter(|n| self.files.manifest.files.iter().any(|f| f.name == *n)).collect()
    }
}

fn open_shard(dir: &Path) -> Result<ShardSet, MergeError> {
    let err = |msg: String| MergeError::Shard { dir: dir.to_path_buf(), msg };
    let verified = crate::io::results::verify::verify(dir)?
        .ok_or_else(|| err("holds no result set: pass the output directories of `trri run --shard K/N`".into()))?;
    let config = crate::io::results::describe::result_config(&verified.file(INTERVALS_FILE))?
        .ok_or_else(|| err("its intervals.parquet has no trri.config: not written by trri run".into()))?;
    let record = config.shard.clone().ok_or_else(|| err("is not a shard (its job ran without --shard K/N)".into()))?;
    Ok(ShardSet { dir: dir.to_path_buf(), files: verified, config, record })
}

/// The configuration without what differs between shards of one job: the
/// run counts and backend, and where each file was read (a path spelled
/// otherwise, or the same file mounted elsewhere on another node, is the
/// same input; `input_files` says by size and footer whether it is).
fn job_of(c: &ResultConfig) -> serde_json::Value {
    let mut c = c.clone();
    c.inputs.clear();
    c.fleet_file = None;
    c.reporting.segments = c.reporting.segments.as_ref().map(|_| String::new());
    for f in c.input_files.iter_mut().chain(c.segments_file.as_mut()) {
        f.path.clear();
    }
    (c.shard, c.runs, c.failed_runs) = (None, 0, 0);
    (c.backend, c.backend_detail, c.backend_reason, c.kernel_isa, c.block_len_steps) =
        (String::new(), String::new(), None, String::new(), 0);
    c.dx_m_used.clear();
    c.rmsva_bases_used.clear();
    c.gpu_counters = None;
    serde_json::to_value(c).expect("a config serializes")
}

/// The first field (`settings.trri_dt_s`, `input_files[0].bytes`) where two configurations differ.
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let here = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
                first_difference(x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null), &here)
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            x.iter().zip(y).enumerate().find_map(|(i, (p, q))| first_difference(p, q, &format!("{at}[{i}]")))
        }
        _ => (a != b).then(|| at.to_string()),
    }
}

/// Why shard `s` is not of `first`'s job, naming what differs.
fn difference_message(field: &str, s: &ShardSet, first: &ShardSet) -> String {
    let them = first.dir.display();
    let input = |c: &ResultConfig, i: usize| {
        c.input_files
            .get(i)
            .map_or("no such input".to_string(), |f| format!("{} ({} bytes, footer CRC32 {})", f.path, f.bytes, f.footer_crc32))
    };
    if let Some(i) = field.strip_prefix("input_files[").and_then(|r| r.split(']').next()).and_then(|i| i.parse::<usize>().ok()) {
        return format!(
            "read another input {} than {them}: here {}, there {}; the file changed between the shards' runs (rerun every shard on the same file)",
            i + 1,
            input(&s.config, i),
            input(&first.config, i)
        );
    }
    if field.starts_with("input_files") {
        return format!(
            "read {} inputs, {them} read {}: not shards of one job",
            s.config.input_files.len(),
            first.config.input_files.len()
        );
    }
    if field.starts_with("segments_file") {
        return format!("used another segment table than {them} (its contents differ): rerun every shard with the same table");
    }
    format!("was computed with another configuration than {them}: `{field}` differs (see both sets' trri.config): not shards of one job")
}

/// Reads a file's rows run by run: each `next_run` is one run id's rows (contiguous in the file).
struct RunCursor {
    path: PathBuf,
    reader: ParquetRecordBatchReader,
    batch: Option<RecordBatch>,
    offset: usize,
    /// intervals.parquet's `interval_index`: a row with 0 or null there
    /// starts a run, so that a run and the failed duplicate of its id that
    /// follows it stay two runs.
    index_col: Option<usize>,
}

impl RunCursor {
    fn open(path: &Path, intervals: bool) -> Result<(Self, SchemaRef), MergeError> {
        let file = File::open(path).map_err(|e| {
            crate::io::too_many_open_files(path, &e.to_string())
                .unwrap_or_else(|| crate::io::InputError::file(path, format!("cannot open: {e}")))
        })?;
        let builder = crate::io::plumbing::checked::builder_of(path, file)?;
        let schema = builder.schema().clone();
        let reader = builder.with_batch_size(65_536).build().map_err(|e| crate::io::InputError::file(path, e.to_string()))?;
        let index_col = if intervals { schema.index_of("interval_index").ok() } else { None };
        Ok((RunCursor { path: path.to_path_buf(), reader, batch: None, offset: 0, index_col }, schema))
    }

    fn fill(&mut self) -> Result<bool, MergeError> {
        while self.batch.as_ref().is_none_or(|b| self.offset >= b.num_rows()) {
            match self.reader.next() {
                None => return Ok(false),
                Some(b) => {
                    self.batch = Some(b.map_err(|e| crate::io::InputError::file(&self.path, e.to_string()))?);
                    self.offset = 0;
                }
            }
        }
        Ok(true)
    }

    fn run_id_at(&self, i: usize) -> Result<String, MergeError> {
        let b = self.batch.as_ref().expect("filled");
        let ids = b
            .column(0)
            .as_any()
            .downcast_ref::<StringArray>()
            .ok_or_else(|| crate::io::InputError::file(&self.path, "run_id is not the first string column: not a trri result"))?;
        Ok(ids.value(i).to_string())
    }

    /// The run id of the next run, without taking it.
    fn peek(&mut self) -> Result<Option<String>, MergeError> {
        if !self.fill()? {
            return Ok(None);
        }
        self.run_id_at(self.offset).map(Some)
    }

    /// The next run's rows, as slices of the file's batches.
    fn take_run(&mut self, run_id: &str) -> Result<Vec<RecordBatch>, MergeError> {
        let mut out = Vec::new();
        let mut rows = 0usize;
        while self.fill()? {
            let b = self.batch.as_ref().expect("filled").clone();
            let ids = b.column(0).as_any().downcast_ref::<StringArray>().expect("checked in peek");
            // Looked at from this run's second row on only.
            let index = self.index_col.and_then(|k| b.column(k).as_any().downcast_ref::<arrow_array::UInt32Array>().cloned());
            let starts_run = |i: usize| index.as_ref().is_some_and(|a| a.is_null(i) || a.value(i) == 0);
            let start = self.offset;
            let mut end = start;
            while end < b.num_rows() && ids.value(end) == run_id && !(rows > 0 && starts_run(end)) {
                end += 1;
                rows += 1;
            }
            if end > start {
                out.push(b.slice(start, end - start));
            }
            self.offset = end;
            if end < b.num_rows() {
                break;
            }
        }
        Ok(out)
    }
}

/// Merges shards `dirs` into `outdir`; `cancel` stops it between runs (nothing is published then).
pub fn merge(dirs: &[PathBuf], outdir: &Path, overwrite: bool, cancel: &crate::interrupt::Cancel) -> Result<Merged, MergeError> {
    if let Ok(out) = std::fs::canonicalize(outdir) {
        if let Some(d) = dirs.iter().find(|d| std::fs::canonicalize(d).is_ok_and(|d| d == out)) {
            return Err(MergeError::Shard {
                dir: d.clone(),
                msg: format!(
                    "is also the output directory ({}): a merge never replaces one of its shards; give another -o",
                    outdir.display()
                ),
            });
        }
    }
    let shards: Vec<ShardSet> = dirs.iter().map(|d| open_shard(d)).collect::<Result<_, _>>()?;
    let first = &shards[0];
    let n = first.record.shard.n;
    for s in &shards {
        let here = &s.record.shard;
        if here.n != n || here.key != first.record.shard.key {
            return Err(MergeError::Shard {
                dir: s.dir.clone(),
                msg: format!("is {here}, but {} is {}: shards of one job share N and key", first.dir.display(), first.record.shard),
            });
        }
        if let Some(field) = first_difference(&job_of(&s.config), &job_of(&first.config), "") {
            return Err(MergeError::Shard { dir: s.dir.clone(), msg: difference_message(&field, s, first) });
        }
    }
    // The same optional files everywhere: the shards' configurations agree,
    // so a difference here is a damaged or hand-edited set.
    let optional = first.optional_files();
    if let Some(s) = shards.iter().find(|s| s.optional_files() != optional) {
        return Err(MergeError::Shard {
            dir: s.dir.clone(),
            msg: format!(
                "holds [{}], but {} holds [{}]: shards of one job hold the same files (rerun this shard)",
                s.optional_files().join(", "),
                first.dir.display(),
                optional.join(", ")
            ),
        });
    }
    let mut seen = HashSet::new();
    for s in &shards {
        if !seen.insert(s.record.shard.k) {
            return Err(MergeError::Shard { dir: s.dir.clone(), msg: format!("shard {}/{n} is given twice", s.record.shard.k) });
        }
    }
    let missing: Vec<String> = (1..=n).filter(|k| !seen.contains(k)).map(|k| format!("{k}/{n}")).collect();
    if !missing.is_empty() {
        return Err(MergeError::Shards(format!(
            "shard{} {} of this job {} missing: a merge needs every shard (run `trri run … --shard K/{n}` for {})",
            if missing.len() > 1 { "s" } else { "" },
            missing.join(", "),
            if missing.len() > 1 { "are" } else { "is" },
            if missing.len() > 1 { "them" } else { "it" }
        )));
    }
    // Runs in the job's input order: (ordinal, shard).
    let mut order: Vec<(u64, usize)> = Vec::new();
    for (i, s) in shards.iter().enumerate() {
        order.extend(s.record.ordinals.iter().map(|&o| (o, i)));
    }
    order.sort_unstable();
    if order.windows(2).any(|w| w[0].0 == w[1].0) {
        return Err(MergeError::Shards("two shards computed the same run: they are not shards of one job".into()));
    }

    let mut config = first.config.clone();
    config.shard = None;
    config.runs = shards.iter().map(|s| s.config.runs).sum();
    config.failed_runs = shards.iter().map(|s| s.config.failed_runs).sum();
    for s in &shards[1..] {
        for dx in &s.config.dx_m_used {
            if !config.dx_m_used.contains(dx) {
                config.dx_m_used.push(*dx);
            }
        }
        for b in &s.config.rmsva_bases_used {
            if !config.rmsva_bases_used.contains(b) {
                config.rmsva_bases_used.push(b.clone());
            }
        }
    }
    // The shards' GPU work summed (where every shard ran on a GPU).
    config.gpu_counters = shards
        .iter()
        .map(|s| s.config.gpu_counters)
        .collect::<Option<Vec<_>>>()
        .map(|all| all.iter().fold(crate::engine::counters::GpuCounts::default(), |a, c| a.plus(c)));
    let mut by_k: Vec<&ShardSet> = shards.iter().collect();
    by_k.sort_by_key(|s| s.record.shard.k);
    config.merged =
        Some(MergedRecord { n, key: first.record.shard.key.clone(), shards: by_k.iter().map(|s| s.dir.display().to_string()).collect() });
    let config_json = config.to_json();

    let staging = crate::io::results::publish::Staging::open(outdir, overwrite)?;
    let mut rows = Vec::new();
    // Intervals first: every run has rows there, which names the runs in order.
    let mut run_ids: Vec<Vec<String>> = vec![Vec::new(); shards.len()];
    for name in [INTERVALS_FILE, RESPONSES_FILE].into_iter().chain(optional.iter().copied()) {
        let mut cursors = Vec::new();
        let mut schema: Option<SchemaRef> = None;
        for s in &shards {
            let (c, sc) = RunCursor::open(&s.files.file(name), name == INTERVALS_FILE)?;
            let plain = Arc::new(sc.as_ref().clone().with_metadata(std::collections::HashMap::new()));
            match &schema {
                None => schema = Some(plain),
                Some(first_schema) if first_schema.fields() != plain.fields() => {
                    return Err(MergeError::Shard {
                        dir: s.dir.clone(),
                        msg: format!("its {name} has other columns than the first shard's"),
                    })
                }
                Some(_) => {}
            }
            cursors.push(c);
        }
        let schema = schema.expect("at least one shard");
        let path = staging.path(name);
        let file = File::create(&path)
            .map_err(|e| crate::io::results::OutputError::Path { path: path.clone(), msg: format!("cannot write: {e}") })?;
        let fields: Vec<arrow_schema::Field> = schema.fields().iter().map(|f| f.as_ref().clone()).collect();
        let out_err = |e: parquet::errors::ParquetError| crate::io::results::OutputError::Path { path: path.clone(), msg: e.to_string() };
        let props = if OPTIONAL_SET_FILES.contains(&name) {
            crate::io::results::localized_files::properties_of(&fields)
        } else {
            crate::io::results::writer::writer_properties(&fields)
        };
        let mut writer = crate::io::plumbing::column_writer::ParallelWriter::try_new(
            file,
            schema.clone(),
            props,
            crate::io::results::writer::MAX_ROW_GROUP_ROWS,
        )
        .map_err(out_err)?;
        let mut taken = vec![0usize; shards.len()];
        let mut written = 0u64;
        for &(_, i) in &order {
            cancel.check()?;
            let c = &mut cursors[i];
            let run = if name == INTERVALS_FILE {
                let id = c.peek()?.ok_or_else(|| MergeError::Shard {
                    dir: shards[i].dir.clone(),
                    msg: format!("{name} has fewer runs than its trri.config lists: the set is damaged"),
                })?;
                run_ids[i].push(id.clone());
                Some(id)
            } else {
                // A run without responses (a failed run), or without areas, has no rows here.
                let id = &run_ids[i][taken[i]];
                (c.peek()?.as_deref() == Some(id.as_str())).then(|| id.clone())
            };
            taken[i] += 1;
            if let Some(id) = run {
                for b in c.take_run(&id)? {
                    written += b.num_rows() as u64;
                    let b = RecordBatch::try_new(schema.clone(), b.columns().to_vec())
                        .map_err(|e| MergeError::Shard { dir: shards[i].dir.clone(), msg: format!("{name}: {e}") })?;
                    writer.write(&b).map_err(out_err)?;
                }
            }
        }
        for (i, c) in cursors.iter_mut().enumerate() {
            if c.peek()?.is_some() {
                return Err(MergeError::Shard {
                    dir: shards[i].dir.clone(),
                    msg: format!("{name} has runs its trri.config does not list: the set is damaged"),
                });
            }
        }
        let file = writer.close_with(&schema, CONFIG_KEY, &config_json).map_err(out_err)?;
        rows.push(SetFile { name, rows: written, written: file });
    }
    staging.publish(&rows, &config_json, overwrite)?;
    let rows: Vec<(&'static str, u64)> = rows.iter().map(|f| (f.name, f.rows)).collect();
    Ok(Merged {
        shards: shards.len(),
        runs: order.len(),
        interval_rows: rows[0].1,
        response_rows: rows[1].1,
        optional_rows: rows[2..].to_vec(),
    })
}
