//! The command line (SPEC §10).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{bail, Context};
use arrow_array::builder::{Float64Builder, ListBuilder};
use arrow_array::{ArrayRef, Float64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use clap::{Parser, Subcommand, ValueEnum};
use parquet::arrow::ArrowWriter;

use crate::analysis::commands as analysis;
use crate::engine::BackendChoice;
use crate::indices::FleetMethod;
use crate::io::{erd, inventory, printable, run_id_of, text, RawRun, Stations, UnitFlags};
use crate::job::{run_job, BackendName, RunOptions};
use crate::model::{response, Vehicle};
use crate::profile::LengthUnit;

#[derive(Parser, Debug)]
#[command(name = "trri", version, about = "Truck Response to Roughness Index, IRI and ride/load indices for road profiles")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Backend {
    /// A hardware GPU when there is one and the job is big enough, else the CPU.
    Auto,
    /// The CPU backend (SIMD across lanes, all cores).
    Cpu,
    /// A wgpu adapter (llvmpipe included); an error when there is none.
    Gpu,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Method {
    /// Exact simulation in the time domain.
    Time,
    /// Per interval one slope spectrum; every variant's RMS responses as a weighted sum over frequency nodes (fast, RMS metrics only).
    Spectral,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Import ERD, TxDOT .PRO or two-column text profiles into a Parquet inventory (wide layout).
    ///
    /// Example: trri import datasets/real/basic.erd -o erd.parquet
    Import {
        /// ERD or .PRO files (units from their header) or text/CSV files of station and elevation (units from a header such as `station_m,elev_mm`, else the flags); the run id is the file stem.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// The inventory to write (Parquet).
        #[arg(short, long)]
        output: PathBuf,
        /// Elevation unit, where the file does not name it (m, mm, in, ft, mil).
        #[arg(long)]
        elev_unit: Option<LengthUnit>,
        /// Station unit, where the file does not name it (m, ft).
        #[arg(long)]
        station_unit: Option<LengthUnit>,
        /// Replace an existing inventory.
        #[arg(long)]
        overwrite: bool,
    },
    /// Compute every index per interval for a fleet; writes OUTDIR/intervals.parquet and OUTDIR/responses.parquet.
    ///
    /// Example: trri run datasets/demo-network.parquet -o out/ --interval 100 --fleet fleet.toml
    Run(RunArgs),
    /// Join the result sets of `trri run --shard K/N` (every K of one N) into the one set a single machine writes.
    ///
    /// Example: trri merge out-1/ out-2/ out-3/ -o out/
    Merge {
        /// The shards' output directories.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// The output directory of the merged set.
        #[arg(short, long)]
        output: PathBuf,
        /// Replace an existing result set.
        #[arg(long)]
        overwrite: bool,
    },
    /// Write a deterministic synthetic network (ISO 8608 classes A–E, two wheel paths).
    ///
    /// Example: trri synth -o network.parquet --lane-km 200 --dx 0.1 --seed 7
    Synth {
        /// The inventory to write (Parquet, wide layout, elevations in m).
        #[arg(short, long)]
        output: PathBuf,
        /// Network size [lane-km] (runs of a few km).
        #[arg(long)]
        lane_km: f64,
        /// Sample interval [m].
        #[arg(long, default_value_t = 0.025)]
        dx: f64,
        /// Random seed (the same seed gives the same network).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Routes the runs are spread over (a passthrough column).
        #[arg(long, default_value_t = 4)]
        routes: usize,
        /// Dropout gaps per km of wheel path (0.05–3 m of missing samples each).
        #[arg(long, default_value_t = 0.0)]
        dropouts: f64,
        /// Replace an existing file.
        #[arg(long)]
        overwrite: bool,
    },
    /// Describe a profile file, an inventory or a result file, or say exactly what is wrong with it (exit 2).
    ///
    /// Example: trri info out/intervals.parquet
    Info {
        /// A result file (OUTDIR/intervals.parquet, responses.parquet), an inventory (Parquet) or an ERD/text profile.
        file: PathBuf,
        /// Elevation unit, where the file does not name it (m, mm, in, ft, mil).
        #[arg(long)]
        elev_unit: Option<LengthUnit>,
        /// Station unit of a text profile, where the file does not name it (m, ft).
        #[arg(long)]
        station_unit: Option<LengthUnit>,
    },
    /// Rank intervals and groups by an index, worst first, with condition-band lengths.
    ///
    /// Example: trri rank out/ --by mri_m_per_km --group-by route --top 10
    Rank(analysis::RankArgs),
    /// Compare two seasons: intervals matched by station overlap, biggest deteriorations first.
    ///
    /// Example: trri compare out-2025/ out-2026/ --by mri_m_per_km --group-by route
    Compare(analysis::CompareArgs),
    /// Where the truck's index (TRRI) and the car's (IRI) rank intervals most differently, and how well they correlate.
    ///
    /// Example: trri truck-vs-car out/ --group-by route
    TruckVsCar(analysis::TruckCarArgs),
    /// Per vehicle, speed and wheel path: the network distribution of RMS acceleration, DLC and road stress factor.
    ///
    /// Example: trri fleet out/ --by road_stress_factor --top 5
    Fleet(analysis::FleetArgs),
    /// One self-contained HTML page: network summary, band lengths per group, worst intervals, truck vs car, fleet, plots.
    ///
    /// Example: trri report out/ -o report.html --compare out-2025/
    Report(analysis::ReportArgs),
    /// Draw a chart of the results as SVG or PNG.
    ///
    /// Example: trri plot out/ --chart strip --by mri_m_per_km -o strip.svg
    Plot(analysis::PlotArgs),
    /// Write a vehicle's analytic transfer functions over 0.1–50 Hz.
    ///
    /// Example: trri transfer --vehicle trri_truck --speed 80 -o trri_truck.csv
    Transfer {
        /// A preset (golden_car, hsri_car, bpr_car, quarter_truck, trri_truck, todd_truck), or a vehicle name from --fleet.
        #[arg(long)]
        vehicle: String,
        /// Fleet file (TOML, or a CSV/Parquet variants table) holding the vehicle, for a custom one.
        #[arg(long)]
        fleet: Option<PathBuf>,
        /// Speed [km/h]: adds the wavelength of each frequency (the gains per unit elevation do not depend on it).
        #[arg(long)]
        speed: Option<f64>,
        /// Output file: .csv (units in the header) or .parquet (units in field metadata).
        #[arg(short, long)]
        output: PathBuf,
        /// Replace an existing file.
        #[arg(long)]
        overwrite: bool,
        /// Also draw the gains against frequency (log-log, like the report's figures 13–16) to FILE (.svg or .png).
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Time the backends on a generated fleet workload (no input files needed), in lane-steps per second.
    ///
    /// Example: trri bench --lane-km 200   (cpu, and the GPU when there is one)
    Bench {
        /// Which backends: auto (cpu, and gpu too when a wgpu adapter exists), cpu, gpu or both (gpu and both need an adapter).
        #[arg(long, value_enum, default_value = "auto")]
        backend: BenchBackend,
        /// GPU adapter: a case-insensitive part of its name (see --list); also TRRI_ADAPTER.
        #[arg(long)]
        adapter: Option<String>,
        /// Size of the synthetic class-C network [lane-km] (runs of 5 km).
        #[arg(long, default_value_t = 100.0)]
        lane_km: f64,
        /// Sample interval of the network [m].
        #[arg(long, default_value_t = 0.1)]
        dx: f64,
        /// Vehicle variants (a sweep of k1, k2 and c around the TRRI truck).
        #[arg(long, default_value_t = 64)]
        vehicles: usize,
        /// Speeds per vehicle [km/h], comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "40,70,100")]
        speeds: Vec<f64>,
        /// Timed repetitions per backend.
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// List the wgpu adapters and exit.
        #[arg(long)]
        list: bool,
    },
}

/// `trri run`'s flags; defaults come from [`RunOptions::new`].
#[derive(clap::Args, Debug)]
struct RunArgs {
    /// Inventories (Parquet, wide or long layout; see README).
    #[arg(required = true)]
    inventories: Vec<PathBuf>,
    /// The output directory (created; results are published there when the job succeeds).
    #[arg(short, long)]
    output: PathBuf,
    /// Reporting interval [m] from each run's start (default 0.1 mi).
    #[arg(long, conflicts_with = "segments")]
    interval: Option<f64>,
    /// Segment table (Parquet or CSV: run_id, from_m, to_m [m], segment_id; other columns pass through to the results).
    #[arg(long)]
    segments: Option<PathBuf>,
    /// Fleet file: TOML (presets golden_car, hsri_car, bpr_car, quarter_truck, trri_truck, todd_truck, or k1 k2 c mu, with sweeps), or a CSV/Parquet variants table (name, preset or k1 k2 c mu, ms_kg, speed_kmh: one fleet entry per row); default: golden_car and trri_truck at 80 km/h.
    #[arg(long)]
    fleet: Option<PathBuf>,
    /// Where the vehicle simulations run.
    #[arg(long, value_enum, default_value = "auto")]
    backend: Backend,
    /// GPU adapter to use with --backend gpu: a case-insensitive part of its name (see `trri bench --list`); also TRRI_ADAPTER.
    #[arg(long)]
    adapter: Option<String>,
    /// Fleet method.
    #[arg(long, value_enum, default_value = "time")]
    method: Method,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Replace existing result files.
    #[arg(long)]
    overwrite: bool,
    /// Elevation unit (m, mm, in, ft, mil) for inventories whose fields carry no 'unit' metadata.
    #[arg(long)]
    elev_unit: Option<LengthUnit>,
    /// Resample every run to this sample interval [m] (default: as measured; median spacing for irregular stations).
    #[arg(long)]
    dx: Option<f64>,
    /// Tyre-enveloping base [m]; 0 turns it off.
    #[arg(long, default_value_t = run_defaults().enveloping_base_m)]
    enveloping_base_m: f64,
    /// Longest dropout bridged by linear interpolation [m].
    #[arg(long, default_value_t = run_defaults().max_gap_m)]
    max_gap_m: f64,
    /// Lead-in for the initial state [s of travel].
    #[arg(long, default_value_t = run_defaults().lead_in_s)]
    lead_in_s: f64,
    /// Memory for profiles in flight [GB] (groups of runs of at most a third of it).
    #[arg(long, default_value_t = run_defaults().memory_gb)]
    memory_gb: f64,
    /// Shortest chunk of the chunked integration [samples] (results do not depend on it beyond 1e-6).
    #[arg(long, default_value_t = run_defaults().chunk)]
    chunk: usize,
    /// Most samples one run may have on its computation grid (a plausibility limit; raise it for a real, longer run).
    #[arg(long, default_value_t = run_defaults().max_run_samples)]
    max_run_samples: u64,
    /// Most reporting intervals (or segments) one run may have.
    #[arg(long, default_value_t = run_defaults().max_run_intervals)]
    max_run_intervals: u64,
    /// Most response rows one run may have (intervals × wheel paths × fleet entries).
    #[arg(long, default_value_t = run_defaults().max_run_rows)]
    max_run_rows: u64,
    /// Compute only shard K of N (e.g. 2/3): the runs whose run_id (or --partition-by value) hashes to K; join the shards with `trri merge`.
    #[arg(long)]
    shard: Option<String>,
    /// Shard by this passthrough column instead of run_id (all runs of one district on one shard).
    #[arg(long, requires = "shard")]
    partition_by: Option<String>,
}

/// The defaults of `trri run`'s options.
fn run_defaults() -> RunOptions {
    RunOptions::new(Vec::new(), PathBuf::new())
}

impl RunArgs {
    fn into_options(self) -> RunOptions {
        RunOptions {
            inventories: self.inventories,
            output: self.output,
            interval_m: self.interval,
            segments: self.segments,
            fleet: self.fleet,
            backend: match self.backend {
                Backend::Auto => BackendName::Auto,
                Backend::Cpu => BackendName::Cpu,
                Backend::Gpu => BackendName::Gpu,
            },
            adapter: self.adapter,
            method: match self.method {
                Method::Time => FleetMethod::Time,
                Method::Spectral => FleetMethod::Spectral,
            },
            threads: self.threads,
            overwrite: self.overwrite,
            elev_unit: self.elev_unit,
            dx_m: self.dx,
            enveloping_base_m: self.enveloping_base_m,
            max_gap_m: self.max_gap_m,
            lead_in_s: self.lead_in_s,
            memory_gb: self.memory_gb,
            chunk: self.chunk,
            max_run_samples: self.max_run_samples,
            max_run_intervals: self.max_run_intervals,
            max_run_rows: self.max_run_rows,
            shard: self.shard,
            partition_by: self.partition_by,
            progress: crate::job::progress_wanted(),
            announce_backend: true,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum BenchBackend {
    Auto,
    Cpu,
    Gpu,
    Both,
}

/// Writes to stdout, returning the error instead of panicking: a closed pipe
/// (`trri info FILE | head -1`) then ends the command quietly (see `main`).
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($t)*).map_err(anyhow::Error::from)?;
    }};
}
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*).map_err(anyhow::Error::from)?;
    }};
}

/// Whether `e` is a write to a closed pipe (the reader went away: not an error).
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}

/// Parses the arguments and runs the command; the exit code follows SPEC §10.
pub fn run() -> anyhow::Result<ExitCode> {
    // Decoder panics on corrupt input become errors naming the file, quietly.
    crate::io::guard::install_panic_hook();
    crate::interrupt::install_handlers();
    let cli = Cli::parse();
    // `run` and `merge` poll the stop flag and clean up on their way out; every other command stops at the first signal.
    if !matches!(cli.command, Command::Run(_) | Command::Merge { .. }) {
        crate::interrupt::stop_at_once();
    }
    match cli.command {
        Command::Import { files, output, elev_unit, station_unit, overwrite } => {
            import(&files, &output, UnitFlags { elev: elev_unit, station: station_unit }, overwrite)
        }
        Command::Run(args) => {
            let opts = args.into_options();
            let (cfg, warnings) = opts.to_config()?;
            for w in warnings {
                crate::diagln!("warning: {w}");
            }
            let s = run_job(&cfg)?;
            for (run, why) in &s.failed {
                crate::diagln!("run '{}' failed: {}", printable(run), printable(why));
            }
            for w in s.warnings(cfg.dx) {
                crate::diagln!("warning: {w}");
            }
            crate::diagln!("{}", s.line(cfg.settings.method));
            Ok(if s.failed.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Command::Synth { output, lane_km, dx, seed, routes, dropouts, overwrite } => {
            if output.exists() && !overwrite {
                bail!("{}: exists; pass --overwrite to replace it (nothing was written)", output.display());
            }
            let cfg = crate::synth::SynthConfig { lane_km, dx_m: dx, seed, routes, dropouts_per_km: dropouts };
            let s = crate::synth::write_network(&output, &cfg).map_err(anyhow::Error::msg)?;
            crate::diagln!(
                "trri synth: {} runs, {:.1} lane-km, {} samples per wheel path at {dx} m → {}",
                s.runs,
                lane_km,
                s.samples_per_path,
                output.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Info { file, elev_unit, station_unit } => info(&file, UnitFlags { elev: elev_unit, station: station_unit }),
        Command::Merge { shards, output, overwrite } => {
            let m = crate::io::merge::merge(&shards, &output, overwrite)?;
            crate::diagln!(
                "trri merge: {} shards, {} runs, {} interval rows, {} response rows → {}",
                m.shards,
                m.runs,
                m.interval_rows,
                m.response_rows,
                output.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Rank(a) => analysis::run_rank(&a),
        Command::Compare(a) => analysis::run_compare(&a),
        Command::TruckVsCar(a) => analysis::run_truck_car(&a),
        Command::Fleet(a) => analysis::run_fleet(&a),
        Command::Report(a) => analysis::run_report(&a),
        Command::Plot(a) => analysis::run_plot(&a),
        Command::Transfer { vehicle, fleet, speed, output, overwrite, plot } => {
            transfer(&vehicle, fleet.as_deref(), speed, &output, overwrite, plot.as_deref())
        }
        Command::Bench { backend, adapter, lane_km, dx, vehicles, speeds, repeat, list } => {
            if list {
                let all = crate::engine::gpu::adapters();
                if all.is_empty() {
                    outln!("no wgpu adapter (Vulkan) found");
                }
                for a in all {
                    outln!("{a}{}", if a.is_hardware() { "" } else { "  [CPU adapter: not used by --backend auto]" });
                }
                return Ok(ExitCode::SUCCESS);
            }
            if !(lane_km > 0.0 && lane_km <= 1e5) || !(dx >= 0.001 && dx <= 1.0) || vehicles == 0 || speeds.is_empty() {
                bail!("trri bench: --lane-km must be in (0, 100000], --dx in [0.001, 1] m, --vehicles and --speeds at least one");
            }
            if let Some(bad) = speeds.iter().find(|s| !(**s > 0.0 && s.is_finite())) {
                bail!("trri bench: speed {bad} km/h: speeds must be > 0");
            }
            let mut backends = Vec::new();
            let gpu_too = match backend {
                BenchBackend::Auto => !crate::engine::gpu::adapters().is_empty() || adapter.is_some(),
                BenchBackend::Gpu | BenchBackend::Both => true,
                BenchBackend::Cpu => false,
            };
            if !matches!(backend, BenchBackend::Gpu) {
                backends.push(crate::engine::Backend::cpu());
            }
            if gpu_too {
                let (gpu, _) = crate::engine::select(&BackendChoice::Gpu { adapter }, 0)?;
                backends.push(gpu);
            }
            let cfg = crate::bench::BenchConfig { lane_km, dx_m: dx, vehicles, speeds_kmh: speeds, repeat, backends };
            crate::bench::run(&cfg, &mut |line| {
                outln!("{line}");
                Ok(())
            })?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Writes one batch to `output` via a temporary file (no partial file on failure).
fn write_parquet(output: &Path, schema: arrow_schema::SchemaRef, batch: &RecordBatch) -> anyhow::Result<()> {
    let tmp = crate::io::TempFile::new(output);
    let file = std::fs::File::create(tmp.raw_path()).with_context(|| format!("{}: cannot create", tmp.path().display()))?;
    let mut w = ArrowWriter::try_new(file, schema, None)?;
    w.write(batch).with_context(|| format!("{}: cannot write", output.display()))?;
    crate::io::finish_parquet(w, tmp).map_err(anyhow::Error::msg)
}

/// A table of floats as CSV, each column's unit in its header (`freq_hz [Hz]`), written to a temporary name first.
fn write_csv(output: &Path, batch: &RecordBatch) -> anyhow::Result<()> {
    use std::io::Write as _;
    let tmp = crate::io::TempFile::new(output);
    let mut w =
        std::io::BufWriter::new(std::fs::File::create(tmp.path()).with_context(|| format!("{}: cannot create", tmp.path().display()))?);
    let schema = batch.schema();
    let header: Vec<String> = schema
        .fields()
        .iter()
        .map(|f| match f.metadata().get("unit") {
            Some(u) => format!("{} [{u}]", f.name()),
            None => f.name().clone(),
        })
        .collect();
    let cannot_write = || format!("{}: cannot write", output.display());
    writeln!(w, "{}", header.join(",")).with_context(cannot_write)?;
    let cols: Vec<&Float64Array> =
        batch.columns().iter().map(|c| c.as_any().downcast_ref::<Float64Array>().expect("transfer columns are f64")).collect();
    for r in 0..batch.num_rows() {
        let row: Vec<String> = cols.iter().map(|c| format!("{}", c.value(r))).collect();
        writeln!(w, "{}", row.join(",")).with_context(cannot_write)?;
    }
    w.into_inner().map_err(|e| e.into_error()).and_then(|f| f.sync_all()).with_context(cannot_write)?;
    tmp.commit().with_context(|| format!("{}: cannot move into place", output.display()))
}

/// The first bytes of a file (format sniffing without reading it all).
fn file_head(path: &Path) -> anyhow::Result<Vec<u8>> {
    use std::io::Read;
    let mut head = Vec::with_capacity(8);
    std::fs::File::open(path).and_then(|f| f.take(8).read_to_end(&mut head)).with_context(|| format!("{}: cannot read", path.display()))?;
    Ok(head)
}

fn read_profile_file(path: &Path, units: UnitFlags) -> anyhow::Result<RawRun> {
    let head = file_head(path)?;
    if head.starts_with(b"ERDFILEV") || path.extension().is_some_and(|e| e.eq_ignore_ascii_case("erd")) {
        Ok(erd::read_erd(path, units)?)
    } else if crate::io::pro::looks_like_pro(&head) || path.extension().is_some_and(|e| e.eq_ignore_ascii_case("pro")) {
        // A .PRO file states its units in line 3; a flag that differs is refused.
        let run = crate::io::pro::read_pro(path)?;
        if let Some(u) = units.station.or(units.elev) {
            bail!("{}: a .PRO file states its own units (line 3); drop --elev-unit/--station-unit ({u})", path.display());
        }
        Ok(run)
    } else {
        Ok(text::read_text(path, units)?)
    }
}

/// `X_left.txt` and `X_right.txt` (also `-left`/`.left`, any case) are the two
/// wheel paths of one run `X`: merged when both are one-path profiles on the
/// same stations, an error when their stations differ.
fn pair_wheel_paths(runs: Vec<(String, String, RawRun)>) -> anyhow::Result<Vec<(String, String, RawRun)>> {
    let side_of = |id: &str| -> Option<(String, bool)> {
        let lower = id.to_ascii_lowercase();
        for (suffix, left) in [("left", true), ("right", false)] {
            for sep in ['_', '-', '.'] {
                let tail = format!("{sep}{suffix}");
                if lower.ends_with(&tail) {
                    return Some((id[..id.len() - tail.len()].to_string(), left));
                }
            }
        }
        None
    };
    let mut out: Vec<(String, String, RawRun)> = Vec::new();
    for (id, file, run) in runs {
        let single = run.left.is_some() != run.right.is_some();
        match side_of(&id).filter(|_| single) {
            Some((base, is_left)) => {
                let y = run.left.clone().or(run.right.clone());
                if let Some(k) = out.iter().position(|(i, _, r)| *i == base && r.left.is_some() != r.right.is_some()) {
                    let (_, other_file, other) = &mut out[k];
                    if other.stations != run.stations {
                        bail!("{file} and {other_file}: the left and right paths of run '{base}' have different stations; they must share them");
                    }
                    let taken = if is_left { other.left.is_some() } else { other.right.is_some() };
                    if taken {
                        bail!("{file}: run '{base}' has its {} path twice", if is_left { "left" } else { "right" });
                    }
                    if is_left {
                        other.left = y;
                    } else {
                        other.right = y;
                    }
                    *other_file = format!("{other_file} + {file}");
                } else {
                    let (left, right) = if is_left { (y, None) } else { (None, y) };
                    out.push((base, file, RawRun { run_id: id.clone(), left, right, ..run }));
                }
            }
            None => out.push((id, file, run)),
        }
    }
    // A side without its partner stays the run it was.
    for (id, _, run) in &mut out {
        if run.left.is_some() != run.right.is_some() {
            *id = run.run_id.clone();
        } else {
            run.run_id = id.clone();
        }
    }
    Ok(out)
}

fn import(files: &[PathBuf], output: &Path, units: UnitFlags, overwrite: bool) -> anyhow::Result<ExitCode> {
    if output.exists() && !overwrite {
        bail!("{}: exists already; pass --overwrite to replace it", output.display());
    }
    let mut runs: Vec<(String, String, RawRun)> = Vec::new();
    for f in files {
        let run = read_profile_file(f, units)?;
        run.to_profile(None).map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
        runs.push((run_id_of(f), f.display().to_string(), run));
    }
    let runs = pair_wheel_paths(runs)?;
    let mut ids: Vec<&String> = runs.iter().map(|r| &r.0).collect();
    ids.sort();
    if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
        bail!("two input files have the stem '{}': run ids must be unique; rename one", w[0]);
    }
    let unit = std::collections::HashMap::from([("unit".to_string(), "m".to_string())]);
    let item = Arc::new(Field::new("item", DataType::Float64, true));
    let schema = Arc::new(Schema::new(vec![
        Field::new("run_id", DataType::Utf8, false),
        Field::new("source_file", DataType::Utf8, false),
        Field::new("source_header", DataType::Utf8, true),
        Field::new("start_station_m", DataType::Float64, false),
        Field::new("dx_m", DataType::Float64, true),
        Field::new("station_m", DataType::List(item.clone()), true),
        Field::new("left_elev", DataType::List(item.clone()), true).with_metadata(unit.clone()),
        Field::new("right_elev", DataType::List(item.clone()), true).with_metadata(unit),
    ]));
    let list = |f: &dyn Fn(&RawRun) -> Option<&Vec<f64>>| -> ArrayRef {
        let mut b = ListBuilder::new(Float64Builder::new()).with_field(item.clone());
        for (_, _, r) in &runs {
            match f(r) {
                Some(v) => {
                    b.values().extend(v.iter().map(|x| (!x.is_nan()).then_some(*x)));
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        Arc::new(b.finish())
    };
    let header = |r: &RawRun| {
        (!r.metadata.is_empty())
            .then(|| serde_json::Value::Object(r.metadata.iter().map(|(k, v)| (k.clone(), v.clone().into())).collect()).to_string())
    };
    let cols: Vec<ArrayRef> = vec![
        Arc::new(StringArray::from(runs.iter().map(|r| r.0.as_str()).collect::<Vec<_>>())),
        Arc::new(StringArray::from(runs.iter().map(|r| r.1.as_str()).collect::<Vec<_>>())),
        Arc::new(StringArray::from(runs.iter().map(|r| header(&r.2)).collect::<Vec<_>>())),
        Arc::new(Float64Array::from(
            runs.iter()
                .map(|r| match &r.2.stations {
                    Stations::Uniform { start_m, .. } => *start_m,
                    Stations::Irregular(x) => x[0],
                })
                .collect::<Vec<_>>(),
        )),
        Arc::new(Float64Array::from(
            runs.iter()
                .map(|r| match &r.2.stations {
                    Stations::Uniform { dx_m, .. } => Some(*dx_m),
                    _ => None,
                })
                .collect::<Vec<_>>(),
        )),
        list(&|r| match &r.stations {
            Stations::Irregular(x) => Some(x),
            _ => None,
        }),
        list(&|r| r.left.as_ref()),
        list(&|r| r.right.as_ref()),
    ];
    let batch = RecordBatch::try_new(schema.clone(), cols)?;
    write_parquet(output, schema, &batch)?;
    crate::diagln!("trri import: {} runs → {}", runs.len(), output.display());
    Ok(ExitCode::SUCCESS)
}

fn info(path: &Path, units: UnitFlags) -> anyhow::Result<ExitCode> {
    // A result directory: its current set, checked against its manifest, then each file.
    if path.is_dir() {
        let v = crate::io::publish::verify(path)?.expect("a directory's set has a manifest");
        outln!("{}: result set {}, every file matches its manifest (rows, bytes, CRC32, configuration)", path.display(), v.manifest.set_id,);
        for f in v.manifest.files.iter().filter(|f| f.name.ends_with(".parquet")) {
            let p = v.file(&f.name);
            let config = crate::io::describe::result_config(&p)?
                .ok_or_else(|| anyhow::anyhow!("{}: has no trri.config, though its manifest lists it: the set is damaged", p.display()))?;
            // Shown under the name the user reads it by, not the set's internal path.
            let text = crate::io::describe::describe_results(&p, &config)?;
            out!("{}", text.replace(&p.display().to_string(), &path.join(&f.name).display().to_string()));
        }
        return Ok(ExitCode::SUCCESS);
    }
    let head = file_head(path)?;
    if !head.starts_with(b"PAR1") {
        let run = read_profile_file(path, units)?;
        let p = run.to_profile(None).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        outln!(
            "{}: profile file, run '{}', {} samples at {} m ({:.1} m), paths: {}{}",
            path.display(),
            printable(&run.run_id),
            p.len(),
            p.dx,
            p.end_station_m() - p.start_station_m,
            if p.left.is_some() { "left " } else { "" },
            if p.right.is_some() { "right" } else { "" }
        );
        for (k, v) in &run.metadata {
            outln!("  {}: {}", printable(k), printable(v));
        }
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(config) = crate::io::describe::result_config(path)? {
        match crate::io::publish::verify(path)? {
            Some(v) => outln!("verified against the manifest of result set {}", v.manifest.set_id),
            None => crate::diagln!(
                "note: {}: no manifest.json beside it, so it is not verified (a copied file, or one an older trri wrote)",
                path.display()
            ),
        }
        out!("{}", crate::io::describe::describe_results(path, &config)?);
        return Ok(ExitCode::SUCCESS);
    }
    out!("{}", inventory::describe(path)?);
    match inventory::InventoryReader::open(path, units.elev) {
        Ok(reader) => {
            let layout = reader.layout;
            let (mut runs, mut bad, mut samples) = (0usize, 0usize, 0u64);
            let (mut dx_min, mut dx_max, mut km) = (f64::INFINITY, 0.0f64, 0.0);
            for item in reader {
                let item = item?;
                runs += 1;
                match item.run.as_ref().map_err(|e| e.clone()).and_then(|r| r.to_profile(None)) {
                    Ok(p) => {
                        samples += p.len() as u64;
                        dx_min = dx_min.min(p.dx);
                        dx_max = dx_max.max(p.dx);
                        km += (p.end_station_m() - p.start_station_m) / 1000.0;
                    }
                    Err(why) => {
                        bad += 1;
                        outln!("  run '{}': cannot be computed: {}", printable(&item.run_id), printable(&why));
                    }
                }
            }
            outln!("inventory ({layout:?} layout): {runs} runs ({bad} unusable), {km:.1} km, {samples} samples per path, dx {dx_min}–{dx_max} m");
        }
        // Neither results nor a usable inventory: say why, and fail.
        Err(e) => return Err(anyhow::anyhow!(e).context("not a result file of trri run, nor an inventory")),
    }
    Ok(ExitCode::SUCCESS)
}

fn transfer(
    name: &str,
    fleet: Option<&Path>,
    speed: Option<f64>,
    output: &Path,
    overwrite: bool,
    plot: Option<&Path>,
) -> anyhow::Result<ExitCode> {
    let csv = match output.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("csv") => true,
        Some("parquet") => false,
        _ => bail!("-o {}: the format follows the extension: .csv or .parquet", output.display()),
    };
    if let Some(p) = plot {
        if !matches!(p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref(), Some("svg" | "png")) {
            bail!("--plot {}: the plot format follows the extension: .svg or .png", p.display());
        }
    }
    if output.exists() && !overwrite {
        bail!("{}: exists already; pass --overwrite to replace it", output.display());
    }
    let v = match fleet {
        Some(f) => {
            let entries = crate::fleet::read(f)?;
            let names: Vec<&str> = entries.iter().map(|e| e.vehicle.name.as_str()).collect();
            match entries.iter().find(|e| e.vehicle.name == name) {
                Some(e) => e.vehicle.clone(),
                None => bail!("{}: no vehicle named '{name}' (it has: {})", f.display(), names.join(", ")),
            }
        }
        None => Vehicle::preset(name)?,
    };
    if let Some(s) = speed {
        crate::model::vehicle::validate_speed_kmh(name, s)?;
    }
    let freqs: Vec<f64> = (1..=500).map(|k| k as f64 * 0.1).collect();
    let r: Vec<_> = freqs.iter().map(|&f| response::at(&v, f)).collect();
    let unit = |name: &str, u: &str| {
        Field::new(name, DataType::Float64, false).with_metadata(std::collections::HashMap::from([("unit".to_string(), u.to_string())]))
    };
    let mut fields = vec![
        unit("freq_hz", "Hz"),
        unit("accel_gain", "(m/s2)/m"),
        unit("stroke_rate_gain", "(m/s)/m"),
        unit("tyre_load_gain", "(m/s2)/m"),
    ];
    let mut cols: Vec<ArrayRef> = vec![
        Arc::new(Float64Array::from(freqs.clone())),
        Arc::new(Float64Array::from(r.iter().map(|x| x.accel.abs()).collect::<Vec<_>>())),
        Arc::new(Float64Array::from(r.iter().map(|x| x.stroke_rate.abs()).collect::<Vec<_>>())),
        Arc::new(Float64Array::from(r.iter().map(|x| x.tyre_load.abs()).collect::<Vec<_>>())),
    ];
    if let Some(kmh) = speed {
        fields.push(unit("wavelength_m", "m"));
        cols.push(Arc::new(Float64Array::from(freqs.iter().map(|f| kmh / 3.6 / f).collect::<Vec<_>>())));
    }
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), cols)?;
    if csv {
        write_csv(output, &batch)?;
    } else {
        write_parquet(output, schema, &batch)?;
    }
    crate::diagln!("trri transfer: {name}, 0.1–50 Hz → {}", output.display());
    if let Some(p) = plot {
        crate::analysis::plot::write(&crate::analysis::charts::transfer(&v, &freqs), p)?;
        crate::diagln!("trri transfer: plot → {}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}
