//! Every index of a planned run from its executed simulations and its
//! profile statistics: the interval rows and the response rows.

use super::fleet_spectra::RunVariances;
use super::intervals::Locator;
use super::iso8608;
use super::plan::{PathSums, PlannedRun, TrriPlan};
use super::results::*;
use super::selection::IndexKind;
use super::settings::Settings;
use super::statistics::ProfileStatistics;
use super::trri::NFFT;
use crate::engine::Sums;
use crate::model::{FleetEntry, G};
use crate::profile::path::PathSeries;
use crate::spectral::fleet::{gaussian_road_stress_factor, SpectralMetrics, QUANTITIES};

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

/// Points of `range` measured on every path of `measured` (one flag per
/// point and path). Summed as integers over whole slices, which the
/// compiler vectorises: testing each point's flags one by one through the
/// list of paths was 4 % of a season's CPU time (issue 24).
fn measured_on_all(measured: &[&Vec<bool>], range: std::ops::Range<usize>) -> u64 {
    match measured {
        [one] => one[range].iter().map(|&m| u64::from(m)).sum(),
        [a, b] => a[range.clone()].iter().zip(&b[range]).map(|(&x, &y)| u64::from(x & y)).sum(),
        _ => range.filter(|&i| measured.iter().all(|m| m[i])).count() as u64,
    }
}

/// Every index of a planned run, from its statistics and the executed plan
/// (`results` indexed by the group plan's series).
pub(super) fn finish_run(
    run: &PlannedRun,
    stats: ProfileStatistics,
    results: &[Vec<Vec<Sums>>],
    spectra: Option<&RunVariances>,
    comfort: Option<&super::comfort::RunComfort>,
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
    let ProfileStatistics { trri, va, gd, mut psd } = stats;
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
        grid.iter().map(|r| measured_on_all(&path_measured, r.clone())).collect()
    };

    let lr: [&Option<PathSeries>; 2] = [&run.left, &run.right];
    let single_path = run.left.is_none() || run.right.is_none();
    let min_valid = settings.min_valid_fraction;
    let iri_of = |path: PathKind, slot: usize| -> Option<f64> {
        let i = run.paths.iter().position(|(k, _)| *k == path)?;
        sims[i].usable(0, slot).map(|s| 1000.0 * s.mean_r())
    };
    let mut localized = settings.continuous.as_ref().map(|c| {
        let cells = |kind: PathKind| run.paths.iter().find(|(k, _)| *k == kind).map(|(_, p)| p.cell_sums(results, run.n_cells));
        let (left, right) = (cells(PathKind::Left), cells(PathKind::Right));
        Box::new(super::localized::localized(left.as_deref(), right.as_deref(), x0, dx, c))
    });
    if let (Some(h), false) = (&settings.hotspots, run.hotspots.is_empty()) {
        let loc = localized.get_or_insert_with(Default::default);
        for (kind, p) in &run.hotspots {
            let per_model = p.sums(results, run.models.len(), run.n_hot_cells).sums;
            let path = if *kind == PathKind::Left { "left" } else { "right" };
            for (e, entry) in fleet.iter().enumerate() {
                let static_load = (1.0 + entry.vehicle.mu) * G;
                loc.areas.extend(super::localized::hot_spots(&per_model[run.model_of[e]], x0, dx, h, static_load, e, path));
            }
        }
    }
    let mut results = RunResult {
        samples: run.samples,
        rmsva_bases_used_m: bases.iter().map(|&k| k as f64 * dx).collect(),
        localized,
        ..Default::default()
    };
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
        // A missing value is named where its index was asked for (the others have no column).
        let asked = settings.indices;
        if r.trri.is_none() && asked.has(IndexKind::Trri) {
            missing.push(MissingIndex::TrriShort);
        }
        if r.trri_td.is_none() && asked.has(IndexKind::TrriTd) {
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
        if r.iso_gd_n0.is_none() && asked.has(IndexKind::Iso8608) {
            missing.push(MissingIndex::Iso8608Short);
        }
        // "ok", or which indices are null and why.
        r.status = if missing.is_empty() { IntervalStatus::Ok } else { IntervalStatus::Partial(missing) };
        for (side, path) in [PathKind::Left, PathKind::Right].into_iter().enumerate() {
            if let Some(spectrum) = psd[side][slot].take() {
                results.spectra.push(PathSpectrum { interval: slot, wheel_path: path, spectrum });
            }
        }
        r.flags = flags.join(",");
        results.intervals.push(r);
    }
    // A run whose median IRI no paved road has: each of its computed
    // intervals says so (the run summary names the likely unit mistake).
    if median_iri(&results.intervals).is_some_and(|m| unit_doubt(m).is_some()) {
        for r in results.intervals.iter_mut().filter(|r| r.status.is_computed()) {
            r.flags = if r.flags.is_empty() { FLAG_UNIT_DOUBT.to_string() } else { format!("{},{FLAG_UNIT_DOUBT}", r.flags) };
        }
    }

    // Responses: every fleet entry on every available path, entry by entry
    // (so that a run's rows for a slice of the fleet are contiguous, and a
    // job that computes a large fleet in slices writes the same order).
    let with_comfort = settings.indices.has(IndexKind::Comfort);
    // Every row at once: grown row by row, the rows were copied at each doubling.
    results.responses.reserve(fleet.len() * results.intervals.len() * run.paths.len());
    for (e, entry) in fleet.iter().enumerate() {
        let w = (1.0 + entry.vehicle.mu) * G;
        for (slot, iv) in results.intervals.iter().enumerate() {
            let computed = iv.status.is_computed();
            for (i, (path, _)) in run.paths.iter().enumerate() {
                let row = match spectra {
                    None => {
                        let s = sims[i].usable(run.model_of[e], slot).filter(|_| computed);
                        let val = |f: &dyn Fn(&Sums) -> f64| s.map(f);
                        let ride = comfort.and_then(|c| c.of(i, e, slot)).filter(|_| s.is_some());
                        let dt = run.dx / entry.speed_m_s();
                        ResponseRow {
                            interval: slot,
                            fleet: e,
                            path: *path,
                            ars_m_per_km: val(&|s| 1000.0 * s.mean_r()),
                            arv_m_s: val(&|s| entry.speed_m_s() * s.mean_r()),
                            stroke_rate_rms_m_s: val(&|s| entry.speed_m_s() * s.rms_r()),
                            accel_rms: val(&|s| s.accel_rms()),
                            accel_wk_rms: ride.map(|c| c.rms()),
                            vdv: ride.map(|c| c.vdv(dt)),
                            accel_peak: val(&|s| s.a_max),
                            dlc: val(&|s| s.load_std() / w),
                            dyn_load_rms_kn: val(&|s| entry.vehicle.ms_kg * s.load_std() / 1000.0),
                            road_stress_factor: val(&|s| s.mean_q4()),
                            status: if s.is_some() { ResponseStatus::Ok } else { ResponseStatus::NoData },
                            flags: if s.is_some_and(|s| s.lift > 0.0) { FLAGS_TIME_LIFT_OFF } else { FLAGS_TIME },
                        }
                    }
                    Some(sp) => {
                        let of = sp.of(i, slot).filter(|_| computed);
                        let m = of.map(|(var, _)| SpectralMetrics::from_variances(&var[e * QUANTITIES..(e + 1) * QUANTITIES]));
                        let val = |f: &dyn Fn(&SpectralMetrics) -> f64| m.as_ref().map(f);
                        let dlc = val(&|m| m.load_std / w);
                        // A Gaussian a_w of σ has E[a⁴] = 3σ⁴: (∫a_w⁴dt)^¼ = (3·T)^¼·σ over the measured time T.
                        let measured_s = of.map(|(_, steps)| steps as f64 * run.dx / entry.speed_m_s());
                        let vdv = m.as_ref().zip(measured_s).filter(|_| with_comfort).map(|(m, t)| (3.0 * t).powf(0.25) * m.accel_wk_rms);
                        let lift_off = dlc.is_some_and(|d| d >= 1.0);
                        ResponseRow {
                            interval: slot,
                            fleet: e,
                            path: *path,
                            ars_m_per_km: val(&|m| 1000.0 * m.mean_r),
                            arv_m_s: val(&|m| entry.speed_m_s() * m.mean_r),
                            stroke_rate_rms_m_s: val(&|m| entry.speed_m_s() * m.rms_r),
                            accel_rms: val(&|m| m.accel_rms),
                            accel_wk_rms: val(&|m| m.accel_wk_rms),
                            vdv,
                            accel_peak: None,
                            dlc,
                            dyn_load_rms_kn: val(&|m| entry.vehicle.ms_kg * m.load_std / 1000.0),
                            road_stress_factor: dlc.map(gaussian_road_stress_factor),
                            // A peak is not a spectral quantity: null, said by the flags, and the row is still `ok`.
                            status: if m.is_some() { ResponseStatus::Ok } else { ResponseStatus::NoData },
                            flags: match (with_comfort, lift_off) {
                                (false, false) => FLAGS_SPECTRAL,
                                (false, true) => FLAGS_SPECTRAL_LIFT_OFF,
                                (true, false) => FLAGS_SPECTRAL_COMFORT,
                                (true, true) => FLAGS_SPECTRAL_COMFORT_LIFT_OFF,
                            },
                        }
                    }
                };
                results.responses.push(row);
            }
        }
    }
    results
}

#[cfg(test)]
mod tests {
    use super::measured_on_all;

    #[test]
    fn measured_points_count_only_where_every_path_is_measured() {
        let a: Vec<bool> = (0..1000).map(|i| i % 3 != 0).collect();
        let b: Vec<bool> = (0..1000).map(|i| i % 5 != 0).collect();
        let c: Vec<bool> = (0..1000).map(|i| i % 7 != 0).collect();
        let by_point = |paths: &[&Vec<bool>], r: std::ops::Range<usize>| r.filter(|&i| paths.iter().all(|m| m[i])).count() as u64;
        for r in [0..1000, 17..18, 5..5, 3..998] {
            for paths in [vec![&a], vec![&a, &b], vec![&a, &b, &c]] {
                assert_eq!(measured_on_all(&paths, r.clone()), by_point(&paths, r.clone()), "{r:?}, {} paths", paths.len());
            }
        }
        assert_eq!(measured_on_all(&[&a, &b], 0..15), 15 - 5 - 3 + 1); // 0 is missing on both: 15 − |{0,3,6,9,12} ∪ {0,5,10}|
    }
}
