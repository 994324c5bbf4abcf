//! `trri run`: streams inventories, computes every run in bounded-memory
//! groups on all cores, and writes the result files.

use std::collections::HashSet;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context};
use rayon::prelude::*;

use crate::engine::{Backend, BackendChoice};
use crate::indices::intervals::fixed;
use crate::indices::{analyze_runs, RunInput, RunResult, Settings};
use crate::io::inventory::{InventoryReader, RunItem};
use crate::io::printable;
use crate::io::results::{ResultSink, RunOutcome};
use crate::model::FleetEntry;
use crate::profile::{LengthUnit, Limits};

mod options;
pub use options::{BackendName, RunOptions, DEFAULT_MEMORY_GB};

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
    pub progress: bool,
    /// Print the chosen backend and why on stderr.
    pub announce_backend: bool,
    /// Where the vehicle simulations run (resolved once the inputs are open).
    pub backend: BackendChoice,
    /// Per-run size limits (the memory bound is added from `memory_budget`).
    pub limits: Limits,
    /// Only this shard's runs (`--shard K/N`); `None`: every run.
    pub shard: Option<crate::shard::Shard>,
    /// Worker threads of the computation; `None`: all cores.
    pub threads: Option<usize>,
}

/// Outcome of a job.
#[derive(Debug, Clone, Default)]
pub struct JobSummary {
    pub runs: usize,
    pub failed: Vec<(String, String)>,
    pub intervals: usize,
    /// Response rows flagged `wheel_lift_off`, and one run that has them.
    pub lift_off_rows: usize,
    pub lift_off_example: Option<String>,
    /// Intervals flagged `implausible_roughness`, and one run that has them.
    pub implausible_intervals: usize,
    pub implausible_example: Option<String>,
    pub samples: u64,
    pub seconds: f64,
    pub outputs: Vec<PathBuf>,
    /// Runs resampled (--dx) more than [`COARSE_DX_FACTOR`] times coarser than
    /// they were measured, and one of them with its measured spacing [m].
    pub coarse_dx_runs: usize,
    pub coarse_dx_example: Option<(String, f64)>,
    /// Segment-table rows whose run_id is in no inventory, and those run ids.
    pub unmatched_segments: usize,
    pub unmatched_segment_runs: Vec<String>,
    /// Time spent encoding and writing result rows [s] (on the writer thread,
    /// overlapping the computation, and closing the files).
    pub write_seconds: f64,
    /// CPU time of that writing [s]: the writer thread, the encoding threads
    /// and closing the files; and of the whole job, every thread [s].
    pub write_cpu_seconds: f64,
    pub cpu_seconds: f64,
    /// Peak resident memory of the process [bytes] (Linux; `None` elsewhere).
    pub peak_memory_bytes: Option<u64>,
    /// Per computed run, in output order: its position among the job's runs (for `trri merge`).
    pub ordinals: Vec<u64>,
    /// What ran the simulations, and why it was chosen.
    pub backend: String,
    pub backend_reason: String,
}

impl JobSummary {
    /// What the user should know about a finished job beyond its numbers
    /// (`dx`: the job's `--dx`).
    pub fn warnings(&self, dx: Option<f64>) -> Vec<String> {
        let mut w = Vec::new();
        if let (Some((run, measured)), Some(d)) = (&self.coarse_dx_example, dx) {
            let run = printable(run);
            w.push(format!(
                "--dx {d} m is more than {COARSE_DX_FACTOR}× the measured spacing of {} runs (run '{run}': {measured} m); resampling that coarse smooths away the short wavelengths the vehicles respond to",
                self.coarse_dx_runs
            ));
        }
        if let Some(run) = &self.lift_off_example {
            w.push(format!(
                "{} response rows (run '{}' among them) lift a tyre off the road (its force goes below zero; spectral method: DLC of 1 or more): they are flagged `{}`, and the linear model's load and acceleration figures do not hold there",
                self.lift_off_rows,
                printable(run),
                crate::indices::analysis::FLAG_LIFT_OFF
            ));
        }
        if let Some(run) = &self.implausible_example {
            w.push(format!(
                "{} intervals (run '{}' among them) have indices no road can have (IRI above {} m/km or TRRI above {} m/s2): they are flagged `{}` and left out of rankings; check the profiles' elevation unit (--elev-unit) and the runs themselves",
                self.implausible_intervals,
                printable(run),
                crate::indices::analysis::IMPLAUSIBLE_IRI_M_PER_KM,
                crate::indices::analysis::IMPLAUSIBLE_TRRI_M_S2,
                crate::indices::analysis::FLAG_IMPLAUSIBLE
            ));
        }
        if self.unmatched_segments > 0 {
            let ids = &self.unmatched_segment_runs;
            let shown: Vec<String> = ids.iter().take(10).map(|id| printable(id).into_owned()).collect();
            w.push(format!(
                "{} segment rows name run_ids that are in no inventory, so no row reports them: {}{}",
                self.unmatched_segments,
                shown.join(", "),
                if ids.len() > shown.len() { format!(" … ({} run_ids)", ids.len()) } else { String::new() }
            ));
        }
        w
    }

    /// The one-line account of the job `trri run` prints at the end.
    pub fn line(&self, method: crate::indices::FleetMethod) -> String {
        format!(
            "trri run: {} runs ({} failed), {} intervals{}, {:.1} M samples in {:.2} s ({:.1} M samples/s; writing {:.2} s, {:.0} % of the job's CPU time), method {}, backend {}, peak memory {}; wrote {}",
            self.runs,
            self.failed.len(),
            self.intervals,
            if self.unmatched_segments > 0 { format!(" ({} segment rows unmatched)", self.unmatched_segments) } else { String::new() },
            self.samples as f64 / 1e6,
            self.seconds,
            self.samples as f64 / 1e6 / self.seconds.max(1e-9),
            self.write_seconds,
            100.0 * self.write_cpu_seconds / self.cpu_seconds.max(1e-9),
            method.as_str(),
            self.backend,
            self.peak_memory_bytes.map_or("unknown".to_string(), |b| format!("{:.2} GB", b as f64 / 1e9)),
            self.outputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        )
    }
}

/// `--dx` more than this many times the measured spacing gets a warning.
pub const COARSE_DX_FACTOR: f64 = 4.0;

/// Peak working memory per profile point during analysis [bytes] (raw and
/// prepared f64 paths, mean path, slope series, f32 copies).
const BYTES_PER_POINT: u64 = 160;

/// Largest group of profile points computed at once.
const MAX_GROUP_POINTS: u64 = 4 << 20;

/// What a run costs beyond its points, while it is read, prepared, computed
/// and written [bytes]: its id and passthrough arrays, its plan's lanes
/// (each with its lead-in) and segments, its result rows and their share of
/// the writer's buffers. Measured at about 8 KB a run (100 000 runs of 1 m
/// peaked at 0.78 GB when groups were cut by points alone, issue 26); counted
/// twice, so that many tiny runs stay inside `--memory-gb`.
const RUN_OVERHEAD_BYTES: u64 = 16 << 10;

enum Computed {
    Ok { result: RunResult, dx: f64, measured_dx: f64, segment_ids: Option<Vec<String>> },
    NoIntervals(String),
    Failed(String),
}

/// One run (or one fleet slice of it) for the writer thread.
struct WriteJob {
    run_id: String,
    passthrough: Vec<arrow_array::ArrayRef>,
    extra: Option<Vec<arrow_array::ArrayRef>>,
    outcome: RunOutcome,
    fleet: std::ops::Range<usize>,
}

/// A run ready for the engine: its profile and reporting intervals.
struct Prepared {
    input: RunInput,
    /// The run's measured sample spacing [m] (median for irregular stations).
    measured_dx: f64,
    segment_ids: Option<Vec<String>>,
}

/// Checks and prepares one run: its uniform profile and its intervals, or why there is nothing to compute.
fn prepare(run_id: &str, run: Result<crate::io::RawRun, String>, cfg: &JobConfig, limits: &Limits) -> Result<Prepared, Computed> {
    let raw = run.map_err(Computed::Failed)?;
    let measured_dx = match &raw.stations {
        crate::io::Stations::Uniform { dx_m, .. } => *dx_m,
        crate::io::Stations::Irregular(x) => crate::profile::median_spacing(x).unwrap_or(f64::NAN),
    };
    let profile = raw.into_profile(cfg.dx, cfg.settings.max_gap_m, limits).map_err(Computed::Failed)?;
    // Wheel paths with responses: left, right and (with both) their mean.
    let paths = match (&profile.left, &profile.right) {
        (Some(_), Some(_)) => 3,
        _ => 1,
    };
    let (start, end) = (profile.start_station_m, profile.end_station_m());
    let (intervals, segment_ids) = match &cfg.reporting {
        Reporting::Interval(len) => {
            limits.check_intervals(((end - start) / len).ceil(), paths, cfg.fleet.len()).map_err(Computed::Failed)?;
            (fixed(start, end, *len, limits.max_run_intervals).map_err(Computed::Failed)?, None)
        }
        Reporting::Segments { table, .. } => match table.runs.get(run_id) {
            Some(segs) => {
                limits.check_intervals(segs.len() as f64, paths, cfg.fleet.len()).map_err(Computed::Failed)?;
                (segs.clone(), Some(segs.iter().map(|s| s.segment_id.clone().unwrap_or_default()).collect()))
            }
            None => return Err(Computed::NoIntervals("no_segments: the segment table has no row for this run".into())),
        },
    };
    if intervals.is_empty() {
        let len = profile.end_station_m() - profile.start_station_m;
        return Err(Computed::NoIntervals(format!("too_short: the run is {len:.1} m long (one sample); an index needs at least two")));
    }
    Ok(Prepared { input: RunInput { profile, intervals }, measured_dx, segment_ids })
}

/// Response rows computed at once: a group (or a run) with more is computed
/// one run at a time, its fleet in slices, so that memory stays bounded for
/// any fleet size and interval length.
const MAX_GROUP_ROWS: u64 = 1 << 20;

/// Working memory per response row while it is computed and written [bytes]
/// (the lane sums it comes from, the row, its share of the writer's buffers).
const BYTES_PER_ROW: u64 = 320;

/// Wheel paths with responses: left, right and (with both) their mean.
fn response_paths(left: bool, right: bool) -> u64 {
    if left && right {
        3
    } else {
        1
    }
}

/// Response rows a run read from an inventory will have (an estimate from its
/// stations and the reporting; exact for segments).
fn estimated_rows(item: &RunItem, cfg: &JobConfig) -> u64 {
    let Ok(run) = &item.run else { return 0 };
    let span = match &run.stations {
        crate::io::Stations::Uniform { dx_m, .. } => run.len().saturating_sub(1) as f64 * dx_m,
        crate::io::Stations::Irregular(x) => x.last().zip(x.first()).map_or(0.0, |(b, a)| b - a),
    };
    let intervals = match &cfg.reporting {
        Reporting::Interval(len) => (span / len).ceil().clamp(1.0, 1e15) as u64,
        Reporting::Segments { table, .. } => table.runs.get(&item.run_id).map_or(0, Vec::len) as u64,
    };
    intervals.saturating_mul(response_paths(run.left.is_some(), run.right.is_some())).saturating_mul(cfg.fleet.len() as u64)
}

/// Computes a group of runs and hands each result to `emit` in run order:
/// the runs prepared each on its own, then all their simulations in one lane
/// plan on the job's backend; past `row_budget` response rows, run by
/// run with the fleet in slices (`emit` then gets a run's interval rows with
/// its first slice, and each slice's responses in fleet order).
fn compute_group(
    runs: Vec<(String, Result<crate::io::RawRun, String>)>,
    cfg: &JobConfig,
    limits: &Limits,
    backend: &Backend,
    row_budget: u64,
    emit: &mut dyn FnMut(usize, Computed, std::ops::Range<usize>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let each: Vec<Result<Prepared, Computed>> = runs.into_par_iter().map(|(id, run)| prepare(&id, run, cfg, limits)).collect();
    let rows_of = |p: &Prepared| {
        let prof = &p.input.profile;
        p.input.intervals.len() as u64 * response_paths(prof.left.is_some(), prof.right.is_some())
    };
    let whole = 0..cfg.fleet.len();
    let rows: u64 = each.iter().flatten().map(|p| rows_of(p) * cfg.fleet.len() as u64).sum();
    let analyze = |inputs: Vec<RunInput>, fleet: &[FleetEntry]| {
        analyze_runs(backend, inputs, fleet, &cfg.settings).with_context(|| format!("backend {}", backend.describe()))
    };
    if rows <= row_budget || cfg.fleet.len() == 1 {
        // The profiles move into the engine's plan (no second copy of the group).
        let mut inputs = Vec::new();
        let mut rest = Vec::with_capacity(each.len());
        for p in each {
            rest.push(p.map(|p| {
                let dx = p.input.profile.dx;
                inputs.push(p.input);
                (dx, p.measured_dx, p.segment_ids)
            }));
        }
        let mut results = analyze(inputs, &cfg.fleet)?.into_iter();
        for (k, p) in rest.into_iter().enumerate() {
            let c = match p {
                Ok((dx, measured_dx, segment_ids)) => {
                    Computed::Ok { result: results.next().expect("one result per prepared run"), dx, measured_dx, segment_ids }
                }
                Err(c) => c,
            };
            emit(k, c, whole.clone())?;
        }
        return Ok(());
    }
    for (k, p) in each.into_iter().enumerate() {
        let p = match p {
            Ok(p) => p,
            Err(c) => {
                emit(k, c, whole.clone())?;
                continue;
            }
        };
        let step = (row_budget / rows_of(&p).max(1)).max(1) as usize;
        let dx = p.input.profile.dx;
        let mut input = Some(p.input);
        let mut first = 0;
        while first < cfg.fleet.len() {
            let slice = first..(first + step).min(cfg.fleet.len());
            crate::interrupt::check()?;
            let this =
                if slice.end == cfg.fleet.len() { input.take().expect("kept for the last slice") } else { input.clone().expect("kept") };
            let result = analyze(vec![this], &cfg.fleet[slice.clone()])?.remove(0);
            emit(k, Computed::Ok { result, dx, measured_dx: p.measured_dx, segment_ids: p.segment_ids.clone() }, slice.clone())?;
            first = slice.end;
        }
    }
    Ok(())
}

/// Progress on a terminal: one line on stderr, redrawn at most 5 times a second.
struct Progress {
    enabled: bool,
    start: Instant,
    last: Instant,
    total_rows: u64,
}

impl Progress {
    fn update(&mut self, runs: usize, samples: u64, failed: usize) {
        if !self.enabled || self.last.elapsed().as_millis() < 200 {
            return;
        }
        self.last = Instant::now();
        let t = self.start.elapsed().as_secs_f64();
        crate::diag!(
            "\r  {runs} runs{} ({failed} failed), {:.1} M samples, {:.0} s, {:.1} M samples/s   ",
            if self.total_rows > 0 { format!(" of ~{}", self.total_rows) } else { String::new() },
            samples as f64 / 1e6,
            t,
            samples as f64 / 1e6 / t.max(1e-9)
        );
    }
    fn clear(&self) {
        if self.enabled {
            crate::diag!("\r{:80}\r", "");
        }
    }
}

/// Runs a job to completion. Runs that cannot be computed are reported in the
/// summary (and the status column); input, fleet or output errors stop the job.
pub fn run_job(cfg: &JobConfig) -> anyhow::Result<JobSummary> {
    match cfg.threads {
        // A pool of the job's own, so that an embedding process (the Python
        // binding) can run jobs of different sizes one after another.
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .thread_name(|i| format!("trri-worker-{i}"))
            .build()
            .context("cannot start the worker threads")?
            .install(|| run_job_on_pool(cfg)),
        None => run_job_on_pool(cfg),
    }
}

fn run_job_on_pool(cfg: &JobConfig) -> anyhow::Result<JobSummary> {
    let start = Instant::now();
    let (cpu_start, encode_cpu_start) = (crate::usage::process_cpu_seconds(), crate::io::column_writer::encode_cpu_seconds());
    if cfg.inputs.is_empty() {
        bail!("no inventory given");
    }
    if cfg.settings.method == crate::indices::FleetMethod::Spectral {
        // An undamped suspension has an unbounded resonance: no finite spectral gain.
        if let Some(e) = cfg.fleet.iter().find(|e| e.vehicle.c == 0.0) {
            bail!(
                "--method spectral: vehicle '{}' has no damping (c = 0), whose resonance a spectrum cannot weigh; use --method time, or give it c > 0",
                crate::io::printable(&e.vehicle.name)
            );
        }
    }
    // Every inventory is opened (and checked) before anything is written.
    let mut readers = Vec::new();
    for p in &cfg.inputs {
        readers.push(InventoryReader::open(p, cfg.elev_unit)?);
    }
    // The passthrough columns of the job: every inventory's, in order of first
    // appearance; a run from an inventory without one of them gets null there.
    let mut passthrough: Vec<arrow_schema::FieldRef> = Vec::new();
    let mut origin: Vec<&PathBuf> = Vec::new();
    for (p, r) in cfg.inputs.iter().zip(&readers) {
        for f in crate::io::results::passthrough_fields(p, r.passthrough_fields())? {
            match passthrough.iter().position(|g| g.name() == f.name()) {
                Some(k) if passthrough[k].data_type() != f.data_type() => bail!(
                    "{}: passthrough column '{}' is {}, but {} in {}; one column of a job has one type (cast it in one inventory)",
                    p.display(),
                    f.name(),
                    f.data_type(),
                    passthrough[k].data_type(),
                    origin[k].display()
                ),
                Some(_) => {}
                None => {
                    passthrough.push(f);
                    origin.push(p);
                }
            }
        }
    }
    // The partition column of a shard key is a passthrough column of the job.
    let key_column = match cfg.shard.as_ref().map(|s| &s.key) {
        Some(crate::shard::ShardKey::Column(c)) => match passthrough.iter().position(|f| f.name() == c) {
            Some(k) if !crate::shard::is_key_type(passthrough[k].data_type()) => bail!(
                "--partition-by {c}: the column is {} in {}; a partition column must hold strings or integers (cast it, or shard by run_id)",
                passthrough[k].data_type(),
                origin[k].display()
            ),
            Some(k) => Some(k),
            None => bail!(
                "--partition-by {c}: no passthrough column of that name in the inventories (they have: {})",
                passthrough.iter().map(|f| f.name().as_str()).collect::<Vec<_>>().join(", ")
            ),
        },
        _ => None,
    };
    // A shard decodes the samples of its own runs only (wide layout): the
    // others are read as ids and passthrough values, and dropped below.
    if let Some(shard) = &cfg.shard {
        for r in &mut readers {
            // `None`: keyed by run id; `Some(None)`: this inventory lacks the
            // column, so its runs' key is null, i.e. "" (as in the filter below).
            let file_key = match &shard.key {
                crate::shard::ShardKey::RunId => None,
                crate::shard::ShardKey::Column(c) => Some(r.passthrough_fields().iter().position(|f| f.name() == c)),
            };
            r.select_runs(&|run_id, passthrough| match file_key {
                None => shard.holds(run_id),
                Some(None) => shard.holds(""),
                Some(Some(k)) => crate::shard::key_of(&passthrough[k]).map_or(true, |key| shard.holds(&key)),
            })?;
        }
    }
    // Per inventory: where each job column comes from (None: null).
    let columns_of: Vec<Vec<Option<usize>>> = readers
        .iter()
        .map(|r| passthrough.iter().map(|f| r.passthrough_fields().iter().position(|g| g.name() == f.name())).collect())
        .collect();
    let segment_table = match &cfg.reporting {
        Reporting::Segments { table, .. } => Some(table),
        Reporting::Interval(_) => None,
    };
    let extra_fields = segment_table.map_or(&[][..], |t| &t.extra_fields[..]);
    let mut finished_sink: Option<ResultSink> = None;
    let mut sink = ResultSink::create(
        &cfg.outdir,
        cfg.overwrite,
        &passthrough,
        segment_table.is_some(),
        extra_fields,
        &cfg.settings.rmsva_bases_m,
        &cfg.fleet,
    )?;
    let mut summary = JobSummary::default();
    let mut dx_seen: Vec<f64> = Vec::new();
    let mut progress = Progress {
        enabled: cfg.progress,
        start,
        last: start,
        total_rows: readers.iter().filter(|r| r.layout == crate::io::inventory::Layout::Wide).map(|r| r.rows).sum(),
    };
    let input_bytes: u64 = cfg.inputs.iter().filter_map(|p| std::fs::metadata(p).ok()).map(|m| m.len()).sum();
    let (backend, reason) = crate::engine::select(&cfg.backend, input_bytes)?;
    if cfg.announce_backend {
        crate::diagln!("backend: {} ({reason})", backend.describe());
    }
    summary.backend = backend.describe();
    summary.backend_reason = reason;
    // One group is computed while the next is read and decoded on its own
    // thread, and a third may wait in the queue: each gets a third of the budget.
    // Groups are also kept small enough (a few million points) that the first
    // read and the last computation, which cannot overlap, stay short.
    let budget_points = (cfg.memory_budget / BYTES_PER_POINT / 3).clamp(1, MAX_GROUP_POINTS);
    let mut seen: std::collections::HashSet<String> = std::collections::HashSet::new();
    // One run alone may take the whole budget (it is then its own group).
    let limits = Limits { memory: Some((cfg.memory_budget, BYTES_PER_POINT)), ..cfg.limits };
    // Response rows computed at once: a share of the budget, at most MAX_GROUP_ROWS.
    let row_budget = (cfg.memory_budget / 3 / BYTES_PER_ROW).clamp(4096, MAX_GROUP_ROWS);
    std::thread::scope(|scope| -> anyhow::Result<()> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Vec<RunItem>, crate::io::InputError>>(1);
        scope.spawn(move || {
            let job_fields = &passthrough;
            let mut next_ordinal: u64 = 0;
            // Every run id of the job, before a shard drops any: a run id in
            // two inventories is the same duplicate on every shard as in the whole job.
            let mut ids_so_far: HashSet<String> = HashSet::new();
            for (reader, columns) in readers.into_iter().zip(&columns_of) {
                // This inventory's passthrough values in the job's columns.
                let to_job = |mut item: RunItem| {
                    let mut own = std::mem::take(&mut item.passthrough);
                    item.passthrough = columns
                        .iter()
                        .zip(job_fields)
                        .map(|(c, f)| match c {
                            Some(k) => std::mem::replace(&mut own[*k], arrow_array::new_null_array(f.data_type(), 1)),
                            None => arrow_array::new_null_array(f.data_type(), 1),
                        })
                        .collect();
                    item
                };
                // Every run gets its position in the job's input order; a shard keeps its own runs.
                let shard = cfg.shard.as_ref();
                let ordinal = &mut next_ordinal;
                let ids = &mut ids_so_far;
                let mut reader = reader
                    .map(move |r| r.map(to_job))
                    .map(move |r| {
                        r.map(|mut item| {
                            item.ordinal = *ordinal;
                            *ordinal += 1;
                            if !ids.insert(item.run_id.clone()) && item.run.is_ok() {
                                item.run = Err(format!("duplicate run_id '{}': an earlier inventory of this job has it too", item.run_id));
                            }
                            item
                        })
                    })
                    .filter(move |r| match (r, shard) {
                        (Ok(item), Some(s)) => match key_column {
                            None => s.holds(&item.run_id),
                            Some(k) => match crate::shard::key_of(&item.passthrough[k]) {
                                Ok(key) => s.holds(&key),
                                // A key that cannot be read: every shard keeps the run, whose error says why.
                                Err(_) => true,
                            },
                        },
                        _ => true,
                    })
                    .peekable();
                loop {
                    if crate::interrupt::check().is_err() {
                        return; // the consumer reports it
                    }
                    // A group of runs that fits the budget (at least one run).
                    let mut group: Vec<RunItem> = Vec::new();
                    let (mut points, mut rows) = (0u64, 0u64);
                    while let Some(next) = reader.peek() {
                        // A run's points, and its fixed cost in points' worth of memory.
                        let size = next.as_ref().map_or(0, |item| item.run.as_ref().map_or(0, |r| r.len() as u64))
                            + RUN_OVERHEAD_BYTES / BYTES_PER_POINT;
                        let more_rows = next.as_ref().map_or(0, |item| estimated_rows(item, cfg));
                        if !group.is_empty() && (points + size > budget_points || rows + more_rows > row_budget) {
                            break;
                        }
                        rows += more_rows;
                        match reader.next().expect("peeked") {
                            Ok(item) => group.push(item),
                            Err(e) => {
                                let _ = tx.send(Err(e));
                                return;
                            }
                        }
                        points += size;
                    }
                    if group.is_empty() {
                        break;
                    }
                    if tx.send(Ok(group)).is_err() {
                        return; // the consumer stopped on an error
                    }
                }
            }
        });
        // Rows are encoded and written on their own thread while the next
        // group computes (a queue of two slices bounds the memory).
        let (wtx, wrx) = std::sync::mpsc::sync_channel::<WriteJob>(2);
        // Named, so that profilers (perf --sort comm) tell writing from computing.
        let writer = std::thread::Builder::new().name("trri-writer".into()).spawn_scoped(
            scope,
            move || -> anyhow::Result<(ResultSink, f64, f64)> {
                let mut busy = 0.0;
                for job in wrx {
                    let t = Instant::now();
                    sink.write_run(&job.run_id, &job.passthrough, job.extra.as_deref(), &job.outcome, &cfg.fleet[job.fleet])
                        .with_context(|| format!("run '{}'", crate::io::printable(&job.run_id)))?;
                    busy += t.elapsed().as_secs_f64();
                }
                Ok((sink, busy, crate::usage::thread_cpu_seconds()))
            },
        )?;
        let computed = (|| -> anyhow::Result<()> {
            for group in rx {
                crate::interrupt::check()?;
                let mut group = group?;
                // The computed runs' ids, for the segment table's unmatched rows
                // (duplicates were failed in the reader thread, before a shard's filter).
                seen.extend(group.iter().map(|item| item.run_id.clone()));
                let runs =
                    group.iter_mut().map(|item| (item.run_id.clone(), std::mem::replace(&mut item.run, Err(String::new())))).collect();
                let group = &group;
                compute_group(runs, cfg, &limits, &backend, row_budget, &mut |k, c, slice| {
                    let item = &group[k];
                    let first = slice.start == 0;
                    let outcome = match c {
                        Computed::Ok { result, dx, measured_dx, segment_ids } => {
                            let lifted =
                                result.responses.iter().filter(|r| r.flags.ends_with(crate::indices::analysis::FLAG_LIFT_OFF)).count();
                            if lifted > 0 {
                                summary.lift_off_rows += lifted;
                                summary.lift_off_example.get_or_insert_with(|| item.run_id.clone());
                            }
                            if first {
                                summary.runs += 1;
                                summary.ordinals.push(item.ordinal);
                                // --dx much coarser than measured loses the short wavelengths the vehicles respond to.
                                if dx > COARSE_DX_FACTOR * measured_dx {
                                    summary.coarse_dx_runs += 1;
                                    summary.coarse_dx_example.get_or_insert((item.run_id.clone(), measured_dx));
                                }
                                summary.intervals += result.intervals.len();
                                let flagged = result
                                    .intervals
                                    .iter()
                                    .filter(|iv| iv.flags.split(',').any(|f| f == crate::indices::analysis::FLAG_IMPLAUSIBLE))
                                    .count();
                                if flagged > 0 {
                                    summary.implausible_intervals += flagged;
                                    summary.implausible_example.get_or_insert_with(|| item.run_id.clone());
                                }
                                summary.samples += result.samples;
                                if !dx_seen.contains(&dx) {
                                    dx_seen.push(dx);
                                }
                            }
                            RunOutcome::Computed { result, dx_m: dx, segment_ids, with_intervals: first }
                        }
                        Computed::NoIntervals(status) => {
                            summary.runs += 1;
                            summary.ordinals.push(item.ordinal);
                            RunOutcome::NoIntervals { status }
                        }
                        Computed::Failed(why) => {
                            summary.runs += 1;
                            summary.ordinals.push(item.ordinal);
                            summary.failed.push((item.run_id.clone(), why.clone()));
                            RunOutcome::NoIntervals { status: format!("failed: {why}") }
                        }
                    };
                    let job = WriteJob {
                        run_id: item.run_id.clone(),
                        passthrough: item.passthrough.clone(),
                        extra: segment_table.and_then(|t| t.extra.get(&item.run_id)).cloned(),
                        outcome,
                        fleet: slice,
                    };
                    // A closed queue means the writer stopped on an error, reported below.
                    wtx.send(job).map_err(|_| anyhow::anyhow!("the result writer stopped"))
                })?;
                progress.update(summary.runs, summary.samples, summary.failed.len());
            }
            Ok(())
        })();
        drop(wtx);
        let written = writer.join().map_err(|_| anyhow::anyhow!("internal error: the result writer panicked"))?;
        // The writer's own error explains a stopped queue; else the job's.
        let written = match (written, computed) {
            (Err(e), _) => return Err(e),
            (Ok(_), Err(e)) => return Err(e),
            (Ok((sink, busy, cpu)), Ok(())) => {
                summary.write_seconds = busy;
                summary.write_cpu_seconds = cpu;
                sink
            }
        };
        finished_sink = Some(written);
        Ok(())
    })?;
    let sink = finished_sink.expect("set when the job's scope succeeds");
    progress.clear();
    if let Some(t) = segment_table {
        (summary.unmatched_segments, summary.unmatched_segment_runs) = t.unmatched(&seen);
    }
    if summary.runs == 0 {
        let names: Vec<String> = cfg.inputs.iter().map(|p| p.display().to_string()).collect();
        match &cfg.shard {
            // An empty shard is a complete (empty) share: `trri merge` needs every shard's set.
            Some(_) => {}
            None => bail!("{}: the inventory holds no runs: nothing to compute (no output written)", names.join(", ")),
        }
    }
    let config = config_json(cfg, &summary, &dx_seen, &backend);
    let closing = Instant::now();
    let closing_cpu = crate::usage::thread_cpu_seconds();
    summary.outputs = sink.finish(&config, cfg.overwrite)?;
    summary.write_seconds += closing.elapsed().as_secs_f64();
    summary.write_cpu_seconds += crate::usage::thread_cpu_seconds() - closing_cpu;
    summary.write_cpu_seconds += crate::io::column_writer::encode_cpu_seconds() - encode_cpu_start;
    summary.cpu_seconds = crate::usage::process_cpu_seconds() - cpu_start;
    summary.seconds = start.elapsed().as_secs_f64();
    summary.peak_memory_bytes = peak_memory_bytes();
    Ok(summary)
}

/// The job's configuration, recorded in both result files.
fn config_json(cfg: &JobConfig, summary: &JobSummary, dx_seen: &[f64], backend: &Backend) -> String {
    use crate::io::config::*;
    let fleet = cfg
        .fleet
        .iter()
        .map(|e| {
            let v = &e.vehicle;
            FleetRecord { name: v.name.clone(), k1: v.k1, k2: v.k2, c: v.c, mu: v.mu, ms_kg: v.ms_kg, speed_kmh: e.speed_kmh }
        })
        .collect();
    let rmsva_bases_used = dx_seen
        .iter()
        .map(|&dx| BasesRecord {
            dx_m: dx,
            bases_m: cfg.settings.rmsva_bases_m.iter().map(|&b| crate::indices::rmsva::base_samples(b, dx) as f64 * dx).collect(),
        })
        .collect();
    ResultConfig {
        format_version: FORMAT_VERSION,
        engine: "trri".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        inputs: cfg.inputs.iter().map(|p| p.display().to_string()).collect(),
        // Read when the job had them open; a file that cannot be read again here was read by the job, so this cannot fail in practice.
        input_files: cfg.inputs.iter().filter_map(|p| InputRecord::of(p).ok()).collect(),
        segments_file: match &cfg.reporting {
            Reporting::Segments { path, .. } => InputRecord::of(path).ok(),
            Reporting::Interval(_) => None,
        },
        reporting: match &cfg.reporting {
            Reporting::Interval(m) => ReportingRecord { interval_m: Some(*m), segments: None },
            Reporting::Segments { path, .. } => ReportingRecord { interval_m: None, segments: Some(path.display().to_string()) },
        },
        fleet_file: cfg.fleet_file.as_ref().map(|p| p.display().to_string()),
        fleet,
        iri: IriRecord { vehicle: "golden_car".into(), speed_kmh: 80.0 },
        trri: TrriRecord {
            vehicle: "trri_truck".into(),
            dx_ref_m: crate::indices::trri::DX_REF_M,
            dt_ref_s: cfg.settings.trri_dt_s,
            nfft: crate::indices::trri::NFFT,
        },
        settings: cfg.settings.clone(),
        limits: cfg.limits,
        elev_unit_override: cfg.elev_unit.map(|u| u.to_string()),
        dx_override_m: cfg.dx,
        dx_m_used: dx_seen.to_vec(),
        rmsva_bases_used,
        backend: backend.kind().into(),
        backend_detail: backend.describe(),
        backend_requested: format!("{:?}", cfg.backend),
        backend_reason: Some(summary.backend_reason.clone()),
        kernel_isa: format!("{:?}", crate::kernel::isa::isa()),
        block_len_steps: backend.block_len() as usize,
        method: cfg.settings.method,
        spectral: (cfg.settings.method == crate::indices::FleetMethod::Spectral).then(|| SpectralRecord {
            node_ratio: crate::spectral::fleet::node_ratio(&cfg.fleet),
            lowest_node_cycles_per_m: crate::spectral::fleet::LOWEST_NODE,
            gaussian_mean_abs_factor: crate::spectral::fleet::GAUSSIAN_MEAN_ABS,
        }),
        runs: summary.runs,
        failed_runs: summary.failed.len(),
        shard: cfg.shard.clone().map(|shard| crate::shard::ShardRecord { shard, ordinals: summary.ordinals.clone() }),
        merged: None,
    }
    .to_json()
}

/// The process' peak resident memory so far (`VmHWM` in /proc/self/status).
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Whether progress should be drawn (stderr is a terminal).
pub fn progress_wanted() -> bool {
    std::io::stderr().is_terminal()
}
