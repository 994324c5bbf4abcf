//! The analysis commands (rank, compare, truck-vs-car, fleet, report, plot):
//! their arguments (clap), what each prints, and the files it writes.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, ValueEnum};

use crate::analysis::bands;
use crate::analysis::compare::{compare, CompareOptions, MatchBy, MinChange, DEFAULT_MIN_MATCHED_SHARE, DEFAULT_MIN_OVERLAP};
use crate::analysis::fleet_view::{fleet_view, FleetOptions};
use crate::analysis::plot;
use crate::analysis::rank::{rank, RankOptions};
use crate::analysis::report::{report, ReportOptions};
use crate::analysis::table::Table;
use crate::analysis::truck_car::{truck_vs_car, TruckCarOptions, TruckSide};
use crate::analysis::units::DisplayUnits;
use crate::analysis::{charts, ResultSet};

/// Rows shown by default.
pub const DEFAULT_TOP: usize = 20;

/// Options every analysis command shares.
#[derive(Args, Debug, Clone)]
pub struct Display {
    /// Units of what is printed and plotted (the Parquet results stay SI).
    #[arg(long, value_enum, default_value = "si")]
    pub units: DisplayUnits,
    /// Rows to show in each list.
    #[arg(long, default_value_t = DEFAULT_TOP)]
    pub top: usize,
    /// Write the main table to FILE as well: .csv (units in the header) or .parquet (units in field metadata).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Replace files that exist already (-o, its companions, --plot); without it nothing is replaced.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Args, Debug, Clone)]
pub struct RankArgs {
    /// A result directory of `trri run`.
    pub outdir: PathBuf,
    /// The index to rank by, worst (highest) first: a column of intervals.parquet such as mri_m_per_km or trri_m_s2.
    #[arg(long)]
    pub by: String,
    /// Also rank groups by this column (a passthrough id such as route): length-weighted mean, percentiles, band lengths.
    #[arg(long)]
    pub group_by: Option<String>,
    /// Condition bands table (TOML; default: FHWA IRI bands and ISO 8608 classes, see src/analysis/bands.toml).
    #[arg(long)]
    pub bands: Option<PathBuf>,
    /// Draw the network's histogram of the index with its bands to FILE (.svg or .png).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub display: Display,
}

#[derive(Args, Debug, Clone)]
pub struct CompareArgs {
    /// The earlier season's result directory.
    pub a: PathBuf,
    /// The later season's result directory.
    pub b: PathBuf,
    /// The index to compare.
    #[arg(long, default_value = "mri_m_per_km")]
    pub by: String,
    /// Also compare groups by this column (length-weighted means).
    #[arg(long)]
    pub group_by: Option<String>,
    /// Share of an interval that the other season's intervals must cover for the two to be compared.
    #[arg(long, default_value_t = DEFAULT_MIN_OVERLAP)]
    pub min_overlap: f64,
    /// How intervals are paired: `location` (route, direction, lane and milepost overlap), `run-id`
    /// (run id and station overlap), or `auto` (location where both seasons carry it).
    #[arg(long, value_enum, default_value = "auto")]
    pub match_by: MatchBy,
    /// The change that counts as deteriorated (or improved): 10% (of season A's value), 0.2 (in the
    /// index's stored unit) or 15in/mi. Default: the larger of 10 in/mi and 10 % for IRI, MRI and
    /// HRI (above repeat-survey noise; docs/analysis.md), 10 % for other indices.
    #[arg(long)]
    pub min_change: Option<String>,
    /// Warn when less than this share of either season's length matched.
    #[arg(long, default_value_t = DEFAULT_MIN_MATCHED_SHARE)]
    pub min_matched_share: f64,
    /// Condition bands for the transitions (TOML; default: the built-in FHWA and ISO 8608 table).
    #[arg(long)]
    pub bands: Option<PathBuf>,
    /// Draw both seasons along the stretch with the biggest deterioration to FILE (.svg or .png).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub display: Display,
}

/// The outside layouts `trri export` writes.
#[derive(clap::Subcommand, Debug, Clone)]
pub enum ExportFormat {
    /// The HPMS Sections file of IRI (comma-separated, one header line), the unfit sections beside it
    /// (FILE-unfit.csv, with the reason) and the condition summary (FILE-summary.csv).
    ///
    /// IRI is whole in/mi of the mean of both wheel paths (AASHTO R 43's MRI); Begin_Point and
    /// End_Point are miles on the route's measure; % good / fair / poor by length on the rounded
    /// value (23 CFR 490.313).
    ///
    /// Example: trri export hpms out/ -o iri-2026.csv --state-code 48 --direction NB
    Hpms(HpmsArgs),
}

#[derive(Args, Debug, Clone)]
pub struct HpmsArgs {
    /// A result directory of `trri run` (its runs with route and start_mp).
    pub outdir: PathBuf,
    /// The Sections file to write (.csv).
    #[arg(short, long)]
    pub output: PathBuf,
    /// The state's FIPS code (State_Code; Texas is 48).
    #[arg(long)]
    pub state_code: u32,
    /// The data year (Year_Record); default: the year of the runs' survey_date.
    #[arg(long)]
    pub year: Option<i32>,
    /// Report only these directions (comma-separated; HPMS takes the inventory direction of a route).
    #[arg(long, value_delimiter = ',')]
    pub direction: Option<Vec<String>>,
    /// Report only this lane (where the results have several).
    #[arg(long)]
    pub lane: Option<String>,
    /// `route` (the route as carried) or `route-direction` (`<route>_<direction>`, each direction its own Route_ID).
    #[arg(long, value_enum, default_value = "route")]
    pub route_id: crate::analysis::hpms::RouteIdForm,
    /// Replace files that exist already.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn run_export_hpms(a: &HpmsArgs) -> anyhow::Result<ExitCode> {
    if a.output.extension().and_then(|e| e.to_str()) != Some("csv") {
        anyhow::bail!("{}: the HPMS file is comma-separated: name it .csv", a.output.display());
    }
    let (unfit, summary) = (sibling(&a.output, "unfit"), sibling(&a.output, "summary"));
    check_outputs(&[Some(a.output.clone()), Some(unfit.clone()), Some(summary.clone())], a.overwrite)?;
    let set = ResultSet::open(&a.outdir)?;
    let opts = crate::analysis::hpms::HpmsOptions {
        state_code: a.state_code,
        year: a.year,
        directions: a.direction.clone(),
        lane: a.lane.clone(),
        route_id: a.route_id,
    };
    let e = crate::analysis::hpms::export(&set, &opts)?;
    if e.sections.is_empty() {
        anyhow::bail!("{}: no section can be reported ({} unfit; nothing was written)", set.dir.display(), e.unfit.len());
    }
    notes(&e.notes);
    let text = |path: &Path, body: String| {
        crate::analysis::write_whole(path, |tmp| {
            std::fs::write(tmp, body)
                .map_err(|err| crate::analysis::AnalysisError::Output { path: path.to_path_buf(), msg: format!("cannot write: {err}") })
        })
    };
    text(&a.output, e.sections_csv(a.state_code))?;
    text(&unfit, e.unfit_csv())?;
    e.summary.write(&summary)?;
    show(&e.summary, DisplayUnits::Si)?;
    crate::diagln!(
        "wrote {} ({} sections, data year {}), {} ({} unfit, with the reason) and {}",
        a.output.display(),
        e.sections.len(),
        e.year,
        unfit.display(),
        e.unfit.len(),
        summary.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[derive(Args, Debug, Clone)]
pub struct TruckCarArgs {
    /// A result directory of `trri run`.
    pub outdir: PathBuf,
    /// The truck's index (a column of intervals.parquet).
    #[arg(long, default_value = "trri_m_s2", conflicts_with = "truck_vehicle")]
    pub truck: String,
    /// Use a fleet vehicle's simulated response instead (responses.parquet), e.g. trri_truck or quarter_truck.
    #[arg(long)]
    pub truck_vehicle: Option<String>,
    /// The vehicle's speed [km/h] (needed when it ran at several).
    #[arg(long, requires = "truck_vehicle")]
    pub truck_speed: Option<f64>,
    /// The vehicle's response metric.
    #[arg(long, default_value = "accel_rms_m_s2", requires = "truck_vehicle")]
    pub truck_metric: String,
    /// The vehicle's wheel path (left, right or mean).
    #[arg(long, default_value = "mean", requires = "truck_vehicle")]
    pub truck_path: String,
    /// The car's index.
    #[arg(long, default_value = "mri_m_per_km")]
    pub car: String,
    /// Correlations per group of this column too.
    #[arg(long)]
    pub group_by: Option<String>,
    /// Draw the truck's index against the car's, one point per interval, to FILE (.svg or .png).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[command(flatten)]
    pub display: Display,
}

#[derive(Args, Debug, Clone)]
pub struct FleetArgs {
    /// A result directory of `trri run`.
    pub outdir: PathBuf,
    /// The metric of responses.parquet the sensitive sections are ranked by.
    #[arg(long, default_value = "road_stress_factor")]
    pub by: String,
    #[command(flatten)]
    pub display: Display,
}

#[derive(Args, Debug, Clone)]
pub struct ReportArgs {
    /// A result directory of `trri run`.
    pub outdir: PathBuf,
    /// The page to write (.html).
    #[arg(short, long)]
    pub output: PathBuf,
    /// An earlier season's result directory: adds the season-over-season comparison.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Column for band lengths per group (default: route, when the results have it).
    #[arg(long)]
    pub group_by: Option<String>,
    /// Condition bands table (TOML).
    #[arg(long)]
    pub bands: Option<PathBuf>,
    /// Units of what is shown.
    #[arg(long, value_enum, default_value = "si")]
    pub units: DisplayUnits,
    /// Rows in each list.
    #[arg(long, default_value_t = DEFAULT_TOP)]
    pub top: usize,
    /// The page's title, e.g. "District 14 pavement roughness" (default: Road roughness report).
    #[arg(long)]
    pub title: Option<String>,
    /// Replace the page if it exists already.
    #[arg(long)]
    pub overwrite: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ChartKind {
    /// Road length per bin of --by, with its condition bands.
    Histogram,
    /// trri_m_s2 against mri_m_per_km (or --by against mri), one point per interval.
    Scatter,
    /// --by along one run (--run; default the worst), both wheel paths where the index has them.
    Strip,
    /// --by along a run in two seasons (--against A: the earlier season).
    Change,
}

#[derive(Args, Debug, Clone)]
pub struct PlotArgs {
    /// A result directory of `trri run` (the later season for --chart change).
    pub outdir: PathBuf,
    /// Which chart.
    #[arg(long, value_enum)]
    pub chart: ChartKind,
    /// The index drawn.
    #[arg(long, default_value = "mri_m_per_km")]
    pub by: String,
    /// The run of a strip or change chart (default: the one with the highest/most deteriorated value).
    #[arg(long)]
    pub run: Option<String>,
    /// The earlier season, for --chart change.
    #[arg(long)]
    pub against: Option<PathBuf>,
    /// Condition bands table (TOML), for --chart histogram.
    #[arg(long)]
    pub bands: Option<PathBuf>,
    /// The file to write: .svg or .png.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Units of the axes.
    #[arg(long, value_enum, default_value = "si")]
    pub units: DisplayUnits,
    /// Replace the file if it exists already.
    #[arg(long)]
    pub overwrite: bool,
}

/// Writes to stdout, a closed pipe ending the command quietly (see `main`).
fn print(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.write_all(b"\n")?;
    Ok(())
}

fn show(t: &Table, units: DisplayUnits) -> anyhow::Result<()> {
    print(&t.in_units(units).to_text())
}

fn notes(notes: &[String]) {
    for n in notes {
        crate::diagln!("note: {n}");
    }
}

/// Refuses, before anything is computed or written, to replace a file that
/// exists unless `--overwrite` was given (a report or table of last season
/// is not lost to a repeated command line).
fn check_outputs(paths: &[Option<PathBuf>], overwrite: bool) -> anyhow::Result<()> {
    for p in paths.iter().flatten() {
        if p.exists() && !overwrite {
            anyhow::bail!("{}: exists already; pass --overwrite to replace it (nothing was written)", p.display());
        }
    }
    Ok(())
}

/// FILE with `-suffix` before its extension (out.csv → out-groups.csv).
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("out");
    let ext = path.extension().and_then(|s| s.to_str()).unwrap_or("");
    path.with_file_name(format!("{stem}-{suffix}.{ext}"))
}

/// Writes a table as a file keyed like the result files (SI units and
/// `trri.config` of `sets`, the later season first), whatever the display units.
fn save(t: &Table, path: &Path, units: DisplayUnits, sets: &[&ResultSet]) -> anyhow::Result<()> {
    let mut t = t.clone();
    for (k, set) in sets.iter().enumerate() {
        t = t.with_metadata(if k == 0 { crate::io::results::CONFIG_KEY } else { "trri.config.earlier" }, set.config.to_json());
    }
    t.write(path)?;
    if units != DisplayUnits::Si {
        crate::diagln!(
            "note: {} keeps the result files' column names and SI units, so that it joins back to them; --units changes what is shown only",
            path.display()
        );
    }
    crate::diagln!("wrote {} ({} rows)", path.display(), t.rows());
    Ok(())
}

fn save_plot(chart: &plot::Chart, path: &Path) -> anyhow::Result<()> {
    plot::write(chart, path)?;
    crate::diagln!("wrote {}", path.display());
    Ok(())
}

pub fn run_rank(a: &RankArgs) -> anyhow::Result<ExitCode> {
    let groups = a.display.output.as_ref().filter(|_| a.group_by.is_some()).map(|p| sibling(p, "groups"));
    check_outputs(&[a.display.output.clone(), groups, a.plot.clone()], a.display.overwrite)?;
    let set = ResultSet::open(&a.outdir)?;
    // A job run with --continuous or --hotspots: its areas and hot spots too (-o: every one, in FILE-areas and FILE-hotspots).
    let areas = crate::analysis::localized_view::read_areas(&set)?;
    let area_files = |path: &Path| [sibling(path, "areas"), sibling(path, "hotspots")];
    if let (Some(path), Some(_)) = (&a.display.output, &areas) {
        check_outputs(&area_files(path).map(Some), a.display.overwrite)?;
    }
    let table = bands::load(a.bands.as_ref())?;
    let u = a.display.units;
    let opts = RankOptions { by: a.by.clone(), top: a.display.top, group_by: a.group_by.clone(), group_top: a.display.top, units: u };
    let r = rank(&set, &opts, &table)?;
    // -o holds every ranked interval and group, the terminal the first --top.
    let every = match &a.display.output {
        Some(_) => Some(rank(&set, &RankOptions { top: usize::MAX, group_top: usize::MAX, ..opts.clone() }, &table)?),
        None => None,
    };
    notes(&r.notes);
    show(&r.network, u)?;
    if let Some(g) = &r.worst_groups {
        show(g, u)?;
    }
    show(&r.worst_intervals, u)?;
    // The worst areas and hot spots of each route on the terminal.
    if let Some((rows, unit)) = &areas {
        for t in crate::analysis::localized_view::worst_areas_tables(rows, unit, 3) {
            show(&t, u)?;
        }
    }
    if let Some(path) = &a.display.output {
        let all = every.as_ref().unwrap_or(&r);
        save(&all.worst_intervals, path, u, &[&set])?;
        if let Some(g) = &all.worst_groups {
            save(g, &sibling(path, "groups"), u, &[&set])?;
        }
        if let Some((rows, unit)) = &areas {
            // Every area (MRI) and every hot spot, highest first per location.
            let (localized, hot) = crate::analysis::localized_view::area_tables(rows, unit, usize::MAX);
            let [areas_path, hot_path] = area_files(path);
            for (t, p) in [(localized, areas_path), (hot, hot_path)] {
                if let Some(t) = t {
                    save(&t, &p, u, &[&set])?;
                }
            }
        }
    }
    if let Some(path) = &a.plot {
        save_plot(&charts::histogram(&set, &a.by, table.for_column(&a.by), u)?, path)?;
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run_compare(a: &CompareArgs) -> anyhow::Result<ExitCode> {
    let groups = a.display.output.as_ref().filter(|_| a.group_by.is_some()).map(|p| sibling(p, "groups"));
    check_outputs(&[a.display.output.clone(), groups, a.plot.clone()], a.display.overwrite)?;
    let (sa, sb) = (ResultSet::open(&a.a)?, ResultSet::open(&a.b)?);
    let u = a.display.units;
    let min_change =
        a.min_change.as_deref().map(|t| MinChange::parse(t, ResultSet::unit_of(&a.by))).transpose().map_err(anyhow::Error::msg)?;
    if !(a.min_matched_share >= 0.0 && a.min_matched_share <= 1.0) {
        anyhow::bail!("--min-matched-share {}: must be in [0, 1]", a.min_matched_share);
    }
    let bands = bands::load(a.bands.as_ref())?.for_column(&a.by).cloned();
    let opts = CompareOptions {
        by: a.by.clone(),
        top: a.display.top,
        group_by: a.group_by.clone(),
        min_overlap: a.min_overlap,
        match_by: a.match_by,
        min_change,
        bands,
        min_matched_share: a.min_matched_share,
    };
    let c = compare(&sa, &sb, &opts)?;
    for w in &c.warnings {
        crate::diagln!("warning: {w}");
    }
    notes(&c.notes);
    show(&c.summary, u)?;
    for t in [&c.condition, &c.transitions, &c.groups].into_iter().flatten() {
        show(t, u)?;
    }
    show(&c.deteriorations, u)?;
    show(&c.only_one_season, u)?;
    if let Some(path) = &a.display.output {
        save(&c.changes, path, u, &[&sb, &sa])?;
        if let Some(g) = &c.groups {
            save(g, &sibling(path, "groups"), u, &[&sb, &sa])?;
        }
    }
    if let Some(path) = &a.plot {
        save_plot(&charts::change(&c, &a.by, None, u)?, path)?;
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run_truck_car(a: &TruckCarArgs) -> anyhow::Result<ExitCode> {
    if a.plot.is_some() && a.truck_vehicle.is_some() {
        anyhow::bail!("--plot draws an interval index against another: use it without --truck-vehicle");
    }
    check_outputs(&[a.display.output.clone(), a.plot.clone()], a.display.overwrite)?;
    let set = ResultSet::open(&a.outdir)?;
    let u = a.display.units;
    let truck = match &a.truck_vehicle {
        None => TruckSide::Index(a.truck.clone()),
        Some(name) => TruckSide::Vehicle {
            name: name.clone(),
            speed_kmh: a.truck_speed,
            metric: a.truck_metric.clone(),
            wheel_path: a.truck_path.clone(),
        },
    };
    let opts = TruckCarOptions { truck, car: a.car.clone(), top: a.display.top, group_by: a.group_by.clone() };
    let t = truck_vs_car(&set, &opts)?;
    show(&t.correlation, u)?;
    if let Some(g) = &t.group_correlation {
        show(g, u)?;
    }
    show(&t.disagreements, u)?;
    if let Some(path) = &a.display.output {
        save(&t.disagreements, path, u, &[&set])?;
    }
    if let Some(path) = &a.plot {
        save_plot(&charts::scatter(&set, &a.car, &a.truck, u)?, path)?;
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run_fleet(a: &FleetArgs) -> anyhow::Result<ExitCode> {
    let sections = a.display.output.as_ref().map(|p| sibling(p, "sections"));
    check_outputs(&[a.display.output.clone(), sections], a.display.overwrite)?;
    let set = ResultSet::open(&a.outdir)?;
    let u = a.display.units;
    let f = fleet_view(&set, &FleetOptions { by: a.by.clone(), top: a.display.top })?;
    let (shown, shortened) = f.summarised(&a.by, a.display.top);
    notes(&shortened.into_iter().collect::<Vec<_>>());
    show(&shown.distributions, u)?;
    show(&shown.sensitive, u)?;
    if let Some(path) = &a.display.output {
        save(&f.distributions, path, u, &[&set])?;
        save(&f.sensitive, &sibling(path, "sections"), u, &[&set])?;
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run_report(a: &ReportArgs) -> anyhow::Result<ExitCode> {
    check_outputs(&[Some(a.output.clone())], a.overwrite)?;
    let set = ResultSet::open(&a.outdir)?;
    let table = bands::load(a.bands.as_ref())?;
    let opts =
        ReportOptions { top: a.top, group_by: a.group_by.clone(), units: a.units, previous: a.compare.clone(), title: a.title.clone() };
    let html = report(&set, &opts, &table)?;
    crate::analysis::report::write(&html, &a.output)?;
    crate::diagln!("trri report: {} → {} ({} KB, self-contained)", a.outdir.display(), a.output.display(), html.len() / 1024);
    Ok(ExitCode::SUCCESS)
}

pub fn run_plot(a: &PlotArgs) -> anyhow::Result<ExitCode> {
    check_outputs(&[Some(a.output.clone())], a.overwrite)?;
    let set = ResultSet::open(&a.outdir)?;
    let u = a.units;
    let chart = match a.chart {
        ChartKind::Histogram => {
            let table = bands::load(a.bands.as_ref())?;
            charts::histogram(&set, &a.by, table.for_column(&a.by), u)?
        }
        ChartKind::Scatter => {
            let truck = if a.by == "mri_m_per_km" { "trri_m_s2" } else { a.by.as_str() };
            charts::scatter(&set, "mri_m_per_km", truck, u)?
        }
        ChartKind::Strip => {
            let run = match &a.run {
                Some(r) => r.clone(),
                None => charts::worst_run(&set, &a.by)?
                    .ok_or_else(|| anyhow::anyhow!("{}: no interval has a value of {}", set.dir.display(), a.by))?,
            };
            charts::strip(&set, &run, &a.by, u)?
        }
        ChartKind::Change => {
            let Some(prev) = &a.against else { anyhow::bail!("--chart change needs --against A (the earlier season's result directory)") };
            let earlier = ResultSet::open(prev)?;
            let opts = CompareOptions::new(&a.by, DEFAULT_TOP);
            let c = compare(&earlier, &set, &opts)?;
            charts::change(&c, &a.by, a.run.as_deref(), u)?
        }
    };
    save_plot(&chart, &a.output)?;
    Ok(ExitCode::SUCCESS)
}
