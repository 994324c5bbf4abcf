//! The lane plan of a run: every vehicle simulation of its wheel paths and
//! of TRRI_td laid out as series of lanes for the engine.

use super::intervals::{Interval, Locator};
use super::results::PathKind;
use super::rmsva;
use super::selection::IndexKind;
use super::settings::{FleetMethod, Settings};
use super::trri::{resample_to_ref, Resampling, DX_REF_M};
use crate::engine::{LanePlan, Segment, Sums, Variant, NO_SLOT};
use crate::model::{Discrete, FleetEntry, Vehicle};
use crate::profile::path::{mean_grade, mean_path, prepare_path, PathSeries};
use crate::profile::prep::all_measured;
use crate::profile::{enveloping_base_samples, extend_kernel_slopes, kernel_slopes, lead_in_slope, RunProfile};

/// Per model and slot: the sums; per slot: whether a sub-run in it was
/// shorter than some model's lead-in (flag `lead_in_short`, numbers kept).
pub(super) struct PathSums {
    pub(super) sums: Vec<Vec<Sums>>,
    pub(super) lead_in_short: Vec<bool>,
}

impl PathSums {
    /// The slot's sums for model `m`, if any step was simulated in it.
    pub(super) fn usable(&self, m: usize, slot: usize) -> Option<&Sums> {
        let s = &self.sums[m][slot];
        (s.n > 0).then_some(s)
    }
}

/// A path's simulations in the plan: one series per sub-run (every model),
/// and which slots a short lead-in touched. Under `--continuous` the IRI's
/// car has series of its own over the same slopes, whose slots are the
/// pieces of the intervals cut at the cells (each piece: its interval and cell).
pub(super) struct PathPlan {
    series: Vec<usize>,
    lead_in_short: Vec<bool>,
    /// The IRI car's series apart, with each piece's (interval, cell); its
    /// model (0) is then not among `series`' variants.
    iri_apart: Vec<(usize, Vec<(u32, u32)>)>,
    /// The model of `series`' first variant: 1 where the IRI car is apart
    /// or not simulated on this path (no index asks for it).
    first_model: usize,
}

impl PathPlan {
    /// A path none of whose models is simulated.
    fn none(n_slots: usize) -> Self {
        PathPlan { series: Vec::new(), lead_in_short: vec![false; n_slots], iri_apart: Vec::new(), first_model: 1 }
    }

    /// The path's sums, from the executed plan (`results[series][model][slot]`).
    pub(super) fn sums(&self, results: &[Vec<Vec<Sums>>], n_models: usize, n_slots: usize) -> PathSums {
        let mut sums = vec![vec![Sums::default(); n_slots]; n_models];
        let first = self.first_model;
        for &series in &self.series {
            for (m, per_slot) in results[series].iter().enumerate() {
                for (acc, s) in sums[m + first].iter_mut().zip(per_slot) {
                    acc.merge(s);
                }
            }
        }
        for (series, pieces) in &self.iri_apart {
            for (s, &(interval, _)) in results[*series][0].iter().zip(pieces) {
                if interval != NO_SLOT {
                    sums[0][interval as usize].merge(s);
                }
            }
        }
        PathSums { sums, lead_in_short: self.lead_in_short.clone() }
    }

    /// The IRI car's sums per cell (`--continuous`), from its series apart.
    pub(super) fn cell_sums(&self, results: &[Vec<Vec<Sums>>], n_cells: usize) -> Vec<Sums> {
        let mut cells = vec![Sums::default(); n_cells];
        for (series, pieces) in &self.iri_apart {
            for (s, &(_, cell)) in results[*series][0].iter().zip(pieces) {
                if cell != NO_SLOT {
                    cells[cell as usize].merge(s);
                }
            }
        }
        cells
    }
}

/// The pieces of two segmentations of one series (intervals and cells): a
/// segment wherever either changes, its slot a piece number (or
/// [`NO_SLOT`] where neither keeps it), with each piece's (interval, cell).
fn pieces(a: &[Segment], b: &[Segment]) -> (Vec<Segment>, Vec<(u32, u32)>) {
    let (mut out, mut map) = (Vec::new(), Vec::new());
    let (mut i, mut j) = (0, 0);
    let (mut left_a, mut left_b) = (a.first().map_or(0, |s| s.len), b.first().map_or(0, |s| s.len));
    while i < a.len() && j < b.len() {
        let take = left_a.min(left_b);
        if take > 0 {
            let (sa, sb) = (a[i].slot, b[j].slot);
            let slot = if sa == NO_SLOT && sb == NO_SLOT {
                NO_SLOT
            } else {
                map.push((sa, sb));
                map.len() as u32 - 1
            };
            out.push(Segment { len: take, slot });
        }
        left_a -= take;
        left_b -= take;
        if left_a == 0 {
            i += 1;
            left_a = a.get(i).map_or(0, |s| s.len);
        }
        if left_b == 0 {
            j += 1;
            left_b = b.get(j).map_or(0, |s| s.len);
        }
    }
    (out, map)
}

/// Adds every sub-run of a path, for every model (the IRI car, model 0,
/// only `with_iri`), to the plan.
#[allow(clippy::too_many_arguments)]
fn plan_path(
    p: &PathSeries,
    dx: f64,
    x0: f64,
    base_m: f64,
    models: &[(Vehicle, Discrete)],
    lead_in_s: f64,
    loc: &Locator<'_>,
    n_slots: usize,
    chunk: usize,
    cells: Option<&Locator<'_>>,
    with_iri: bool,
    plan: &mut LanePlan,
) -> PathPlan {
    let first_model = usize::from(cells.is_some() || !with_iri);
    let mut out = PathPlan { series: Vec::new(), lead_in_short: vec![false; n_slots], iri_apart: Vec::new(), first_model };
    // The models simulated here (the IRI car too where it runs, apart or not).
    let models = &models[usize::from(!with_iri)..];
    if models.is_empty() {
        return out;
    }
    for r in &p.drop.sub_runs {
        let y = &p.y[r.start..r.end];
        // A constant slope moves z1 = z3 together and nothing else, so the
        // sub-run's mean grade is taken out of input and state: same
        // response, without f32 rounding of a large common offset.
        let grade = mean_grade(y, dx);
        // The slopes go straight into the plan's input (`extend_kernel_slopes`): y.len() − ibase of them.
        let ibase = enveloping_base_samples(dx, base_m);
        let n_slopes = y.len().saturating_sub(ibase);
        if n_slopes == 0 {
            continue;
        }
        let slopes = |input: &mut Vec<f32>| {
            extend_kernel_slopes(y, dx, base_m, grade, input);
        };
        // Step k's slope spans the base [x_k, x_k+ibase]: it counts in the
        // interval holding the span's midpoint x_k + ibase·dx/2 (SPEC §3).
        let first = x0 + (r.start as f64 + ibase as f64 / 2.0) * dx;
        let segments = loc.segments(n_slopes, first, dx);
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
        match cells.filter(|_| with_iri) {
            None => out.series.push(plan.add_from(slopes, variants, segments, n_slots, chunk)),
            Some(cells) => {
                // The IRI car (model 0) over the pieces of intervals and cells, on the same slopes.
                let mut variants = variants;
                let iri = variants.remove(0);
                let (piece_segments, map) = pieces(&segments, &cells.segments(n_slopes, first, dx));
                let index = plan.add_from(slopes, variants, segments, n_slots, chunk);
                out.series.push(index);
                let apart = plan.add_over(index, vec![iri], piece_segments, map.len(), chunk);
                out.iri_apart.push((apart, map));
            }
        }
    }
    out
}

/// TRRI's input on one path: per sub-run, the 6-in difference series `d`
/// and the station of `d[0]`; whether the 6-in series had to be
/// interpolated; and the TRRI_td simulations of `d` in the plan.
#[derive(Default)]
pub(super) struct TrriPlan {
    pub(super) pieces: Vec<(Vec<f64>, f64)>,
    pub(super) interpolated: bool,
    pub(super) td_series: Vec<usize>,
}

fn plan_trri(
    path: Option<&PathSeries>,
    dx: f64,
    x0: f64,
    loc: &Locator<'_>,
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
        let lead = lead_in_slope(&d, DX_REF_M, settings.lead_in_s * v_ref).filter(|_| settings.indices.has(IndexKind::TrriTd));
        if let Some(lead) = lead {
            let grade = mean_grade(&d, DX_REF_M);
            let (series, _) = kernel_slopes(&d, DX_REF_M, 0.0, grade);
            // Step j spans d_j..d_j+1: attributed to its midpoint.
            let segments = loc.segments(series.len(), d_x0 + 0.5 * DX_REF_M, DX_REF_M);
            let z = lead.slope - grade;
            let variant = Variant::new(&truck, &d_truck, [z, 0.0, z, 0.0]);
            out.td_series.push(plan.add(&series, vec![variant], segments, n_slots, settings.chunk));
        }
        if settings.indices.has(IndexKind::Trri) {
            out.pieces.push((d, d_x0));
        }
    }
    out
}

/// One run between planning and finishing: its prepared paths, and where
/// its simulations sit in the group's lane plan.
pub struct PlannedRun {
    pub(super) intervals: Vec<Interval>,
    pub(super) dx: f64,
    pub(super) x0: f64,
    pub(super) end_station_m: f64,
    pub(super) len: usize,
    pub(super) samples: u64,
    pub(super) models: Vec<(Vehicle, Discrete)>,
    pub(super) model_of: Vec<usize>,
    pub(super) left: Option<PathSeries>,
    pub(super) right: Option<PathSeries>,
    /// The point-wise mean profile, where an index reads it: absent though
    /// `paths` lists the mean where its spectra come from the wheel paths'
    /// (`mean_from_pair`).
    pub(super) mean: Option<PathSeries>,
    /// Per present path (left, right, mean order): its kind and its plan.
    pub(super) paths: Vec<(PathKind, PathPlan)>,
    pub(super) trri: TrriPlan,
    /// Cells of the continuous IRI (`--continuous`; the wheel paths' plans hold the IRI car's sums per cell).
    pub(super) n_cells: usize,
    /// Every model over the cells of the truck hot spots (`--hotspots`): per wheel path, its plan; and the cells.
    pub(super) hotspots: Vec<(PathKind, PathPlan)>,
    pub(super) n_hot_cells: usize,
    pub(super) bases: Vec<usize>,
    /// The run's own lane plan (moved into the group's by [`analyze_runs`]).
    pub(super) plan: LanePlan,
    /// Where the run's series sit in the group's plan.
    pub(super) series: std::ops::Range<usize>,
}

impl PlannedRun {
    pub(super) fn trri_path(&self) -> Option<&PathSeries> {
        self.mean.as_ref().or(self.left.as_ref()).or(self.right.as_ref())
    }
}

/// Whether the mean path's elevations go unread: the spectral method takes
/// its spectra from both wheel paths' at once where they share their
/// dropouts ([`NodePower::add_pair`]), which paths with none do, and no
/// index asked for simulates the mean (HRI) or reads it (either TRRI).
/// Forming and preparing it anyway was 3 % of a fleet-only spectral job.
///
/// [`NodePower::add_pair`]: crate::spectral::fleet::NodePower::add_pair
fn mean_from_pair(left: &[f64], right: &[f64], settings: &Settings) -> bool {
    let asked = settings.indices;
    settings.method == FleetMethod::Spectral
        && !asked.has(IndexKind::Hri)
        && !asked.trri_series()
        && left.len() >= 2
        && all_measured(left)
        && all_measured(right)
}

/// Prepares one run over `intervals` (sorted, non-overlapping, absolute
/// stations) for the IRI car, the TRRI truck and `fleet`, and lays out its
/// simulations as lanes. Both wheel paths must have the same length
/// ([`crate::profile::prepare_run`] checks).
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
    let prepared = |y: Option<Vec<f64>>| y.map(|y| prepare_path(y, dx, settings.max_gap_m)).filter(|p| !p.drop.sub_runs.is_empty());
    let asked = settings.indices;
    let (raw_mean, from_pair) = match (profile.left.as_deref(), profile.right.as_deref()) {
        (Some(l), Some(r)) if asked.mean_path() && mean_from_pair(l, r, settings) => (None, true),
        (Some(l), Some(r)) if asked.mean_path() => (Some(mean_path(l, r)), false),
        _ => (None, false),
    };
    let left = prepared(profile.left);
    let right = prepared(profile.right);
    let mean = if left.is_some() && right.is_some() { prepared(raw_mean) } else { None };
    let fleet_has_iri_car = model_of.contains(&0);
    let mut plan = LanePlan::new();
    let mut paths = Vec::new();
    // Continuous IRI: the IRI car's sums also kept per cell (a window is k cells) on both wheel paths.
    let cells = settings.continuous.as_ref().map(|c| c.cells(x0, end_station_m)).unwrap_or_default();
    let n_cells = cells.len();
    let cell_loc = Locator::new(&cells);
    // Every model over a path's sub-runs, its sums per `slots` (and, with `cells`, the IRI car's per cell too).
    let add_path = |p: &PathSeries, slots: &Locator<'_>, n: usize, cells: Option<&Locator<'_>>, with_iri: bool, plan: &mut LanePlan| {
        plan_path(p, dx, x0, settings.enveloping_base_m, &models, settings.lead_in_s, slots, n, settings.chunk, cells, with_iri, plan)
    };
    for (kind, p) in [(PathKind::Left, &left), (PathKind::Right, &right), (PathKind::Mean, &mean)] {
        if kind == PathKind::Mean && from_pair {
            // Its spectra come from the wheel paths' (mean_from_pair): nothing to simulate.
            // (A formed mean with no usable stretch, where the paths' dropouts never overlap, has no rows, as before.)
            paths.push((kind, PathPlan::none(n_slots)));
            continue;
        }
        if let Some(p) = p {
            let with_cells = (n_cells > 0 && kind != PathKind::Mean).then_some(&cell_loc);
            // The IRI car where an index asks for it (IRI, MRI or the
            // continuous IRI on a wheel path, HRI on the mean), or a fleet
            // entry is that car (the golden car at 80 km/h is model 0 too).
            let with_iri = fleet_has_iri_car
                || match kind {
                    PathKind::Mean => asked.has(IndexKind::Hri),
                    _ => asked.iri_car_on_wheel_paths(n_cells > 0),
                };
            paths.push((kind, add_path(p, &loc, n_slots, with_cells, with_iri, &mut plan)));
        }
    }
    let trri_path = mean.as_ref().or(left.as_ref()).or(right.as_ref()).filter(|_| asked.trri_series());
    let trri = plan_trri(trri_path, dx, x0, &loc, n_slots, settings, &mut plan);
    // Truck hot spots: the fleet's models again, their sums kept per cell of the hot-spot base.
    let mut hotspots = Vec::new();
    let mut n_hot_cells = 0;
    if let (Some(h), true) = (&settings.hotspots, settings.method == FleetMethod::Time && models.len() > 1) {
        let cells = h.cells(x0, end_station_m);
        n_hot_cells = cells.len();
        let cell_loc = Locator::new(&cells);
        for (kind, p) in [(PathKind::Left, &left), (PathKind::Right, &right)] {
            if let (Some(p), true) = (p, n_hot_cells > 0) {
                // The fleet's models only (the IRI car where a fleet entry is it).
                let pp = add_path(p, &cell_loc, n_hot_cells, None, fleet_has_iri_car, &mut plan);
                hotspots.push((kind, pp));
            }
        }
    }
    let bases: Vec<usize> =
        if asked.has(IndexKind::Rmsva) { settings.rmsva_bases_m.iter().map(|&b| rmsva::base_samples(b, dx)).collect() } else { Vec::new() };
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
        n_cells,
        hotspots,
        n_hot_cells,
        bases,
        plan,
        series: 0..0,
    }
}
