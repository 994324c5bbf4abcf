//! The computing stage: a group's runs prepared each on its own (profile and
//! reporting intervals), then all their simulations in one lane plan on the
//! job's backend; past the row budget, run by run with the fleet in slices.
//! A group is started, then finished: on a GPU the next group is prepared
//! while the device computes the last.

use rayon::prelude::*;

use super::estimate::{self, response_paths};
use super::groups::JobRun;
use super::{JobConfig, JobError, Reporting};
use crate::engine::device_queue::DeviceQueue;
use crate::engine::Backend;
use crate::indices::intervals::on_measure;
use crate::indices::run::{start_runs, StartedRuns};
use crate::indices::{analyze_runs, RunInput, RunResult};
use crate::profile::{Limits, RawRun, RunFailure, Stations};

/// What became of one run (or of one fleet slice of it).
pub(super) enum Computed {
    Ok {
        result: RunResult,
        dx: f64,
        measured_dx: f64,
        /// The run's first station [m] (where its `start_mp` is).
        start_station_m: f64,
        segment_ids: Option<Vec<String>>,
    },
    /// Nothing to compute, and why (`no_segments: …`, `too_short: …`): a status, not a failure.
    NoIntervals(String),
    Failed(RunFailure),
}

/// Why a run has nothing for the engine (see [`Computed`]).
pub(super) enum Skipped {
    NoIntervals(String),
    Failed(RunFailure),
}

impl From<Skipped> for Computed {
    fn from(s: Skipped) -> Self {
        match s {
            Skipped::NoIntervals(status) => Computed::NoIntervals(status),
            Skipped::Failed(why) => Computed::Failed(why),
        }
    }
}

/// A run ready for the engine: its profile and reporting intervals.
pub(super) struct Prepared {
    input: RunInput,
    /// The run's measured sample spacing [m] (median for irregular stations).
    measured_dx: f64,
    segment_ids: Option<Vec<String>>,
}

/// Checks and prepares one run: its uniform profile and its intervals, or why there is nothing to compute.
fn prepare(input: ToCompute, cfg: &JobConfig, limits: &Limits) -> Result<Prepared, Skipped> {
    let ToCompute { run_id, run, measure_m } = input;
    let run_id = run_id.as_str();
    let raw = run.map_err(Skipped::Failed)?;
    let measured_dx = match &raw.stations {
        Stations::Uniform { dx_m, .. } => *dx_m,
        Stations::Irregular(x) => crate::profile::median_spacing(x).unwrap_or(f64::NAN),
    };
    let profile = raw.into_profile(cfg.dx, cfg.settings.max_gap_m, limits).map_err(|e| Skipped::Failed(RunFailure::Profile(e)))?;
    let paths = response_paths(profile.left.is_some(), profile.right.is_some()) as usize;
    let (start, end) = (profile.start_station_m, profile.end_station_m());
    let count = estimate::intervals(end - start, run_id, &cfg.reporting);
    let reporting = |e: String| Skipped::Failed(RunFailure::Reporting(e));
    let (intervals, segment_ids) = match &cfg.reporting {
        Reporting::Interval(len) => {
            limits.check_intervals(count, paths, cfg.fleet.len()).map_err(reporting)?;
            // Boundaries on the route's measure where the run has a start_mp (its zero's station), else from its start.
            let origin = measure_m.map(|m| start - m);
            (on_measure(start, end, *len, origin, cfg.tail, limits.max_run_intervals).map_err(reporting)?, None)
        }
        Reporting::Segments { table, .. } => match table.runs.get(run_id) {
            Some(segs) => {
                limits.check_intervals(count, paths, cfg.fleet.len()).map_err(reporting)?;
                (segs.clone(), Some(segs.iter().map(|s| s.segment_id.clone().unwrap_or_default()).collect()))
            }
            None => return Err(Skipped::NoIntervals("no_segments: the segment table has no row for this run".into())),
        },
    };
    if intervals.is_empty() {
        let len = profile.end_station_m() - profile.start_station_m;
        return Err(Skipped::NoIntervals(format!("too_short: the run is {len:.1} m long (one sample); an index needs at least two")));
    }
    Ok(Prepared { input: RunInput { profile, intervals }, measured_dx, segment_ids })
}

/// A group of runs started by [`start_group`]: its simulations under way (or
/// its runs prepared, for the run-by-run path), to be finished in order.
pub(super) enum StartedGroup {
    /// All runs in one plan.
    Whole { rest: Vec<Result<PreparedInfo, Skipped>>, started: StartedRuns },
    /// Past the row budget: run by run with the fleet in slices, when finished.
    Sliced(Vec<Result<Prepared, Skipped>>),
}

/// What the writer needs of a prepared run besides its result.
pub(super) struct PreparedInfo {
    dx: f64,
    measured_dx: f64,
    start_station_m: f64,
    segment_ids: Option<Vec<String>>,
}

/// Prepares a group of runs and starts their simulations (on `device`, a
/// GPU's queue, they run while the caller goes on; see
/// [`crate::indices::run::start_runs`]). Past `row_budget` response rows the
/// group is left for [`StartedGroup::finish`] to compute run by run, its
/// fleet in slices.
pub(super) fn start_group(
    runs: Vec<ToCompute>,
    cfg: &JobConfig,
    limits: &Limits,
    backend: &Backend,
    device: Option<&DeviceQueue>,
    row_budget: u64,
) -> StartedGroup {
    let each: Vec<Result<Prepared, Skipped>> = runs.into_par_iter().map(|run| prepare(run, cfg, limits)).collect();
    let rows: u64 = each.iter().flatten().map(|p| rows_of(p) * cfg.fleet.len() as u64).sum();
    if rows > row_budget && cfg.fleet.len() > 1 {
        return StartedGroup::Sliced(each);
    }
    // The profiles move into the engine's plan (no second copy of the group).
    let mut inputs = Vec::new();
    let mut rest = Vec::with_capacity(each.len());
    for p in each {
        rest.push(p.map(|p| {
            let info = PreparedInfo {
                dx: p.input.profile.dx,
                measured_dx: p.measured_dx,
                start_station_m: p.input.profile.start_station_m,
                segment_ids: p.segment_ids,
            };
            inputs.push(p.input);
            info
        }));
    }
    StartedGroup::Whole { rest, started: start_runs(backend, device, inputs, &cfg.fleet, &cfg.settings, &cfg.cancel) }
}

/// Response rows of a prepared run for one fleet entry.
fn rows_of(p: &Prepared) -> u64 {
    let prof = &p.input.profile;
    estimate::response_rows(p.input.intervals.len() as u64, prof.left.is_some(), prof.right.is_some(), 1)
}

impl StartedGroup {
    /// Completes the group and hands each result to `emit` in run order
    /// (run by run: a run's interval rows with its first slice, and each
    /// slice's responses in fleet order).
    pub(super) fn finish(
        self,
        cfg: &JobConfig,
        backend: &Backend,
        row_budget: u64,
        emit: &mut dyn FnMut(usize, Computed, std::ops::Range<usize>) -> Result<(), JobError>,
    ) -> Result<(), JobError> {
        let whole = 0..cfg.fleet.len();
        let engine_error = |e| JobError::engine(backend, e);
        match self {
            StartedGroup::Whole { rest, started } => {
                let mut results = started.finish(backend, &cfg.fleet, &cfg.settings, &cfg.cancel).map_err(engine_error)?.into_iter();
                for (k, p) in rest.into_iter().enumerate() {
                    let c = match p {
                        Ok(PreparedInfo { dx, measured_dx, start_station_m, segment_ids }) => Computed::Ok {
                            result: results.next().expect("one result per prepared run"),
                            dx,
                            measured_dx,
                            start_station_m,
                            segment_ids,
                        },
                        Err(c) => c.into(),
                    };
                    emit(k, c, whole.clone())?;
                }
                Ok(())
            }
            StartedGroup::Sliced(each) => {
                for (k, p) in each.into_iter().enumerate() {
                    let p = match p {
                        Ok(p) => p,
                        Err(c) => {
                            emit(k, c.into(), whole.clone())?;
                            continue;
                        }
                    };
                    let step = (row_budget / rows_of(&p).max(1)).max(1) as usize;
                    let (dx, start_station_m) = (p.input.profile.dx, p.input.profile.start_station_m);
                    let mut input = Some(p.input);
                    let mut first = 0;
                    while first < cfg.fleet.len() {
                        let slice = first..(first + step).min(cfg.fleet.len());
                        cfg.cancel.check()?;
                        let this = if slice.end == cfg.fleet.len() {
                            input.take().expect("kept for the last slice")
                        } else {
                            input.clone().expect("kept")
                        };
                        let result = analyze_runs(backend, vec![this], &cfg.fleet[slice.clone()], &cfg.settings, &cfg.cancel)
                            .map_err(engine_error)?
                            .remove(0);
                        let segment_ids = p.segment_ids.clone();
                        emit(k, Computed::Ok { result, dx, measured_dx: p.measured_dx, start_station_m, segment_ids }, slice.clone())?;
                        first = slice.end;
                    }
                }
                Ok(())
            }
        }
    }
}

/// The runs of a group taken out for computing (their ids and passthrough values stay for writing).
/// With each, where it starts on its route's measure [m from the measure's
/// zero] (`milepost`: the job's `start_mp` column and metres per its unit).
pub(super) fn take_runs(group: &mut [JobRun], milepost: Option<(usize, f64)>) -> Vec<ToCompute> {
    group
        .iter_mut()
        .map(|run| {
            let measure_m = milepost.and_then(|(k, metres)| Some(run.start_mp(k)? * metres));
            ToCompute {
                run_id: run.run_id.clone(),
                run: std::mem::replace(&mut run.run, Err(RunFailure::Unreadable(String::new()))),
                measure_m,
            }
        })
        .collect()
}

/// A run handed to [`compute_group`].
pub(super) struct ToCompute {
    pub run_id: String,
    pub run: Result<RawRun, RunFailure>,
    /// The route measure at the run's first station [m], where it has a `start_mp`.
    pub measure_m: Option<f64>,
}
