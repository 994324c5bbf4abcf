//! `trri run`: streams inventories, computes every run in bounded-memory
//! groups on all cores, and writes the result files.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context};
use rayon::prelude::*;

use crate::engine::{Backend, BackendChoice};
use crate::indices::intervals::fixed;
use crate::indices::{analyze_runs, RunInput, RunResult, Settings};
use crate::io::inventory::{InventoryReader, RunItem};
use crate::io::results::{ResultSink, RunOutcome};
use crate::model::FleetEntry;
use crate::profile::LengthUnit;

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
    /// Where the vehicle simulations run (resolved once the inputs are open).
    pub backend: BackendChoice,
}

/// Outcome of a job.
#[derive(Debug, Clone, Default)]
pub struct JobSummary {
    pub runs: usize,
    pub failed: Vec<(String, String)>,
    pub intervals: usize,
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
    /// What ran the simulations, and why it was chosen.
    pub backend: String,
    pub backend_reason: String,
}

/// `--dx` more than this many times the measured spacing gets a warning.
pub const COARSE_DX_FACTOR: f64 = 4.0;

/// Peak working memory per profile point during analysis [bytes] (raw and
/// prepared f64 paths, mean path, slope series, f32 copies).
const BYTES_PER_POINT: u64 = 160;

/// Largest group of profile points computed at once.
const MAX_GROUP_POINTS: u64 = 4 << 20;

enum Computed {
    Ok { result: RunResult, dx: f64, measured_dx: f64, segment_ids: Option<Vec<String>> },
    NoIntervals(String),
    Failed(String),
}

/// A run ready for the engine: its profile and reporting intervals.
struct Prepared {
    input: RunInput,
    /// The run's measured sample spacing [m] (median for irregular stations).
    measured_dx: f64,
    segment_ids: Option<Vec<String>>,
}

/// Checks and prepares one run: its uniform profile and its intervals, or why there is nothing to compute.
fn prepare(run_id: &str, run: Result<crate::io::RawRun, String>, cfg: &JobConfig) -> Result<Prepared, Computed> {
    let raw = run.map_err(Computed::Failed)?;
    let measured_dx = match &raw.stations {
        crate::io::Stations::Uniform { dx_m, .. } => *dx_m,
        crate::io::Stations::Irregular(x) => crate::profile::median_spacing(x).unwrap_or(f64::NAN),
    };
    let profile = raw.into_profile(cfg.dx, cfg.settings.max_gap_m).map_err(Computed::Failed)?;
    let (intervals, segment_ids) = match &cfg.reporting {
        Reporting::Interval(len) => (fixed(profile.start_station_m, profile.end_station_m(), *len), None),
        Reporting::Segments { table, .. } => match table.runs.get(run_id) {
            Some(segs) => (segs.clone(), Some(segs.iter().map(|s| s.segment_id.clone().unwrap_or_default()).collect())),
            None => return Err(Computed::NoIntervals("no_segments: the segment table has no row for this run".into())),
        },
    };
    if intervals.is_empty() {
        let len = profile.end_station_m() - profile.start_station_m;
        return Err(Computed::NoIntervals(format!("too_short: the run is {len:.1} m long (one sample); an index needs at least two")));
    }
    Ok(Prepared { input: RunInput { profile, intervals }, measured_dx, segment_ids })
}

/// Computes a group of runs: each prepared on its own, then all their
/// simulations in one lane plan on the job's backend.
fn compute_group(items: &mut [RunItem], cfg: &JobConfig, backend: &Backend) -> anyhow::Result<Vec<Computed>> {
    let mut prepared: Vec<Result<(f64, f64, Option<Vec<String>>), Computed>> = Vec::with_capacity(items.len());
    let mut inputs: Vec<RunInput> = Vec::new();
    let each: Vec<Result<Prepared, Computed>> = items
        .par_iter_mut()
        .map(|item| {
            let run = std::mem::replace(&mut item.run, Err(String::new()));
            prepare(&item.run_id, run, cfg)
        })
        .collect();
    // The profiles move into the engine's plan (no second copy of the group).
    for p in each {
        prepared.push(p.map(|p| {
            let dx = p.input.profile.dx;
            inputs.push(p.input);
            (dx, p.measured_dx, p.segment_ids)
        }));
    }
    let mut results =
        analyze_runs(backend, inputs, &cfg.fleet, &cfg.settings).with_context(|| format!("backend {}", backend.describe()))?.into_iter();
    Ok(prepared
        .into_iter()
        .map(|p| match p {
            Ok((dx, measured_dx, segment_ids)) => {
                Computed::Ok { result: results.next().expect("one result per prepared run"), dx, measured_dx, segment_ids }
            }
            Err(c) => c,
        })
        .collect())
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
        eprint!(
            "\r  {runs} runs{} ({failed} failed), {:.1} M samples, {:.0} s, {:.1} M samples/s   ",
            if self.total_rows > 0 { format!(" of ~{}", self.total_rows) } else { String::new() },
            samples as f64 / 1e6,
            t,
            samples as f64 / 1e6 / t.max(1e-9)
        );
    }
    fn clear(&self) {
        if self.enabled {
            eprint!("\r{:80}\r", "");
        }
    }
}

/// Runs a job to completion. Runs that cannot be computed are reported in the
/// summary (and the status column); input, fleet or output errors stop the job.
pub fn run_job(cfg: &JobConfig) -> anyhow::Result<JobSummary> {
    let start = Instant::now();
    if cfg.inputs.is_empty() {
        bail!("no inventory given");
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
    eprintln!("backend: {} ({reason})", backend.describe());
    summary.backend = backend.describe();
    summary.backend_reason = reason;
    // One group is computed while the next is read and decoded on its own
    // thread, and a third may wait in the queue: each gets a third of the budget.
    // Groups are also kept small enough (a few million points) that the first
    // read and the last computation, which cannot overlap, stay short.
    let budget_points = (cfg.memory_budget / BYTES_PER_POINT / 3).clamp(1, MAX_GROUP_POINTS);
    let mut seen: std::collections::HashSet<String> = std::collections::HashSet::new();
    std::thread::scope(|scope| -> anyhow::Result<()> {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<Vec<RunItem>, crate::io::InputError>>(1);
        scope.spawn(move || {
            let job_fields = &passthrough;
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
                let mut reader = reader.map(move |r| r.map(to_job)).peekable();
                loop {
                    // A group of runs that fits the budget (at least one run).
                    let mut group: Vec<RunItem> = Vec::new();
                    let mut points = 0u64;
                    while let Some(next) = reader.peek() {
                        let size = next.as_ref().map_or(0, |item| item.run.as_ref().map_or(0, |r| r.len() as u64));
                        if !group.is_empty() && points + size > budget_points {
                            break;
                        }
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
        for group in rx {
            let mut group = group?;
            // Run ids are unique across all inventories of a job, not only within one.
            for item in &mut group {
                if !seen.insert(item.run_id.clone()) && item.run.is_ok() {
                    item.run = Err(format!("duplicate run_id '{}': an earlier inventory of this job has it too", item.run_id));
                }
            }
            let computed = compute_group(&mut group, cfg, &backend)?;
            for (item, c) in group.iter().zip(&computed) {
                summary.runs += 1;
                let outcome = match c {
                    Computed::Ok { result, dx, measured_dx, segment_ids } => {
                        // --dx much coarser than measured loses the short wavelengths the vehicles respond to.
                        if *dx > COARSE_DX_FACTOR * measured_dx {
                            summary.coarse_dx_runs += 1;
                            summary.coarse_dx_example.get_or_insert((item.run_id.clone(), *measured_dx));
                        }
                        summary.intervals += result.intervals.len();
                        summary.samples += result.samples;
                        if !dx_seen.contains(dx) {
                            dx_seen.push(*dx);
                        }
                        RunOutcome::Computed { result, dx_m: *dx, segment_ids: segment_ids.clone() }
                    }
                    Computed::NoIntervals(status) => RunOutcome::NoIntervals { status: status.clone() },
                    Computed::Failed(why) => {
                        summary.failed.push((item.run_id.clone(), why.clone()));
                        RunOutcome::NoIntervals { status: format!("failed: {why}") }
                    }
                };
                let extra = segment_table.and_then(|t| t.extra.get(&item.run_id)).map(Vec::as_slice);
                sink.write_run(&item.run_id, &item.passthrough, extra, &outcome, &cfg.fleet)
                    .with_context(|| format!("run '{}'", item.run_id))?;
            }
            progress.update(summary.runs, summary.samples, summary.failed.len());
        }
        Ok(())
    })?;
    progress.clear();
    if let Some(t) = segment_table {
        (summary.unmatched_segments, summary.unmatched_segment_runs) = t.unmatched(&seen);
    }
    if summary.runs == 0 {
        let names: Vec<String> = cfg.inputs.iter().map(|p| p.display().to_string()).collect();
        bail!("{}: the inventory holds no runs: nothing to compute (no output written)", names.join(", "));
    }
    summary.seconds = start.elapsed().as_secs_f64();
    let config = config_json(cfg, &summary, &dx_seen, &backend);
    let (a, b) = sink.finish(&config, cfg.overwrite)?;
    summary.outputs = vec![a, b];
    Ok(summary)
}

/// The job's configuration, recorded in both result files.
fn config_json(cfg: &JobConfig, summary: &JobSummary, dx_seen: &[f64], backend: &Backend) -> String {
    use serde_json::json;
    let fleet: Vec<_> = cfg
        .fleet
        .iter()
        .map(|e| {
            let v = &e.vehicle;
            json!({"name": v.name, "k1": v.k1, "k2": v.k2, "c": v.c, "mu": v.mu, "ms_kg": v.ms_kg, "speed_kmh": e.speed_kmh})
        })
        .collect();
    let bases: Vec<_> = dx_seen
        .iter()
        .map(|&dx| {
            let used: Vec<f64> =
                cfg.settings.rmsva_bases_m.iter().map(|&b| crate::indices::rmsva::base_samples(b, dx) as f64 * dx).collect();
            json!({"dx_m": dx, "bases_m": used})
        })
        .collect();
    json!({
        "format_version": crate::io::results::FORMAT_VERSION,
        "engine": "trri",
        "version": env!("CARGO_PKG_VERSION"),
        "inputs": cfg.inputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "reporting": match &cfg.reporting {
            Reporting::Interval(m) => json!({"interval_m": m}),
            Reporting::Segments { path, .. } => json!({"segments": path.display().to_string()}),
        },
        "fleet_file": cfg.fleet_file.as_ref().map(|p| p.display().to_string()),
        "fleet": fleet,
        "iri": {"vehicle": "golden_car", "speed_kmh": 80.0},
        "trri": {"vehicle": "trri_truck", "dx_ref_m": crate::indices::trri::DX_REF_M, "dt_ref_s": cfg.settings.trri_dt_s, "nfft": crate::indices::trri::NFFT},
        "settings": cfg.settings,
        "elev_unit_override": cfg.elev_unit.map(|u| u.to_string()),
        "dx_override_m": cfg.dx,
        "dx_m_used": dx_seen,
        "rmsva_bases_used": bases,
        "backend": backend.kind(),
        "backend_detail": backend.describe(),
        "backend_requested": format!("{:?}", cfg.backend),
        "backend_reason": summary.backend_reason,
        "kernel_isa": format!("{:?}", crate::kernel::isa::isa()),
        "block_len_steps": backend.block_len(),
        "method": "time",
        "runs": summary.runs,
        "failed_runs": summary.failed.len(),
    })
    .to_string()
}

/// Whether progress should be drawn (stderr is a terminal).
pub fn progress_wanted() -> bool {
    std::io::stderr().is_terminal()
}
