//! The indices of SPEC §5, per interval and wheel path.

pub mod analysis;
pub mod intervals;
pub mod iso8608;
pub mod rmsva;
pub mod trri;

pub use analysis::{analyze_run, analyze_runs, FleetMethod, IntervalResult, PathKind, ResponseRow, RunInput, RunResult, Settings};
pub use intervals::{Interval, DEFAULT_INTERVAL_M};
