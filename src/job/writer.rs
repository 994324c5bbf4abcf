//! The writing stage: rows are encoded and written on a thread of their own
//! while the next group computes (a queue of two batches, each within a
//! group's row budget, bounds the memory).

use std::sync::mpsc::Receiver;
use std::time::Instant;

use arrow_array::ArrayRef;

use super::JobError;
use crate::io::results::{ResultSink, RunOutcome};
use crate::model::FleetEntry;

/// One run (or one fleet slice of it) for the writer thread.
pub(super) struct WriteJob {
    pub run_id: String,
    pub passthrough: Vec<ArrayRef>,
    pub extra: Option<Vec<ArrayRef>>,
    pub outcome: RunOutcome,
    pub fleet: std::ops::Range<usize>,
}

impl WriteJob {
    /// Rows the job writes (intervals and responses; one for a run without intervals).
    pub fn rows(&self) -> u64 {
        match &self.outcome {
            RunOutcome::Computed { result, with_intervals, .. } => {
                (if *with_intervals { result.intervals.len() } else { 0 } + result.responses.len()) as u64
            }
            RunOutcome::NoIntervals { .. } => 1,
        }
    }
}

/// What the writer thread hands back: the sink to finish, the seconds it
/// was busy writing, and its thread's CPU time [s].
pub(super) struct Written {
    pub sink: ResultSink,
    pub busy_seconds: f64,
    pub cpu_seconds: f64,
}

/// Writes every job of `jobs` to `sink` until the queue closes.
pub(super) fn write_all(mut sink: ResultSink, batches: Receiver<Vec<WriteJob>>, fleet: &[FleetEntry]) -> Result<Written, JobError> {
    let mut busy = 0.0;
    for job in batches.into_iter().flatten() {
        let t = Instant::now();
        sink.write_run(&job.run_id, &job.passthrough, job.extra.as_deref(), &job.outcome, &fleet[job.fleet])
            .map_err(|source| JobError::Write { run: job.run_id.clone(), source })?;
        busy += t.elapsed().as_secs_f64();
    }
    Ok(Written { sink, busy_seconds: busy, cpu_seconds: crate::usage::thread_cpu_seconds() })
}
