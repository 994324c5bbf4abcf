//! The spectral fleet method (SPEC §6) for a group of planned runs: each
//! run's slope spectra per path and interval, and every fleet entry's
//! response variances as one matrix product on the backend.

use super::intervals::Locator;
use super::plan::PlannedRun;
use super::results::PathKind;
use super::settings::Settings;
use crate::engine::{Backend, EngineError};
use crate::kernel::layout::SpectralParams;
use crate::model::FleetEntry;
use crate::profile::kernel_slopes;
use crate::profile::path::{mean_grade, PathSeries};
use crate::profile::SubRun;
use crate::spectral::fleet::{FrequencyGrid, NodePower, ResponseWeights, QUANTITIES};

/// One run's slope spectra: per (path, slot) with measured steps, a row of node powers.
pub(super) struct RunSpectra {
    dx: f64,
    /// `row_of[path · n_slots + slot]`: the row in `power`, if any.
    row_of: Vec<Option<usize>>,
    n_slots: usize,
    /// `rows × nodes`, row-major.
    power: Vec<f32>,
    /// Per row, the slope steps its pieces hold (the interval's measured time is `samples·dx/v`).
    samples: Vec<usize>,
}

/// Node powers of a planned run's kernel slope series, per path and slot:
/// every measured piece of an interval counts by its length (steps
/// attributed as the time method attributes them, SPEC §3).
pub(super) fn run_spectra(run: &PlannedRun, node_ratio: f64, settings: &Settings) -> RunSpectra {
    let dx = run.dx;
    let grid = FrequencyGrid::new(dx, node_ratio);
    let n_slots = run.intervals.len();
    let loc = Locator::new(&run.intervals);
    let mut out = RunSpectra { dx, row_of: vec![None; run.paths.len() * n_slots], n_slots, power: Vec::new(), samples: Vec::new() };
    let series_of = |kind: &PathKind| match kind {
        PathKind::Left => run.left.as_ref(),
        PathKind::Right => run.right.as_ref(),
        PathKind::Mean => run.mean.as_ref(),
    };
    let slopes = |p: &PathSeries, r: &SubRun| {
        let y = &p.y[r.start..r.end];
        let (series, ibase) = kernel_slopes(y, dx, settings.enveloping_base_m, mean_grade(y, dx));
        (series, run.x0 + (r.start as f64 + ibase as f64 / 2.0) * dx)
    };
    let mut per_path: Vec<Vec<NodePower<'_>>> =
        run.paths.iter().map(|_| (0..n_slots).map(|_| NodePower::new(&grid, dx)).collect()).collect();
    let kinds: Vec<PathKind> = run.paths.iter().map(|(kind, _)| *kind).collect();
    match (kinds.as_slice(), run.left.as_ref(), run.right.as_ref(), run.mean.as_ref()) {
        // Both wheel paths and their mean over the same measured steps: one
        // complex transform per piece for all three (NodePower::add_pair).
        // (A mean left unformed is that of two paths with no dropouts: plan_run's `mean_from_pair`.)
        ([PathKind::Left, PathKind::Right, PathKind::Mean], Some(l), Some(r), m)
            if l.drop.measured == r.drop.measured
                && l.drop.sub_runs == r.drop.sub_runs
                && m.is_none_or(|m| m.drop.sub_runs == l.drop.sub_runs) =>
        {
            let [left, right, mean] = per_path.as_mut_slice() else { unreachable!("three paths") };
            for sub in &l.drop.sub_runs {
                let ((sl, first), (sr, _)) = (slopes(l, sub), slopes(r, sub));
                for (slot, range) in loc.index_ranges(sl.len(), first, dx).into_iter().enumerate() {
                    NodePower::add_pair([&mut left[slot], &mut right[slot], &mut mean[slot]], &sl[range.clone()], &sr[range]);
                }
            }
        }
        _ => {
            for (kind, per_slot) in kinds.iter().zip(per_path.iter_mut()) {
                let Some(p) = series_of(kind) else {
                    debug_assert!(*kind != PathKind::Mean, "an unformed mean path is one whose spectra come from its wheel paths'");
                    continue;
                };
                for sub in &p.drop.sub_runs {
                    let (series, first) = slopes(p, sub);
                    for (slot, range) in loc.index_ranges(series.len(), first, dx).into_iter().enumerate() {
                        per_slot[slot].add(&series[range]);
                    }
                }
            }
        }
    }
    out.power.reserve(per_path.len() * n_slots * grid.len());
    for (i, per_slot) in per_path.into_iter().enumerate() {
        for (slot, bp) in per_slot.into_iter().enumerate() {
            let samples = bp.samples();
            if let Some(power) = bp.finish() {
                out.samples.push(samples);
                out.row_of[i * n_slots + slot] = Some(out.power.len() / grid.len());
                out.power.extend(power.iter().map(|&v| v as f32));
            }
        }
    }
    out
}

/// Computes the weights of `fleet` at sample interval `dx` [m] into the
/// process's cache, where [`spectral_variances`] finds them: what a job can do
/// before its first run is read.
pub fn prepare_weights(dx: f64, fleet: &[FleetEntry]) {
    let grid = FrequencyGrid::new(dx, crate::spectral::fleet::node_ratio(fleet));
    ResponseWeights::cached(&grid, dx, fleet);
}

/// One run's response variances (spectral method): per (path, slot) row,
/// fleet entries × [`QUANTITIES`] values.
pub(super) struct RunVariances {
    row_of: Vec<Option<usize>>,
    n_slots: usize,
    cols: usize,
    var: Vec<f32>,
    samples: Vec<usize>,
}

impl RunVariances {
    /// The variances of (`path`, `slot`) and the slope steps behind them.
    pub(super) fn of(&self, path: usize, slot: usize) -> Option<(&[f32], usize)> {
        self.row_of[path * self.n_slots + slot].map(|r| (&self.var[r * self.cols..(r + 1) * self.cols], self.samples[r]))
    }
}

/// The response variances of every run's spectra: one matrix product per
/// sample interval in the group, on `backend`.
pub(super) fn spectral_variances(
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
            out[k] = Some(RunVariances {
                row_of: s.row_of,
                n_slots: s.n_slots,
                cols,
                var: var[row * cols..(row + n) * cols].to_vec(),
                samples: s.samples,
            });
            row += n;
        }
    }
    Ok(out.into_iter().map(|v| v.expect("every run has a sample interval")).collect())
}
