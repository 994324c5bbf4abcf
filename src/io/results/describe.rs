//! `trri info` on a result file: what it holds, in short — rows, runs, status
//! counts, the range of every index with its unit, and the configuration.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;

use arrow_array::{Array, Float64Array, StringArray};

use crate::io::results::config::ResultConfig;
use crate::io::results::CONFIG_KEY;
use crate::io::InputError;

/// The job configuration of a result file (`trri.config`), if it is one,
/// checked against the format version this build reads.
pub fn result_config(path: &Path) -> Result<Option<ResultConfig>, InputError> {
    let file = File::open(path).map_err(|e| InputError::file(path, format!("cannot open: {e}")))?;
    let builder = crate::io::plumbing::checked::builder_of(path, file)?;
    let kv = builder.metadata().file_metadata().key_value_metadata();
    let Some(text) = kv.and_then(|kv| kv.iter().find(|e| e.key == CONFIG_KEY)).and_then(|e| e.value.clone()) else { return Ok(None) };
    ResultConfig::from_json(&text).map(Some).map_err(|e| InputError::file(path, e.to_string()))
}

#[derive(Default)]
struct Range {
    min: f64,
    max: f64,
    values: u64,
    nulls: u64,
}

/// A short description of a result file written by `trri run`.
pub fn describe_results(path: &Path, config: &ResultConfig) -> Result<String, InputError> {
    let file = File::open(path).map_err(|e| InputError::file(path, format!("cannot open: {e}")))?;
    let builder = crate::io::plumbing::checked::builder_of(path, file)?;
    let schema = builder.schema().clone();
    let reader = builder.with_batch_size(65_536).build().map_err(|e| InputError::file(path, e.to_string()))?;
    let mut rows = 0u64;
    let mut runs = std::collections::HashSet::new();
    let mut status: BTreeMap<String, u64> = BTreeMap::new();
    let mut ranges: BTreeMap<usize, Range> = BTreeMap::new();
    for batch in crate::io::plumbing::checked::guarded_batches(path, reader) {
        let batch = batch?;
        rows += batch.num_rows() as u64;
        for (k, f) in schema.fields().iter().enumerate() {
            let col = batch.column(k);
            if let Some(a) = col.as_any().downcast_ref::<StringArray>() {
                match f.name().as_str() {
                    "run_id" => runs.extend((0..a.len()).filter(|&i| a.is_valid(i)).map(|i| a.value(i).to_string())),
                    // "partial: trri_short,…" and "failed: why" count by their kind.
                    "status" => (0..a.len()).filter(|&i| a.is_valid(i)).for_each(|i| {
                        let kind = a.value(i).split(':').next().unwrap_or("").to_string();
                        *status.entry(kind).or_default() += 1;
                    }),
                    _ => {}
                }
            } else if let Some(a) = col.as_any().downcast_ref::<Float64Array>() {
                let r = ranges.entry(k).or_insert(Range { min: f64::INFINITY, max: f64::NEG_INFINITY, ..Default::default() });
                for i in 0..a.len() {
                    if a.is_valid(i) {
                        r.min = r.min.min(a.value(i));
                        r.max = r.max.max(a.value(i));
                        r.values += 1;
                    } else {
                        r.nulls += 1;
                    }
                }
            }
        }
    }
    let mut out = format!(
        "{}: trri results (format_version {}, trri {}), {rows} rows, {} runs\n",
        path.display(),
        config.format_version,
        config.version,
        runs.len()
    );
    if !status.is_empty() {
        let s: Vec<String> = status.iter().map(|(k, n)| format!("{k} {n}")).collect();
        out += &format!("  status: {}\n", s.join(", "));
    }
    out += &format!(
        "  configuration: {}, fleet of {} vehicle-speeds, backend {}, method {}{}\n",
        config.reporting_phrase(),
        config.fleet.len(),
        config.backend_detail,
        config.settings.method.as_str(),
        if config.settings.indices.is_all() { String::new() } else { format!(", indices {}", config.settings.indices) },
    );
    for (k, r) in &ranges {
        let f = schema.field(*k);
        let unit = f.metadata().get("unit").map_or(String::new(), |u| format!(" [{u}]"));
        // The file's own word for its column first (the optional files' from_m is an area's, not an interval's).
        let about = f
            .metadata()
            .get("description")
            .cloned()
            .or_else(|| crate::io::results::schema::lookup(f.name()).map(|c| c.description.to_string()))
            .map_or(String::new(), |d| format!("  {d}"));
        if r.values > 0 {
            out += &format!("  {:<26} {:>14.6} … {:<14.6}{unit}  ({} values, {} null){about}\n", f.name(), r.min, r.max, r.values, r.nulls);
        } else {
            out += &format!("  {:<26} all {} null{unit}{about}\n", f.name(), r.nulls);
        }
    }
    Ok(out)
}
