//! The analysis commands on what `trri run` wrote: rankings, season
//! comparisons, truck against car, fleet views, plots and the HTML report.
//! They read the result files only (through polars' lazy API), never lanes.

pub mod bands;
pub mod charts;
pub mod commands;
pub mod compare;
pub mod fleet_view;
pub mod plot;
pub mod rank;
pub mod report;
pub mod table;
pub mod truck_car;
pub mod units;

use std::path::{Path, PathBuf};

use polars::prelude::*;
use thiserror::Error;

use crate::io::config::ResultConfig;
use crate::io::results::{INTERVALS_FILE, RESPONSES_FILE};
use crate::io::schema::{self, IntervalStatus, ResponseStatus};
use table::{TableColumn, Values};

/// What stops an analysis command, naming the directory, file or column.
#[derive(Debug, Error)]
pub enum AnalysisError {
    #[error("{dir}: {msg}")]
    Results { dir: PathBuf, msg: String },
    #[error("{path}: column '{column}': {msg}")]
    Column { path: PathBuf, column: String, msg: String },
    #[error("{path}: {msg}")]
    Bands { path: PathBuf, msg: String },
    #[error("{path}: {msg}")]
    Output { path: PathBuf, msg: String },
    #[error("{path}: reading with polars failed")]
    Query {
        path: PathBuf,
        #[source]
        source: PolarsError,
    },
    #[error(transparent)]
    Input(#[from] crate::io::InputError),
    #[error("{0}")]
    Usage(String),
}

/// A published result set: its directory, configuration and files.
#[derive(Debug, Clone)]
pub struct ResultSet {
    /// The directory the user named.
    pub dir: PathBuf,
    pub config: ResultConfig,
    pub intervals: PathBuf,
    pub responses: PathBuf,
    /// Column names of each file.
    pub interval_columns: Vec<String>,
    pub response_columns: Vec<String>,
    /// Rows of each file.
    pub interval_rows: u64,
    pub response_rows: u64,
}

impl ResultSet {
    /// Opens the current set of a `trri run` output directory, verified
    /// against its manifest, with its `trri.config` checked.
    pub fn open(dir: &Path) -> Result<Self, AnalysisError> {
        let err = |msg: String| AnalysisError::Results { dir: dir.to_path_buf(), msg };
        if !dir.is_dir() {
            return Err(err("not a directory: pass the output directory of `trri run` (its -o)".into()));
        }
        let verified = crate::io::publish::verify(dir)?
            .ok_or_else(|| err("holds no result set (no manifest.json): pass the output directory of `trri run`".into()))?;
        let intervals = verified.dir.join(INTERVALS_FILE);
        let responses = verified.dir.join(RESPONSES_FILE);
        let config = crate::io::describe::result_config(&intervals)?
            .ok_or_else(|| err(format!("{} has no trri.config: not written by trri run", intervals.display())))?;
        let names = |path: &Path| -> Result<(Vec<String>, u64), AnalysisError> {
            let file = std::fs::File::open(path).map_err(|e| crate::io::InputError::file(path, format!("cannot open: {e}")))?;
            let b = crate::io::inventory::builder_of(path, file)?;
            let rows = b.metadata().file_metadata().num_rows().max(0) as u64;
            Ok((b.schema().fields().iter().map(|f| f.name().clone()).collect(), rows))
        };
        let ((interval_columns, interval_rows), (response_columns, response_rows)) = (names(&intervals)?, names(&responses)?);
        Ok(ResultSet {
            dir: dir.to_path_buf(),
            interval_columns,
            response_columns,
            interval_rows,
            response_rows,
            config,
            intervals,
            responses,
        })
    }

    fn scan(path: &Path) -> Result<LazyFrame, AnalysisError> {
        LazyFrame::scan_parquet(PlRefPath::new(path.to_string_lossy().as_ref()), ScanArgsParquet::default())
            .map_err(|source| AnalysisError::Query { path: path.to_path_buf(), source })
    }

    /// Interval rows that carry computed indices (status ok or partial), with `length_m`.
    pub fn computed_intervals(&self) -> Result<LazyFrame, AnalysisError> {
        Ok(Self::scan(&self.intervals)?
            .filter(col("status").eq(lit("ok")).or(starts_with_partial(col("status"))))
            .with_column((col("to_m") - col("from_m")).alias("length_m")))
    }

    /// Response rows with numbers (status other than no_data), with `length_m`.
    pub fn responses_with_values(&self) -> Result<LazyFrame, AnalysisError> {
        Ok(Self::scan(&self.responses)?
            .filter(col("status").neq(lit(ResponseStatus::NoData.as_str())))
            .with_column((col("to_m") - col("from_m")).alias("length_m")))
    }

    /// Checks that `column` is a numeric index of `intervals.parquet`.
    pub fn interval_index(&self, column: &str) -> Result<(), AnalysisError> {
        self.check_index(column, &self.interval_columns, &self.intervals)
    }

    /// Checks that `column` is a numeric index of `responses.parquet`.
    pub fn response_index(&self, column: &str) -> Result<(), AnalysisError> {
        self.check_index(column, &self.response_columns, &self.responses)
    }

    fn check_index(&self, column: &str, have: &[String], path: &Path) -> Result<(), AnalysisError> {
        let is_index = |c: &str| schema::lookup(c).is_some_and(|c| c.index);
        if have.iter().any(|c| c == column) && is_index(column) {
            return Ok(());
        }
        let indices: Vec<&str> = have.iter().map(String::as_str).filter(|c| is_index(c)).collect();
        Err(AnalysisError::Column {
            path: path.to_path_buf(),
            column: column.to_string(),
            msg: format!("is not an index of this file; choose one of: {}", indices.join(", ")),
        })
    }

    /// Checks that `column` is in `intervals.parquet` (a passthrough id to group by).
    pub fn interval_column(&self, column: &str) -> Result<(), AnalysisError> {
        if self.interval_columns.iter().any(|c| c == column) {
            return Ok(());
        }
        Err(AnalysisError::Column {
            path: self.intervals.clone(),
            column: column.to_string(),
            msg: format!("no such column; it has: {}", self.interval_columns.join(", ")),
        })
    }

    /// The stored unit of a column (from the table of result columns).
    pub fn unit_of(column: &str) -> &'static str {
        schema::lookup(column).and_then(|c| c.unit).unwrap_or("")
    }
}

/// Whether a status is `partial: …` ([`IntervalStatus::Partial`], the only
/// status besides `ok` with numbers): as a range of strings, `"partial: "` ≤ s
/// < `"partial;"` (';' follows ':'), which needs no string kernels.
fn starts_with_partial(status: Expr) -> Expr {
    debug_assert!(IntervalStatus::parse("partial: x").is_computed());
    status.clone().gt_eq(lit("partial: ")).and(status.lt(lit("partial;")))
}

/// The length-weighted combination of a column over the rows of a group:
/// a mean, a root mean square (for RMS indices: sqrt(Σ l·v²/Σ l)) or a
/// maximum, as the table of result columns says ([`schema::Combine`]).
pub fn over_length(column: &str) -> Expr {
    let v = || col(column);
    let length = || col("length_m").filter(v().is_not_null()).sum();
    match schema::combine_of(column) {
        schema::Combine::Mean => (v() * col("length_m")).sum() / length(),
        schema::Combine::Rms => ((v() * v() * col("length_m")).sum() / length()).sqrt(),
        schema::Combine::Max => v().max(),
    }
}

/// What [`over_length`] computes, in words for titles.
pub fn over_length_phrase(column: &str) -> &'static str {
    match schema::combine_of(column) {
        schema::Combine::Mean => "length-weighted mean",
        schema::Combine::Rms => "length-weighted RMS",
        schema::Combine::Max => "maximum",
    }
}

/// The first `n` rows of a query over at most `rows` rows: no limit when `n`
/// covers them all (polars' streaming top-k reserves room for `n` rows at once).
pub fn first(frame: LazyFrame, n: usize, rows: u64) -> LazyFrame {
    if n as u64 >= rows {
        frame
    } else {
        frame.limit(n as IdxSize)
    }
}

/// Column expressions for these names, each once (a group column may be one of the ids).
pub fn distinct_columns(names: &[&str]) -> Vec<Expr> {
    let mut seen: Vec<&str> = Vec::new();
    for n in names {
        if !seen.contains(n) {
            seen.push(n);
        }
    }
    seen.into_iter().map(col).collect()
}

/// Runs a lazy query, naming the file it reads when it fails.
/// Polars' streaming engine: the same answers in bounded batches (on 12 M
/// response rows it took 6.3 s and 3.8 GB where the in-memory engine took
/// 10.8 s and 5.7 GB).
pub fn collect(frame: LazyFrame, path: &Path) -> Result<DataFrame, AnalysisError> {
    let q = |source| AnalysisError::Query { path: path.to_path_buf(), source };
    Ok(frame.collect_with_engine(Engine::Streaming).map_err(q)?.unwrap_single())
}

/// A column of a collected frame as numbers (any numeric type).
pub fn numbers(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<Option<f64>>, AnalysisError> {
    let q = |source| AnalysisError::Query { path: path.to_path_buf(), source };
    let s = df.column(name).map_err(q)?.as_materialized_series().cast(&DataType::Float64).map_err(q)?;
    // An aggregate over no rows is NaN in polars; the engine never writes NaN: both mean "no value".
    Ok(s.f64().map_err(q)?.iter().map(|v| v.filter(|x| !x.is_nan())).collect())
}

/// A column of a collected frame as text (any type, shown as polars shows it).
pub fn texts(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<Option<String>>, AnalysisError> {
    let q = |source| AnalysisError::Query { path: path.to_path_buf(), source };
    let s = df.column(name).map_err(q)?.as_materialized_series().cast(&DataType::String).map_err(q)?;
    Ok(s.str().map_err(q)?.iter().map(|o| o.map(str::to_string)).collect())
}

/// A numeric result column of a frame as a table column with its stored unit.
pub fn index_column(df: &DataFrame, name: &str, shown_as: &str, path: &Path) -> Result<TableColumn, AnalysisError> {
    Ok(TableColumn::number(shown_as, ResultSet::unit_of(name), 3, numbers(df, name, path)?))
}

/// Station columns (`from_m`, `to_m`) of a frame.
pub fn station_columns(df: &DataFrame, path: &Path) -> Result<Vec<TableColumn>, AnalysisError> {
    Ok(vec![
        TableColumn::number("from", "m", 1, numbers(df, "from_m", path)?),
        TableColumn::number("to", "m", 1, numbers(df, "to_m", path)?),
    ])
}

/// 1-based positions as a table column.
pub fn rank_column(n: usize) -> TableColumn {
    TableColumn::int("rank", (1..=n as i64).map(Some).collect())
}

/// Integer-valued numbers (interval_index) as an Int column.
pub fn int_column(df: &DataFrame, name: &str, path: &Path) -> Result<TableColumn, AnalysisError> {
    Ok(TableColumn {
        name: name.to_string(),
        unit: None,
        quantity: units::Quantity::Value,
        values: Values::Int(numbers(df, name, path)?.into_iter().map(|v| v.map(|x| x as i64)).collect()),
    })
}
