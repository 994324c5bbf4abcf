//! Every index of one run, per interval and wheel path: the physics core's
//! entry point. Input is a uniform profile in metres (NaN = dropout).

use super::intervals::{Interval, Locator};
use super::iso8608;
use super::rmsva::{self, VaSums};
use super::trri::{resample_to_ref, Resampling, TrriWeights, DX_REF_M, NFFT};
use crate::engine::{self, Backend, EngineError, LanePlan, Sums, Variant, DEFAULT_CHUNK, NO_SLOT};
use crate::io::schema::{IntervalStatus, MissingIndex, ResponseStatus};
use crate::kernel::layout::SpectralParams;
use crate::model::{Discrete, FleetEntry, Vehicle, G};
use crate::profile::{bridge_dropouts, kernel_slopes, lead_in_slope, Dropouts, RunProfile, SubRun};
use crate::spectral::fleet::{
    gaussian_road_stress_factor, node_ratio, FrequencyGrid, NodePower, ResponseWeights, SpectralMetrics, QUANTITIES,
};
use rayon::prelude::*;

/// Profile-preparation and engine settings (recorded in `trri.config`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Settings {
    /// Tyre-enveloping base [m]; 0 = off.
    pub enveloping_base_m: f64,
    /// Longest dropout bridged linearly [m].
    pub max_gap_m: f64,
    /// Lead-in for the initial state [s of travel].
    pub lead_in_s: f64,
    /// Below this fraction of measured samples an interval's indices are null.
    pub min_valid_fraction: f64,
    /// TRRI time step per 6-in sample [s].
    pub trri_dt_s: f64,
    /// RMSVA/MAVA bases [m] (before rounding to whole samples).
    pub rmsva_bases_m: Vec<f64>,
    /// Shortest chunk of the chunked integration [samples]; longer chunks are
    /// used when a series has lanes enough without them.
    pub chunk: usize,
    /// How the fleet's responses are computed (the interval indices always by their own definitions).
    pub method: FleetMethod,
}

/// How the fleet's responses are computed (SPEC §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FleetMethod {
    /// The §3 simulation per run, vehicle and speed (exact).
    #[default]
    Time,
    /// Per interval one slope spectrum, every variant a weighted sum over frequency nodes (RMS metrics).
    Spectral,
}

impl FleetMethod {
    pub fn as_str(self) -> &'static str {
        match self {
            FleetMethod::Time => "time",
            FleetMethod::Spectral => "spectral",
        }
    }
}

/// IRI (and HRI) above this [m/km] is beyond any drivable road (the World
/// Bank scale ends near 24 m/km for eroded unpaved roads): the interval is
/// flagged [`FLAG_IMPLAUSIBLE`].
pub const IMPLAUSIBLE_IRI_M_PER_KM: f64 = 50.0;
/// TRRI above this [m/s2] (a 3 g RMS truck body acceleration) likewise.
pub const IMPLAUSIBLE_TRRI_M_S2: f64 = 30.0;
/// The interval flag of indices beyond physical plausibility.
pub const FLAG_IMPLAUSIBLE: &str = "implausible_roughness";
/// Every flag an interval can have before [`FLAG_IMPLAUSIBLE`], in the order they are written.
pub const INTERVAL_FLAGS: [&str; 3] = ["single_path", "lead_in_short", "trri_interpolated"];

/// `flags` of a time-method response row.
pub const FLAGS_TIME: &str = "time";
/// `flags` of a spectral response row: ARS, ARV and the road stress factor
/// from the Gaussian assumption, and no peak acceleration (a spectrum has none).
pub const FLAGS_SPECTRAL: &str = "spectral,gaussian_ars_arv_road_stress_factor,accel_peak_not_spectral";
/// The flag a response row gets where the tyre left the road: its force
/// went below zero in the interval (time method), or the DLC is 1 or more
/// (spectral method: a Gaussian load that wide is below zero a sixth of the
/// time). The linear model no longer holds there.
pub const FLAG_LIFT_OFF: &str = "wheel_lift_off";
/// [`FLAGS_TIME`] with [`FLAG_LIFT_OFF`].
pub const FLAGS_TIME_LIFT_OFF: &str = "time,wheel_lift_off";
/// [`FLAGS_SPECTRAL`] with [`FLAG_LIFT_OFF`].
pub const FLAGS_SPECTRAL_LIFT_OFF: &str = "spectral,gaussian_ars_arv_road_stress_factor,accel_peak_not_spectral,wheel_lift_off";

impl Default for Settings {
    fn default() -> Self {
        Settings {
            enveloping_base_m: 0.25,
            max_gap_m: 1.0,
            lead_in_s: 0.5,
            min_valid_fraction: 0.9,
            trri_dt_s: super::trri::DT_REF_S,
            rmsva_bases_m: rmsva::DEFAULT_BASES_M.to_vec(),
            chunk: DEFAULT_CHUNK,
            method: FleetMethod::Time,
        }
    }
}

/// Wheel path of a response row.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathKind {
    Left,
    Right,
    /// Point-wise mean of the two paths.
    Mean,
}

impl PathKind {
    pub fn as_str(self) -> &'static str {
        match self {
            PathKind::Left => "left",
            PathKind::Right => "right",
            PathKind::Mean => "mean",
        }
    }
}

/// Interval-level indices (`intervals.parquet`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IntervalResult {
    pub from_m: f64,
    pub to_m: f64,
    pub valid_fraction: f64,
    pub status: IntervalStatus,
    /// Comma-separated notes: `single_path` (one usable wheel path), `lead_in_short` (a sub-run in the
    /// interval is shorter than a vehicle's lead-in: initialised from the slope over all of it),
    /// `trri_interpolated` (input coarser than 6 in).
    pub flags: String,
    pub iri_left: Option<f64>,
    pub iri_right: Option<f64>,
    pub mri: Option<f64>,
    pub hri: Option<f64>,
    pub trri: Option<f64>,
    pub trri_td: Option<f64>,
    /// Per base: [left, right].
    pub rmsva: Vec<[Option<f64>; 2]>,
    pub mava: Vec<[Option<f64>; 2]>,
    pub iso_gd_n0: Option<f64>,
    pub iso_class: Option<&'static str>,
}

/// One row of `responses.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseRow {
    pub interval: usize,
    /// Index into the fleet.
    pub fleet: usize,
    pub path: PathKind,
    pub ars_m_per_km: Option<f64>,
    pub arv_m_s: Option<f64>,
    /// RMS suspension stroke rate [m/s].
    pub stroke_rate_rms_m_s: Option<f64>,
    pub accel_rms: Option<f64>,
    pub accel_peak: Option<f64>,
    pub dlc: Option<f64>,
    pub dyn_load_rms_kn: Option<f64>,
    pub road_stress_factor: Option<f64>,
    pub status: ResponseStatus,
    /// [`FLAGS_TIME`] or [`FLAGS_SPECTRAL`], with [`FLAG_LIFT_OFF`] where the tyre left the road.
    pub flags: &'static str,
}

/// Everything computed for one run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunResult {
    pub intervals: Vec<IntervalResult>,
    pub responses: Vec<ResponseRow>,
    /// RMSVA bases actually used [m] (whole samples).
    pub rmsva_bases_used_m: Vec<f64>,
    /// Elevation samples read (all paths).
    pub samples: u64,
}

/// A wheel path after dropout handling, elevation relative to its first
/// measured sample (absolute elevations add nothing and cost precision).
struct PathSeries {
    y: Vec<f64>,
    drop: Dropouts,
}

fn prepare(mut y: Vec<f64>, dx: f64, max_gap_m: f64) -> PathSeries {
    let mut drop = bridge_dropouts(&mut y, dx, max_gap_m);
    if let Some(first) = drop.sub_runs.first() {
        let y0 = y[first.start];
        y.iter_mut().for_each(|v| *v -= y0);
    }
    // A sub-run of one sample has no slope.
    drop.sub_runs.retain(|r| r.len() >= 2);
    PathSeries { y, drop }
}

/// Per model and slot: the sums; per slot: whether a sub-run in it was
/// shorter than some model's lead-in (flag `lead_in_short`, numbers kept).
struct PathSums {
    sums: Vec<Vec<Sums>>,
    lead_in_short: Vec<bool>,
}

impl PathSums {
    /// The slot's sums for model `m`, if any step was simulated in it.
    fn usable(&self, m: usize, slot: usize) -> Option<&Sums> {
        let s = &self.sums[m][slot];
        (s.n > 0).then_some(s)
    }
}

/// A path's simulations in the plan: one series per sub-run (every model),
/// and which slots a short lead-in touched.
struct PathPlan {
    series: Vec<usize>,
    lead_in_short: Vec<bool>,
}

impl PathPlan {
    /// The path's sums, from the executed plan (`results[series][model][slot]`).
    fn sums(&self, results: &[Vec<Vec<Sums>>], n_models: usize, n_slots: usize) -> PathSums {
        let mut sums = vec![vec![Sums::default(); n_slots]; n_models];
        for &series in &self.series {
            for (m, per_slot) in results[series].iter().enumerate() {
                for (acc, s) in sums[m].iter_mut().zip(per_slot) {
                    acc.merge(s);
                }
            }
        }
        PathSums { sums, lead_in_short: self.lead_in_short.clone() }
    }
}

/// Adds every sub-run of a path, for every model, to the plan.
#[allow(clippy::too_many_arguments)]
fn plan_path(
    p: &PathSeries,
    dx: f64,
    x0: f64,
    base_m: f64,
    models: &[(Vehicle, Discrete)],
    lead_in_s: f64,
    loc: &Locator,
    n_slots: usize,
    chunk: usize,
    plan: &mut LanePlan,
) -> PathPlan {
    let mut out = PathPlan { series: Vec::new(), lead_in_short: vec![false; n_slots] };
    for r in &p.drop.sub_runs {
        let y = &p.y[r.start..r.end];
        // A constant slope moves z1 = z3 together and nothing else, so the
        // sub-run's mean grade is taken out of input and state: same
        // response, without f32 rounding of a large common offset.
        let grade = mean_grade(y, dx);
        let (series, ibase) = kernel_slopes(y, dx, base_m, grade);
        if series.is_empty() {
            continue;
        }
        // Step k's slope spans the base [x_k, x_k+ibase]: it counts in the
        // interval holding the span's midpoint x_k + ibase·dx/2 (SPEC §3).
        let first = x0 + (r.start as f64 + ibase as f64 / 2.0) * dx;
        let segments = loc.segments(series.len(), first, dx);
        let mut short = false;
        let variants: Vec<Variant> = models
            .iter()
            .map(|(vehicle, d)| {
                let lead = lead_in_slope(y, dx, lead_in_s * d.v).expect("a sub-run has at least 2 points");
                short |= lead.short;
                let z = lead.slope - grade;
                Variant::new(vehicle, d, [z, 0.0, z, 0.0])
            })
            .collect();
        if short {
            for seg in segments.iter().filter(|s| s.slot != NO_SLOT) {
                out.lead_in_short[seg.slot as usize] = true;
            }
        }
        let index = plan.add(&series, variants, segments, n_slots, chunk);
        out.series.push(index);
    }
    out
}

/// Longest contiguous piece of each slot's samples within a sub-run.
fn longest_pieces(sub_runs: &[SubRun], ranges: &[std::ops::Range<usize>]) -> Vec<Option<(usize, usize)>> {
    ranges
        .iter()
        .map(|range| {
            sub_runs.iter().map(|r| (range.start.max(r.start), range.end.min(r.end))).filter(|(s, e)| e > s).max_by_key(|(s, e)| e - s)
        })
        .collect()
}

/// TRRI's input on one path: per sub-run, the 6-in difference series `d`
/// and the station of `d[0]`; whether the 6-in series had to be
/// interpolated; and the TRRI_td simulations of `d` in the plan.
#[derive(Default)]
struct TrriPlan {
    pieces: Vec<(Vec<f64>, f64)>,
    interpolated: bool,
    td_series: Vec<usize>,
}

fn plan_trri(
    path: Option<&PathSeries>,
    dx: f64,
    x0: f64,
    loc: &Locator,
    n_slots: usize,
    settings: &Settings,
    plan: &mut LanePlan,
) -> TrriPlan {
    let mut out = TrriPlan::default();
    let Some(p) = path else { return out };
    let truck = Vehicle::trri_truck();
    let v_ref = DX_REF_M / settings.trri_dt_s;
    let d_truck = Discrete::cached(&truck, v_ref, DX_REF_M);
    for r in &p.drop.sub_runs {
        let (pr, how) = resample_to_ref(&p.y[r.start..r.end], dx, DX_REF_M);
        out.interpolated |= how == Resampling::Interpolated;
        if pr.len() < 3 {
            continue;
        }
        let d: Vec<f64> = pr.windows(2).map(|w| w[1] - w[0]).collect();
        // d_j lies between resampled points j and j+1.
        let d_x0 = x0 + r.start as f64 * dx + how.first_sample_m(DX_REF_M) + 0.5 * DX_REF_M;
        // Time domain: d as the displacement input of the truck at the implied speed.
        if let Some(lead) = lead_in_slope(&d, DX_REF_M, settings.lead_in_s * v_ref) {
            let grade = mean_grade(&d, DX_REF_M);
            let (series, _) = kernel_slopes(&d, DX_REF_M, 0.0, grade);
            // Step j spans d_j..d_j+1: attributed to its midpoint.
            let segments = loc.segments(series.len(), d_x0 + 0.5 * DX_REF_M, DX_REF_M);
            let z = lead.slope - grade;
            let variant = Variant::new(&truck, &d_truck, [z, 0.0, z, 0.0]);
            out.td_series.push(plan.add(&series, vec![variant], segments, n_slots, settings.chunk));
        }
        out.pieces.push((d, d_x0));
    }
    out
}

/// TRRI (spectral) per slot: of each slot's longest piece.
fn trri_spectral(t: &TrriPlan, loc: &Locator, n_slots: usize, settings: &Settings) -> Vec<Option<f64>> {
    let mut trri = vec![None; n_slots];
    let mut trri_piece = vec![0usize; n_slots];
    TrriWeights::with_cached(settings.trri_dt_s, |weights| {
        for (d, d_x0) in &t.pieces {
            let whole = [SubRun { start: 0, end: d.len() }];
            for (slot, piece) in longest_pieces(&whole, &loc.index_ranges(d.len(), *d_x0, DX_REF_M)).into_iter().enumerate() {
                // An interval split by a long gap: TRRI of its longest piece.
                if let Some((s, e)) = piece.filter(|(s, e)| e - s > trri_piece[slot]) {
                    trri_piece[slot] = e - s;
                    trri[slot] = weights.trri(&d[s..e]);
                }
            }
        }
    });
    trri
}

/// TRRI_td per slot, from the executed plan.
fn trri_td(t: &TrriPlan, results: &[Vec<Vec<Sums>>], n_slots: usize) -> Vec<Option<f64>> {
    let mut td_sums = vec![Sums::default(); n_slots];
    for &series in &t.td_series {
        for (acc, s) in td_sums.iter_mut().zip(&results[series][0]) {
            acc.merge(s);
        }
    }
    // TRRI_td over as many steps as one Welch segment, at least.
    td_sums.iter().map(|s| (s.n >= NFFT as u64).then(|| s.accel_rms())).collect()
}

/// RMSVA/MAVA sums per base and slot, and ISO 8608 Gd(n0) per slot, of one path.
fn profile_stats(p: &PathSeries, dx: f64, bases: &[usize], grid: &[std::ops::Range<usize>]) -> (Vec<Vec<VaSums>>, Vec<Option<f64>>) {
    let va = bases
        .iter()
        .map(|&k| {
            let mut v = vec![VaSums::default(); grid.len()];
            rmsva::accumulate(&p.y, dx, &p.drop.sub_runs, k, grid, &mut v);
            v
        })
        .collect();
    let gd =
        longest_pieces(&p.drop.sub_runs, grid).into_iter().map(|piece| piece.and_then(|(s, e)| iso8608::gd_n0(&p.y[s..e], dx))).collect();
    (va, gd)
}

/// Mean slope of a series [m/m].
fn mean_grade(y: &[f64], dx: f64) -> f64 {
    (y[y.len() - 1] - y[0]) / ((y.len() - 1) as f64 * dx)
}

fn mean_path(left: &[f64], right: &[f64]) -> Vec<f64> {
    left.iter().zip(right).map(|(l, r)| 0.5 * (l + r)).collect()
}

/// One run between planning and finishing: its prepared paths, and where
/// its simulations sit in the group's lane plan.
pub struct PlannedRun {
    intervals: Vec<Interval>,
    dx: f64,
    x0: f64,
    end_station_m: f64,
    len: usize,
    samples: u64,
    models: Vec<(Vehicle, Discrete)>,
    model_of: Vec<usize>,
    left: Option<PathSeries>,
    right: Option<PathSeries>,
    mean: Option<PathSeries>,
    /// Per present path (left, right, mean order): its kind and its plan.
    paths: Vec<(PathKind, PathPlan)>,
    trri: TrriPlan,
    bases: Vec<usize>,
    /// The run's own lane plan (moved into the group's by [`analyze_runs`]).
    plan: LanePlan,
    /// Where the run's series sit in the group's plan.
    series: std::ops::Range<usize>,
}

/// Profile statistics that need no vehicle simulation: TRRI (spectral),
/// RMSVA/MAVA sums and ISO 8608 Gd(n0), per slot.
struct ProfileStatistics {
    trri: Vec<Option<f64>>,
    va: Vec<[Vec<VaSums>; 2]>,
    gd: Vec<Vec<f64>>,
}

impl PlannedRun {
    fn trri_path(&self) -> Option<&PathSeries> {
        self.mean.as_ref().or(self.left.as_ref()).or(self.right.as_ref())
    }
}

/// Prepares one run over `intervals` (sorted, non-overlapping, absolute
/// stations) for the IRI car, the TRRI truck and `fleet`, and lays out its
/// simulations as lanes. Both wheel paths must have the same length
/// ([`crate::io::RawRun::into_profile`] checks).
pub fn plan_run(profile: RunProfile, intervals: Vec<Interval>, fleet: &[FleetEntry], settings: &Settings) -> PlannedRun {
    if let (Some(l), Some(r)) = (&profile.left, &profile.right) {
        assert_eq!(l.len(), r.len(), "plan_run: left and right wheel paths differ in length");
    }
    let dx = profile.dx;
    let x0 = profile.start_station_m;
    let n_slots = intervals.len();
    let loc = Locator::new(&intervals);
    let samples = profile.left.as_ref().map_or(0, Vec::len) + profile.right.as_ref().map_or(0, Vec::len);
    let (end_station_m, len) = (profile.end_station_m(), profile.len());

    // Models: the IRI car first, then each distinct fleet entry.
    let iri_car = FleetEntry { vehicle: Vehicle::golden_car(), speed_kmh: 80.0 };
    let mut models: Vec<(Vehicle, Discrete)> = vec![(iri_car.vehicle.clone(), Discrete::cached(&iri_car.vehicle, iri_car.speed_m_s(), dx))];
    let mut model_of: Vec<usize> = Vec::new();
    let mut distinct: Vec<&FleetEntry> = vec![&iri_car];
    // The spectral method simulates no fleet entry (their responses come from the spectra).
    let simulated = if settings.method == FleetMethod::Time { fleet } else { &[] };
    for e in simulated {
        match distinct.iter().position(|d| d.same_model(e)) {
            Some(m) => model_of.push(m),
            None => {
                model_of.push(models.len());
                models.push((e.vehicle.clone(), Discrete::cached(&e.vehicle, e.speed_m_s(), dx)));
                distinct.push(e);
            }
        }
    }

    // A path with no usable stretch (all dropouts) counts as absent. The
    // mean path is formed from the raw paths, before their dropouts are bridged.
    let prepared = |y: Option<Vec<f64>>| y.map(|y| prepare(y, dx, settings.max_gap_m)).filter(|p| !p.drop.sub_runs.is_empty());
    let raw_mean = match (profile.left.as_deref(), profile.right.as_deref()) {
        (Some(l), Some(r)) => Some(mean_path(l, r)),
        _ => None,
    };
    let left = prepared(profile.left);
    let right = prepared(profile.right);
    let mean = if left.is_some() && right.is_some() { prepared(raw_mean) } else { None };
    let mut plan = LanePlan::new();
    let mut paths = Vec::new();
    for (kind, p) in [(PathKind::Left, &left), (PathKind::Right, &right), (PathKind::Mean, &mean)] {
        if let Some(p) = p {
            let pp =
                plan_path(p, dx, x0, settings.enveloping_base_m, &models, settings.lead_in_s, &loc, n_slots, settings.chunk, &mut plan);
            paths.push((kind, pp));
        }
    }
    let trri_path = mean.as_ref().or(left.as_ref()).or(right.as_ref());
    let trri = plan_trri(trri_path, dx, x0, &loc, n_slots, settings, &mut plan);
    let bases: Vec<usize> = settings.rmsva_bases_m.iter().map(|&b| rmsva::base_samples(b, dx)).collect();
    PlannedRun {
        intervals,
        dx,
        x0,
        end_station_m,
        len,
        samples: samples as u64,
        models,
        model_of,
        left,
        right,
        mean,
        paths,
        trri,
        bases,
        plan,
        series: 0..0,
    }
}

/// TRRI (spectral), RMSVA/MAVA and ISO 8608 of a planned run.
fn profile_statistics(run: &PlannedRun, settings: &Settings) -> ProfileStatistics {
    let n_slots = run.intervals.len();
    let loc = Locator::new(&run.intervals);
    let grid = loc.index_ranges(run.len, run.x0, run.dx);
    let lr: [&Option<PathSeries>; 2] = [&run.left, &run.right];
    let (trri, stats) = rayon::join(
        || trri_spectral(&run.trri, &loc, n_slots, settings),
        || lr.par_iter().map(|p| p.as_ref().map(|p| profile_stats(p, run.dx, &run.bases, &grid))).collect::<Vec<_>>(),
    );
    let mut va = vec![[vec![VaSums::default(); n_slots], vec![VaSums::default(); n_slots]]; run.bases.len()];
    let mut gd: Vec<Vec<f64>> = vec![Vec::new(); n_slots];
    for (side, st) in stats.into_iter().enumerate() {
        let Some((side_va, side_gd)) = st else { continue };
        for (b, v) in side_va.into_iter().enumerate() {
            va[b][side] = v;
        }
        for (slot, g) in side_gd.into_iter().enumerate() {
            gd[slot].extend(g);
        }
    }
    ProfileStatistics { trri, va, gd }
}

/// Every index of a planned run, from its statistics and the executed plan
/// (`results` indexed by the group plan's series).
fn finish_run(
    run: &PlannedRun,
    stats: ProfileStatistics,
    results: &[Vec<Vec<Sums>>],
    spectra: Option<&RunVariances>,
    fleet: &[FleetEntry],
    settings: &Settings,
) -> RunResult {
    let results = &results[run.series.clone()];
    let (dx, x0) = (run.dx, run.x0);
    let intervals = &run.intervals;
    let n_slots = intervals.len();
    let loc = Locator::new(intervals);
    let sims: Vec<PathSums> = run.paths.iter().map(|(_, p)| p.sums(results, run.models.len(), n_slots)).collect();
    let trri_td = trri_td(&run.trri, results, n_slots);
    let ProfileStatistics { trri, va, gd } = stats;
    let bases = &run.bases;

    // Valid fraction: grid points measured on every usable path, out of the
    // points the interval would hold (a segment reaching past the run counts
    // its missing part as unmeasured).
    let grid = loc.index_ranges(run.len, x0, dx);
    let path_measured: Vec<&Vec<bool>> = [&run.left, &run.right].iter().filter_map(|p| p.as_ref().map(|p| &p.drop.measured)).collect();
    let total: Vec<u64> =
        grid.iter().zip(intervals).map(|(r, iv)| (r.len() as u64).max((iv.length() / dx + 1e-9).floor() as u64)).collect();
    let measured: Vec<u64> = if path_measured.is_empty() {
        vec![0; n_slots] // no usable path at all
    } else {
        grid.iter().map(|r| r.clone().filter(|&i| path_measured.iter().all(|m| m[i])).count() as u64).collect()
    };

    let lr: [&Option<PathSeries>; 2] = [&run.left, &run.right];
    let single_path = run.left.is_none() || run.right.is_none();
    let min_valid = settings.min_valid_fraction;
    let iri_of = |path: PathKind, slot: usize| -> Option<f64> {
        let i = run.paths.iter().position(|(k, _)| *k == path)?;
        sims[i].usable(0, slot).map(|s| 1000.0 * s.mean_r())
    };
    let mut results =
        RunResult { samples: run.samples, rmsva_bases_used_m: bases.iter().map(|&k| k as f64 * dx).collect(), ..Default::default() };
    for (slot, iv) in intervals.iter().enumerate() {
        let valid = if total[slot] > 0 { measured[slot] as f64 / total[slot] as f64 } else { 0.0 };
        let mut r = IntervalResult { from_m: iv.from_m, to_m: iv.to_m, valid_fraction: valid, ..Default::default() };
        r.rmsva = vec![[None; 2]; bases.len()];
        r.mava = vec![[None; 2]; bases.len()];
        if iv.to_m <= x0 || iv.from_m > run.end_station_m {
            r.status = IntervalStatus::OutsideRun;
            results.intervals.push(r);
            continue;
        }
        if valid < min_valid {
            r.status = IntervalStatus::InsufficientData;
            results.intervals.push(r);
            continue;
        }
        let mut flags = Vec::new();
        let mut missing = Vec::new();
        if single_path {
            flags.push("single_path");
        }
        r.iri_left = iri_of(PathKind::Left, slot);
        r.iri_right = iri_of(PathKind::Right, slot);
        r.mri = r.iri_left.zip(r.iri_right).map(|(a, b)| 0.5 * (a + b));
        r.hri = iri_of(PathKind::Mean, slot);
        if sims.iter().any(|s| s.lead_in_short[slot]) {
            flags.push("lead_in_short");
        }
        r.trri = trri[slot];
        r.trri_td = trri_td[slot];

        if run.trri_path().is_some() && run.trri.interpolated {
            flags.push("trri_interpolated");
        }
        // No drivable road is this rough: a unit error or a broken profile,
        // flagged (always the last flag) and left out of rankings, never shown as a rough road.
        let beyond = |v: Option<f64>, max: f64| v.is_some_and(|v| !(v <= max));
        if [r.iri_left, r.iri_right, r.hri].into_iter().any(|v| beyond(v, IMPLAUSIBLE_IRI_M_PER_KM))
            || [r.trri, r.trri_td].into_iter().any(|v| beyond(v, IMPLAUSIBLE_TRRI_M_S2))
        {
            flags.push(FLAG_IMPLAUSIBLE);
        }
        if r.trri.is_none() {
            missing.push(MissingIndex::TrriShort);
        }
        if r.trri_td.is_none() {
            missing.push(MissingIndex::TrriTdShort);
        }
        for b in 0..bases.len() {
            for side in 0..2 {
                r.rmsva[b][side] = va[b][side][slot].rmsva();
                r.mava[b][side] = va[b][side][slot].mava();
            }
        }
        if !gd[slot].is_empty() {
            let g = gd[slot].iter().sum::<f64>() / gd[slot].len() as f64;
            r.iso_gd_n0 = Some(g);
            r.iso_class = Some(iso8608::class(g));
        }
        if (0..bases.len()).any(|b| (0..2).any(|side| lr[side].is_some() && r.rmsva[b][side].is_none())) {
            missing.push(MissingIndex::RmsvaShort);
        }
        if r.iso_gd_n0.is_none() {
            missing.push(MissingIndex::Iso8608Short);
        }
        // "ok", or which indices are null and why.
        r.status = if missing.is_empty() { IntervalStatus::Ok } else { IntervalStatus::Partial(missing) };
        r.flags = flags.join(",");
        results.intervals.push(r);
    }

    // Responses: every fleet entry on every available path, entry by entry
    // (so that a run's rows for a slice of the fleet are contiguous, and a
    // job that computes a large fleet in slices writes the same order).
    for (e, entry) in fleet.iter().enumerate() {
        let w = (1.0 + entry.vehicle.mu) * G;
        for (slot, iv) in results.intervals.iter().enumerate() {
            let computed = iv.status.is_computed();
            for (i, (path, _)) in run.paths.iter().enumerate() {
                let row = match spectra {
                    None => {
                        let s = sims[i].usable(run.model_of[e], slot).filter(|_| computed);
                        let val = |f: &dyn Fn(&Sums) -> f64| s.map(f);
                        ResponseRow {
                            interval: slot,
                            fleet: e,
                            path: *path,
                            ars_m_per_km: val(&|s| 1000.0 * s.mean_r()),
                            arv_m_s: val(&|s| entry.speed_m_s() * s.mean_r()),
                            stroke_rate_rms_m_s: val(&|s| entry.speed_m_s() * s.rms_r()),
                            accel_rms: val(&|s| s.accel_rms()),
                            accel_peak: val(&|s| s.a_max),
                            dlc: val(&|s| s.load_std() / w),
                            dyn_load_rms_kn: val(&|s| entry.vehicle.ms_kg * s.load_std() / 1000.0),
                            road_stress_factor: val(&|s| s.mean_q4()),
                            status: if s.is_some() { ResponseStatus::Ok } else { ResponseStatus::NoData },
                            flags: if s.is_some_and(|s| s.lift > 0.0) { FLAGS_TIME_LIFT_OFF } else { FLAGS_TIME },
                        }
                    }
                    Some(sp) => {
                        let m = sp
                            .of(i, slot)
                            .filter(|_| computed)
                            .map(|var| SpectralMetrics::from_variances(&var[e * QUANTITIES..(e + 1) * QUANTITIES]));
                        let val = |f: &dyn Fn(&SpectralMetrics) -> f64| m.as_ref().map(f);
                        let dlc = val(&|m| m.load_std / w);
                        ResponseRow {
                            interval: slot,
                            fleet: e,
                            path: *path,
                            ars_m_per_km: val(&|m| 1000.0 * m.mean_r),
                            arv_m_s: val(&|m| entry.speed_m_s() * m.mean_r),
                            stroke_rate_rms_m_s: val(&|m| entry.speed_m_s() * m.rms_r),
                            accel_rms: val(&|m| m.accel_rms),
                            accel_peak: None,
                            dlc,
                            dyn_load_rms_kn: val(&|m| entry.vehicle.ms_kg * m.load_std / 1000.0),
                            road_stress_factor: dlc.map(gaussian_road_stress_factor),
                            // A peak is not a spectral quantity: null, said by the flags, and the row is still `ok`.
                            status: if m.is_some() { ResponseStatus::Ok } else { ResponseStatus::NoData },
                            flags: if dlc.is_some_and(|d| d >= 1.0) { FLAGS_SPECTRAL_LIFT_OFF } else { FLAGS_SPECTRAL },
                        }
                    }
                };
                results.responses.push(row);
            }
        }
    }
    results
}

/// One run's slope spectra: per (path, slot) with measured steps, a row of node powers.
struct RunSpectra {
    dx: f64,
    /// `row_of[path · n_slots + slot]`: the row in `power`, if any.
    row_of: Vec<Option<usize>>,
    n_slots: usize,
    /// `rows × nodes`, row-major.
    power: Vec<f32>,
}

/// Node powers of a planned run's kernel slope series, per path and slot:
/// every measured piece of an interval counts by its length (steps
/// attributed as the time method attributes them, SPEC §3).
fn run_spectra(run: &PlannedRun, node_ratio: f64, settings: &Settings) -> RunSpectra {
    let dx = run.dx;
    let grid = FrequencyGrid::new(dx, node_ratio);
    let n_slots = run.intervals.len();
    let loc = Locator::new(&run.intervals);
    let mut out = RunSpectra { dx, row_of: vec![None; run.paths.len() * n_slots], n_slots, power: Vec::new() };
    for (i, (kind, _)) in run.paths.iter().enumerate() {
        let p = match kind {
            PathKind::Left => &run.left,
            PathKind::Right => &run.right,
            PathKind::Mean => &run.mean,
        };
        let Some(p) = p else { continue };
        let mut per_slot: Vec<NodePower> = (0..n_slots).map(|_| NodePower::new(&grid, dx)).collect();
        for r in &p.drop.sub_runs {
            let y = &p.y[r.start..r.end];
            let (series, ibase) = kernel_slopes(y, dx, settings.enveloping_base_m, mean_grade(y, dx));
            let first = run.x0 + (r.start as f64 + ibase as f64 / 2.0) * dx;
            for (slot, range) in loc.index_ranges(series.len(), first, dx).into_iter().enumerate() {
                per_slot[slot].add(&series[range]);
            }
        }
        for (slot, bp) in per_slot.into_iter().enumerate() {
            if let Some(power) = bp.finish() {
                out.row_of[i * n_slots + slot] = Some(out.power.len() / grid.len());
                out.power.extend(power.iter().map(|&v| v as f32));
            }
        }
    }
    out
}

/// One run's response variances (spectral method): per (path, slot) row,
/// fleet entries × [`QUANTITIES`] values.
pub struct RunVariances {
    row_of: Vec<Option<usize>>,
    n_slots: usize,
    cols: usize,
    var: Vec<f32>,
}

impl RunVariances {
    fn of(&self, path: usize, slot: usize) -> Option<&[f32]> {
        self.row_of[path * self.n_slots + slot].map(|r| &self.var[r * self.cols..(r + 1) * self.cols])
    }
}

/// The response variances of every run's spectra: one matrix product per
/// sample interval in the group, on `backend`.
fn spectral_variances(
    backend: &Backend,
    spectra: Vec<RunSpectra>,
    node_ratio: f64,
    fleet: &[FleetEntry],
) -> Result<Vec<RunVariances>, EngineError> {
    let cols = fleet.len() * QUANTITIES;
    let mut out: Vec<Option<RunVariances>> = spectra.iter().map(|_| None).collect();
    let mut spectra: Vec<Option<RunSpectra>> = spectra.into_iter().map(Some).collect();
    let mut dxs: Vec<f64> = spectra.iter().flatten().map(|s| s.dx).collect();
    dxs.sort_by(f64::total_cmp);
    dxs.dedup();
    for dx in dxs {
        let grid = FrequencyGrid::new(dx, node_ratio);
        let weights = ResponseWeights::cached(&grid, dx, fleet);
        let mut members: Vec<(usize, RunSpectra)> = Vec::new();
        for (k, slot) in spectra.iter_mut().enumerate() {
            if slot.as_ref().is_some_and(|s| s.dx == dx) {
                members.push((k, slot.take().expect("checked")));
            }
        }
        let power: Vec<f32> = members.iter().flat_map(|(_, s)| s.power.iter().copied()).collect();
        let rows = power.len() / grid.len();
        let params = SpectralParams { rows: rows as u32, nodes: grid.len() as u32, cols: cols as u32, _pad: 0 };
        let var = backend.spectral_response(&params, &power, &weights.w)?;
        let mut row = 0;
        for (k, s) in members {
            let n = s.power.len() / grid.len();
            out[k] = Some(RunVariances { row_of: s.row_of, n_slots: s.n_slots, cols, var: var[row * cols..(row + n) * cols].to_vec() });
            row += n;
        }
    }
    Ok(out.into_iter().map(|v| v.expect("every run has a sample interval")).collect())
}

/// One run to analyse: its profile and reporting intervals.
#[derive(Debug, Clone)]
pub struct RunInput {
    pub profile: RunProfile,
    pub intervals: Vec<Interval>,
}

/// Every index of a group of runs, with all their vehicle simulations in one
/// lane plan executed on `backend` (the profile statistics are computed on
/// the CPU meanwhile).
pub fn analyze_runs(
    backend: &Backend,
    runs: Vec<RunInput>,
    fleet: &[FleetEntry],
    settings: &Settings,
) -> Result<Vec<RunResult>, EngineError> {
    let mut planned: Vec<PlannedRun> = runs.into_par_iter().map(|r| plan_run(r.profile, r.intervals, fleet, settings)).collect();
    let mut plan = LanePlan::new();
    for run in &mut planned {
        let n = run.plan.series.len();
        let base = plan.append(std::mem::take(&mut run.plan));
        run.series = base..base + n;
    }
    plan.fit_chunks(backend.target_lanes());
    let spectral = settings.method == FleetMethod::Spectral;
    let ratio = node_ratio(fleet);
    let (sums, (stats, spectra)) = rayon::join(
        || engine::execute(backend, &plan),
        || {
            rayon::join(
                || planned.par_iter().map(|run| profile_statistics(run, settings)).collect::<Vec<_>>(),
                || spectral.then(|| planned.par_iter().map(|run| run_spectra(run, ratio, settings)).collect::<Vec<_>>()),
            )
        },
    );
    let sums = sums?;
    drop(plan);
    let variances = spectra.map(|s| spectral_variances(backend, s, ratio, fleet)).transpose()?;
    Ok(planned
        .par_iter()
        .zip(stats)
        .enumerate()
        .map(|(k, (run, st))| finish_run(run, st, &sums, variances.as_ref().map(|v| &v[k]), fleet, settings))
        .collect())
}

/// Every index of one run on the CPU backend (see [`analyze_runs`]).
pub fn analyze_run(profile: &RunProfile, intervals: &[Interval], fleet: &[FleetEntry], settings: &Settings) -> RunResult {
    let run = vec![RunInput { profile: profile.clone(), intervals: intervals.to_vec() }];
    analyze_runs(&Backend::cpu(), run, fleet, settings).expect("the CPU backend does not fail").remove(0)
}
