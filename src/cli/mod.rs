//! The command line (SPEC §10): one file per command group; the library
//! under it prints nothing, this layer shows its events, warnings and notes.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::profile::LengthUnit;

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

mod analysis;
mod dev;
mod files;
mod import;
mod info;
mod run;
mod transfer;

pub use run::{progress_wanted, terminal_observer};

#[derive(Parser, Debug)]
#[command(name = "trri", version, about = "Truck Response to Roughness Index, IRI and ride/load indices for road profiles")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
pub(crate) enum Command {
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
        /// Route of the runs (column `route`), where a file does not name one (a .PRO header does).
        #[arg(long)]
        route: Option<String>,
        /// Direction of travel (column `direction`, e.g. N, SB, increasing).
        #[arg(long)]
        direction: Option<String>,
        /// Lane (column `lane`), where a file does not name one.
        #[arg(long)]
        lane: Option<String>,
        /// Where the run starts on the route's measure, with its unit: 12.5mi or 20.1km (column `start_mp`); one file at a time.
        #[arg(long)]
        start_mp: Option<String>,
        /// Unit of the mileposts a file's header gives without one (ERD's ROADFRMP): mi or km.
        #[arg(long)]
        mp_unit: Option<String>,
        /// Replace an existing inventory.
        #[arg(long)]
        overwrite: bool,
    },
    /// Compute every index per interval for a fleet; writes OUTDIR/intervals.parquet and OUTDIR/responses.parquet.
    ///
    /// Example: trri run datasets/demo-network.parquet -o out/ --interval 100 --fleet fleet.toml
    Run(run::RunArgs),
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
    /// Write a deterministic synthetic network: by default a paved one on routes with mileposts.
    ///
    /// The paved network has pavement sections of known roughness (most 0.8–3 m/km), bumps, dips,
    /// faulted joints and bridge approaches at known mileposts (--truth lists them), and in a later
    /// --season the same road resurveyed: fresh noise, runs cut and named anew, a few stretches
    /// deteriorated.
    ///
    /// Example: trri synth -o season-1.parquet --lane-km 200 --dx 0.1 --seed 7 --truth truth.csv
    Synth {
        /// The inventory to write (Parquet, wide layout, elevations in m, start_mp in mi).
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
        /// Routes the network has (each surveyed in both directions).
        #[arg(long, default_value_t = 4)]
        routes: usize,
        /// Dropout gaps per km of wheel path (0.05–3 m of missing samples each).
        #[arg(long, default_value_t = 0.0)]
        dropouts: f64,
        /// `paved` (routes, mileposts, defects) or `iso-classes` (runs of one ISO 8608 class A–E each, no measure).
        #[arg(long, default_value = "paved", value_parser = ["paved", "iso-classes"])]
        roughness: String,
        /// The survey season: 2 is the same road a year later (paved networks).
        #[arg(long, default_value_t = 1)]
        season: u32,
        /// Stretches of the network that deteriorate each season after the first.
        #[arg(long, default_value_t = crate::synth::DEFAULT_DETERIORATED)]
        deteriorated: usize,
        /// Also write what was built in (pavement sections, defects, deteriorations) as CSV, by route and milepost.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// Replace existing files.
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
    /// Compare two seasons: intervals matched by route and milepost (or run id), changes beyond the noise, band transitions.
    ///
    /// Example: trri compare out-2025/ out-2026/ --by mri_m_per_km --group-by route --units us
    Compare(analysis::CompareArgs),
    /// Write the results in an outside layout: `hpms`, the federal HPMS Sections file of IRI.
    ///
    /// Example: trri export hpms out/ -o iri-2026.csv --state-code 48 --direction NB
    Export {
        #[command(subcommand)]
        format: analysis::ExportFormat,
    },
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
        backend: dev::BenchBackend,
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
        /// Instead of timing: run `trri run INVENTORY` on the CPU and on the GPU backend and compare both result files
        /// within the parity contract (1e-5 relative; 1e-4 for lightly damped vehicles); exit 1 on a difference.
        #[arg(long, value_name = "INVENTORY")]
        parity: Option<PathBuf>,
        /// The fleet file of --parity's runs (default: the default fleet).
        #[arg(long, requires = "parity")]
        fleet: Option<PathBuf>,
    },
}

/// Whether `e` is a write to a closed pipe (the reader went away: not an error).
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}

/// The stop request behind an error, if a SIGINT/SIGTERM is what ended the command.
pub fn interrupted(e: &anyhow::Error) -> Option<&crate::interrupt::Interrupted> {
    e.chain().find_map(|c| {
        c.downcast_ref::<crate::interrupt::Interrupted>()
            .or(c.downcast_ref::<crate::job::JobError>().and_then(|j| j.interrupted()))
            .or(match c.downcast_ref::<crate::engine::EngineError>() {
                Some(crate::engine::EngineError::Interrupted(i)) => Some(i),
                _ => None,
            })
            .or(match c.downcast_ref::<crate::io::results::merge::MergeError>() {
                Some(crate::io::results::merge::MergeError::Interrupted(i)) => Some(i),
                _ => None,
            })
    })
}

/// Parses the arguments and runs the command; the exit code follows SPEC §10.
pub fn run() -> anyhow::Result<ExitCode> {
    // Decoder panics on corrupt input become errors naming the file, quietly.
    crate::io::plumbing::guard::install_panic_hook();
    crate::interrupt::install_handlers();
    let cli = Cli::parse();
    // A kernel build forced for benchmarks must be one this CPU runs, for every command.
    crate::kernel::isa::requested().map_err(anyhow::Error::msg)?;
    // `run` and `merge` poll the stop flag and clean up on their way out; every other command stops at the first signal.
    if !matches!(cli.command, Command::Run(_) | Command::Merge { .. }) {
        crate::interrupt::stop_at_once();
    }
    let units = |elev, station| crate::io::UnitFlags { elev, station };
    match cli.command {
        Command::Import { files, output, elev_unit, station_unit, route, direction, lane, start_mp, mp_unit, overwrite } => {
            let location = import::LocationFlags { route, direction, lane, start_mp, mp_unit };
            import::import(&files, &output, units(elev_unit, station_unit), &location, overwrite)
        }
        Command::Run(args) => run::run(args),
        Command::Merge { shards, output, overwrite } => run::merge(&shards, &output, overwrite),
        Command::Synth { output, lane_km, dx, seed, routes, dropouts, roughness, season, deteriorated, truth, overwrite } => {
            let roughness = if roughness == "paved" { crate::synth::Roughness::Paved } else { crate::synth::Roughness::IsoClasses };
            let cfg =
                crate::synth::SynthConfig { lane_km, dx_m: dx, seed, routes, dropouts_per_km: dropouts, roughness, season, deteriorated };
            dev::synth(&output, truth.as_deref(), cfg, overwrite)
        }
        Command::Info { file, elev_unit, station_unit } => info::info(&file, units(elev_unit, station_unit)),
        Command::Rank(a) => analysis::run_rank(&a),
        Command::Compare(a) => analysis::run_compare(&a),
        Command::Export { format: analysis::ExportFormat::Hpms(a) } => analysis::run_export_hpms(&a),
        Command::TruckVsCar(a) => analysis::run_truck_car(&a),
        Command::Fleet(a) => analysis::run_fleet(&a),
        Command::Report(a) => analysis::run_report(&a),
        Command::Plot(a) => analysis::run_plot(&a),
        Command::Transfer { vehicle, fleet, speed, output, overwrite, plot } => {
            transfer::transfer(&vehicle, fleet.as_deref(), speed, &output, overwrite, plot.as_deref())
        }
        Command::Bench { parity: Some(inventory), fleet, .. } => dev::parity(&inventory, fleet.as_deref()),
        Command::Bench { backend, adapter, lane_km, dx, vehicles, speeds, repeat, list, parity: None, fleet: _ } => {
            dev::bench(dev::BenchArgs { backend, adapter, lane_km, dx, vehicles, speeds, repeat, list })
        }
    }
}
