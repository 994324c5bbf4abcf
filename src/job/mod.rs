//! `trri run` as stages: the inventories are opened and checked
//! ([`inputs`]), the backend chosen, the output staged; runs are read in
//! groups on a thread of their own ([`groups`]), computed ([`compute`]) and
//! written on another ([`writer`]); the configuration record ([`record`]) and
//! the summary ([`summary`]) close the job. The library prints nothing: the
//! caller gets [`JobEvent`]s while it runs and a [`JobSummary`] at the end.

use std::collections::HashSet;
use std::path::PathBuf;
use std::time::Instant;

use crate::engine::device_queue::DeviceQueue;
use crate::engine::{Backend, BackendChoice};
use crate::indices::Settings;
use crate::interrupt::Cancel;
use crate::io::results::writer::RunMilepost;
use crate::io::results::{ResultSink, RunOutcome, SinkColumns};
use crate::model::FleetEntry;
use crate::profile::{LengthUnit, Limits};

mod compute;
mod error;
mod estimate;
mod groups;
mod inputs;
mod observer;
mod options;
mod record;
mod summary;
mod writer;

use compute::Computed;
pub use error::JobError;
pub use observer::{JobEvent, Observer};
pub use options::{BackendName, RunOptions, DEFAULT_MEMORY_GB};
pub use summary::{peak_memory_bytes, JobSummary, COARSE_DX_FACTOR};

/// How intervals are formed.
#[derive(Debug, Clone)]
pub enum Reporting {
    /// Fixed length [m] from each run's start.
    Interval(f64),
    /// User segments per run_id, from a segment table.
    Segments { path: PathBuf, table: crate::io::segments::SegmentTable },
}

/// Everything `trri run` needs.
#[derive(Debug, Clone)]
pub struct JobConfig {
    pub inputs: Vec<PathBuf>,
    pub outdir: PathBuf,
    pub reporting: Reporting,
    pub fleet: Vec<FleetEntry>,
    pub fleet_file: Option<PathBuf>,
    pub settings: Settings,
    pub elev_unit: Option<LengthUnit>,
    pub dx: Option<f64>,
    pub overwrite: bool,
    /// Memory for profiles in flight [bytes].
    pub memory_budget: u64,
    /// Where the vehicle simulations run (resolved once the inputs are open).
    pub backend: BackendChoice,
    /// The short pieces at a run's ends (`--tail`), where fixed intervals are cut
    /// on the route's measure or from the run's start.
    pub tail: crate::indices::intervals::Tail,
    /// Per-run size limits (the memory bound is added from `memory_budget`).
    pub limits: Limits,
    /// Only this shard's runs (`--shard K/N`); `None`: every run.
    pub shard: Option<crate::shard::Shard>,
    /// Worker threads of the computation; `None`: all cores.
    pub threads: Option<usize>,
    /// Stops the job at its next safe point (nothing is published then).
    pub cancel: Cancel,
    /// Gets the job's events (backend chosen, progress).
    pub observer: Observer,
}

/// The sample interval the spectral weights can be computed for before any
/// run is read: the one `dx_m` every inventory's footer records, or `--dx`
/// where the runs are resampled to it (the rule the runs follow,
/// [`resampled_dx`](crate::profile::raw::resampled_dx)). `None` where the
/// job needs no weights, no interval is known, or the job runs on a pool of
/// its own (`--threads`: the weights' parallel loop would run on the
/// process's global pool); the weights are then computed with the first
/// group's spectra.
fn spectral_weights_dx(cfg: &JobConfig, inputs: &inputs::Inputs) -> Option<f64> {
    if cfg.threads.is_some() || cfg.settings.method != crate::indices::FleetMethod::Spectral || cfg.settings.fleet_of(&cfg.fleet).is_empty()
    {
        return None;
    }
    let mut dxs = inputs.readers.iter().map(|r| r.uniform_dx_m);
    let first = dxs.next().flatten();
    let agreed = first.filter(|&f| dxs.all(|d| d.is_some_and(|d| d.to_bits() == f.to_bits())));
    let dx = match (agreed, cfg.dx) {
        (Some(dx_m), requested) => crate::profile::raw::resampled_dx(requested, dx_m).unwrap_or(dx_m),
        (None, requested) => requested?,
    };
    // A spacing no run may have is left to the runs' own checks (and errors).
    crate::profile::limits::check_dx("dx", dx).is_ok().then_some(dx)
}

/// Runs a job to completion. Runs that cannot be computed are reported in the
/// summary (and the status column); input, fleet or output errors stop the job.
pub fn run_job(cfg: &JobConfig) -> Result<JobSummary, JobError> {
    match cfg.threads {
        // A pool of the job's own, so that an embedding process (the Python
        // binding) can run jobs of different sizes one after another.
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(|i| format!("trri-worker-{i}"))
            .build()
            .map_err(JobError::Threads)?
            .install(|| run_job_on_pool(cfg)),
        None => run_job_on_pool(cfg),
    }
}

fn run_job_on_pool(cfg: &JobConfig) -> Result<JobSummary, JobError> {
    let start = Instant::now();
    crate::kernel::isa::requested().map_err(JobError::Invalid)?;
    let (cpu_start, encode_cpu_start) = (crate::usage::process_cpu_seconds(), crate::io::plumbing::column_writer::encode_cpu_seconds());
    // Every inventory is opened and checked, and the backend chosen, before anything is staged.
    let inputs = inputs::open(cfg)?;
    // Lane-steps of pass 2: every sample of every path through each vehicle the job simulates
    // (none in a fleet-only spectral job, which then opens no GPU to find it has nothing to do).
    let lane_steps = inputs.path_samples.saturating_mul(cfg.settings.lanes_per_sample(&cfg.fleet));
    let (backend, reason) = crate::engine::select(&cfg.backend, lane_steps)?;
    cfg.observer.emit(JobEvent::Backend { name: backend.describe(), reason: reason.clone() });
    let segment_table = match &cfg.reporting {
        Reporting::Segments { table, .. } => Some(table),
        Reporting::Interval(_) => None,
    };
    let sink = ResultSink::create(
        &cfg.outdir,
        cfg.overwrite,
        &SinkColumns {
            passthrough: &inputs.passthrough,
            segments: segment_table.is_some(),
            segment_extra: segment_table.map_or(&[][..], |t| &t.extra_fields[..]),
            rmsva_bases_m: &cfg.settings.rmsva_bases_m,
            fleet: &cfg.fleet,
            milepost_unit: inputs.milepost.as_ref().map(|(_, unit)| unit.as_str()),
            continuous_base_m: cfg.settings.continuous.as_ref().map(|c| c.base_m),
            hotspots: cfg.settings.hotspots.is_some(),
            indices: cfg.settings.indices,
            psd: cfg.settings.psd,
        },
    )?;
    // Where each run's start_mp is among its passthrough values, and metres per milepost unit.
    let milepost = inputs.milepost.as_ref().and_then(|(k, unit)| Some((*k, crate::io::results::writer::metres_per_mp_unit(unit)?)));
    let mut summary = JobSummary { backend: backend.describe(), backend_reason: reason, ..JobSummary::default() };
    let gpu_before = backend.gpu_counts();
    summary.notes.append(&mut inputs.notes.clone());
    if sink.leftovers_removed() > 0 {
        summary.notes.push(format!("{}: removed {} leftovers of interrupted jobs", cfg.outdir.display(), sink.leftovers_removed()));
    }
    let budget = groups::Budget::of(cfg, backend.fills_a_device(), matches!(backend, Backend::Gpu(_)));
    // One run alone may take the whole budget (it is then its own group).
    let limits = Limits { memory: Some((cfg.memory_budget, groups::BYTES_PER_POINT)), ..cfg.limits };
    let input_rows = inputs.input_rows;
    // The computed runs' ids, for the segment table's unmatched rows
    // (duplicates were failed on the reading thread, before a shard's filter).
    let mut seen: HashSet<String> = HashSet::new();

    let weights_dx = spectral_weights_dx(cfg, &inputs);

    let written = std::thread::scope(|scope| -> Result<writer::Written, JobError> {
        // The spectral method's weights depend only on the sample interval and
        // the fleet: computed while the first group is read (a core is then
        // idle), not after its spectra (60 ms of both cores at 256 entries).
        // Joined before the first group is finished, on this thread, which is
        // no rayon worker (no `--threads`): nothing waits on the pool while
        // the pool waits. A panic there is caught (the scope would re-raise
        // it on an error path): the weights are then computed where they are
        // used, and a panic surfaces there as the computation's own.
        let mut weights = weights_dx.and_then(|dx| {
            let fleet = cfg.settings.fleet_of(&cfg.fleet);
            std::thread::Builder::new()
                .name("trri-weights".into())
                .spawn_scoped(scope, move || {
                    let _ = std::panic::catch_unwind(|| crate::indices::fleet_spectra::prepare_weights(dx, fleet));
                })
                .ok()
        });
        // A rendezvous: the reader hands a finished group over and only then
        // starts the next, so at most one group waits beside the one being
        // computed. With a queue of one, the reader (two decoders since
        // issue 24) held a third group: peak 0.40 GB instead of 0.36 (2 M-point groups) on the
        // 2000 lane-km season, for no measurable speed.
        let (tx, groups) = std::sync::mpsc::sync_channel(0);
        scope.spawn(move || groups::read_groups(cfg, inputs, budget, tx));
        // Batches of runs' results, each within a group's row budget (a group's
        // runs, or a slice of a wide fleet), two of them at most in the queue.
        // Sent run by run, two runs in the queue made the computing thread wait
        // for the writer's turn on a core while the workers idled (0.07 s of a
        // 3.3 s season, more in a fleet-only job: issue 24).
        let (wtx, wrx) = std::sync::mpsc::sync_channel::<Vec<writer::WriteJob>>(2);
        // Named, so that profilers (perf --sort comm) tell writing from computing.
        let writer = std::thread::Builder::new()
            .name("trri-writer".into())
            .spawn_scoped(scope, move || writer::write_all(sink, wrx, &cfg.fleet))
            .map_err(|e| JobError::Internal(format!("cannot start the writer thread: {e}")))?;
        // On a GPU, plans go to a device thread: group n+1 is prepared while the device computes group n.
        let device = match &backend {
            Backend::Gpu(_) => {
                Some(DeviceQueue::start(backend.clone()).map_err(|e| JobError::Internal(format!("cannot start the GPU thread: {e}")))?)
            }
            Backend::Cpu(_) => None,
        };
        let mut finish = |group: Vec<groups::JobRun>, started: compute::StartedGroup| -> Result<(), JobError> {
            let group = &group;
            let (mut batch, mut batch_rows): (Vec<writer::WriteJob>, u64) = (Vec::new(), 0);
            // A closed queue means the writer stopped on an error, reported below.
            let send = |batch: Vec<writer::WriteJob>| wtx.send(batch).map_err(|_| JobError::Internal("the result writer stopped".into()));
            started.finish(cfg, &backend, budget.rows, &mut |k, c, slice| {
                let run = &group[k];
                let first = slice.start == 0;
                let outcome = match c {
                    Computed::Ok { result, dx, measured_dx, start_station_m, segment_ids } => {
                        summary.count_computed(&run.run_id, run.ordinal, &result, dx, measured_dx, first);
                        let milepost = milepost.and_then(|(k, metres_per_unit)| {
                            Some(RunMilepost { start_mp: run.start_mp(k)?, start_station_m, metres_per_unit })
                        });
                        RunOutcome::Computed { result, dx_m: dx, segment_ids, with_intervals: first, milepost }
                    }
                    Computed::NoIntervals(status) => {
                        summary.count_uncomputed(&run.run_id, run.ordinal, None);
                        RunOutcome::NoIntervals { status }
                    }
                    Computed::Failed(why) => {
                        summary.count_uncomputed(&run.run_id, run.ordinal, Some(&why));
                        RunOutcome::NoIntervals { status: format!("failed: {why}") }
                    }
                };
                let job = writer::WriteJob {
                    run_id: run.run_id.clone(),
                    passthrough: run.passthrough.clone(),
                    extra: segment_table.and_then(|t| t.extra.get(&run.run_id)).cloned(),
                    outcome,
                    fleet: slice,
                };
                if !batch.is_empty() && batch_rows + job.rows() > budget.rows {
                    send(std::mem::take(&mut batch))?;
                    batch_rows = 0;
                }
                batch_rows += job.rows();
                batch.push(job);
                Ok(())
            })?;
            if !batch.is_empty() {
                send(batch)?;
            }
            cfg.observer.emit(JobEvent::Progress {
                runs: summary.runs,
                failed: summary.failed.len(),
                samples: summary.samples,
                seconds: start.elapsed().as_secs_f64(),
                input_rows,
            });
            Ok(())
        };
        let computed = (|| -> Result<(), JobError> {
            let mut in_flight: Option<(Vec<groups::JobRun>, compute::StartedGroup)> = None;
            for group in groups {
                cfg.cancel.check()?;
                let mut group = group?;
                seen.extend(group.iter().map(|run| run.run_id.clone()));
                let runs = compute::take_runs(&mut group, milepost);
                let started = compute::start_group(runs, cfg, &limits, &backend, device.as_ref(), budget.rows);
                if let Some(w) = weights.take() {
                    let _ = w.join();
                }
                if let Some((g, s)) = in_flight.take() {
                    finish(g, s)?;
                }
                if device.is_some() {
                    in_flight = Some((group, started));
                } else {
                    finish(group, started)?;
                }
            }
            if let Some((g, s)) = in_flight.take() {
                finish(g, s)?;
            }
            Ok(())
        })();
        drop(device);
        drop(wtx);
        let written = writer.join().map_err(|_| JobError::Internal("the result writer panicked".into()))?;
        // The writer's own error explains a stopped queue; else the job's.
        let written = written?;
        computed?;
        Ok(written)
    })?;
    cfg.observer.emit(JobEvent::Computed);
    summary.write_seconds = written.busy_seconds;
    summary.write_cpu_seconds = written.cpu_seconds;
    if let Some(t) = segment_table {
        (summary.unmatched_segments, summary.unmatched_segment_runs) = t.unmatched(&seen);
    }
    // An empty shard is a complete (empty) share: `trri merge` needs every shard's set.
    if summary.runs == 0 && cfg.shard.is_none() {
        let names: Vec<String> = cfg.inputs.iter().map(|p| p.display().to_string()).collect();
        return Err(JobError::Invalid(format!(
            "{}: the inventory holds no runs: nothing to compute (no output written)",
            names.join(", ")
        )));
    }
    summary.gpu_counts = backend.gpu_counts().zip(gpu_before).map(|(after, before)| after.since(&before));
    let config = record::config_json(cfg, &summary, &backend);
    let closing = Instant::now();
    let closing_cpu = crate::usage::thread_cpu_seconds();
    summary.outputs = written.sink.finish(&config, cfg.overwrite)?;
    summary.write_seconds += closing.elapsed().as_secs_f64();
    summary.write_cpu_seconds += crate::usage::thread_cpu_seconds() - closing_cpu;
    summary.write_cpu_seconds += crate::io::plumbing::column_writer::encode_cpu_seconds() - encode_cpu_start;
    summary.cpu_seconds = crate::usage::process_cpu_seconds() - cpu_start;
    summary.seconds = start.elapsed().as_secs_f64();
    summary.peak_memory_bytes = peak_memory_bytes();
    Ok(summary)
}
