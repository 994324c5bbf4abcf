//! Result sets (SPEC §8): the one column table ([`schema`]), the writer of
//! a job's files ([`writer`]), their atomic publication as a set in an
//! output directory ([`publish`], its files flushed to disk by
//! [`durable`]), reading a set back ([`set`]), the
//! configuration record ([`config`]), the check of a published set
//! ([`verify`]), `trri info` of a result file
//! ([`describe`]) and the join of shard sets ([`merge`]).

use std::path::{Path, PathBuf};

pub mod config;
pub mod describe;
mod durable;
pub mod encoding;
pub mod job_columns;
pub mod localized_files;
pub mod merge;
pub mod psd_file;
pub mod publish;
pub mod schema;
pub mod set;
pub mod set_id;
pub mod verify;
pub mod writer;

pub use config::FORMAT_VERSION;
pub use writer::{base_tag, passthrough_fields, ResultSink, RunOutcome, SinkColumns};

/// Key of the job configuration (JSON) in the Parquet footer and in the Arrow schema's metadata.
pub const CONFIG_KEY: &str = "trri.config";

pub const INTERVALS_FILE: &str = "intervals.parquet";
pub const RESPONSES_FILE: &str = "responses.parquet";
/// The continuous IRI at every station (`trri run --continuous`).
pub const CONTINUOUS_FILE: &str = "continuous.parquet";
/// One row per area of localized roughness (`trri run --continuous`).
pub const LOCALIZED_FILE: &str = "localized.parquet";
/// The road's spectrum per interval and wheel path in bands (`--psd`).
pub const PSD_FILE: &str = "psd.parquet";
/// Files a set holds when its job asked for them.
pub const OPTIONAL_SET_FILES: [&str; 3] = [CONTINUOUS_FILE, LOCALIZED_FILE, PSD_FILE];

/// Output failures, naming the path.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {msg}")]
    Path { path: PathBuf, msg: String },
}

pub(crate) fn out_err(path: &Path, msg: impl Into<String>) -> OutputError {
    OutputError::Path { path: path.to_path_buf(), msg: msg.into() }
}
