//! TRRI, the report's index (SPEC §5.1): the mean wheel-path profile
//! resampled to 6 in, differenced, treated as a 100 Hz time series, its Welch
//! PSD weighted by |H_a|² of the TRRI truck and integrated by Simpson's rule.

use crate::model::{response, Vehicle};
use crate::spectral::{simpson_weights, Detrend, Welch};

/// The report's sample interval, 6 in [m].
pub const DX_REF_M: f64 = crate::profile::units::SIX_INCHES_M;
/// The report's integration time step per profile point [s].
pub const DT_REF_S: f64 = 0.01;
/// Welch segment length [samples] (bins of 100/256 Hz).
pub const NFFT: usize = 256;

/// How the profile was brought to `DX_REF_M`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resampling {
    /// Already at the reference interval: samples used as they are.
    None,
    /// Box average (input finer than the reference interval).
    BoxAverage,
    /// Linear interpolation (input coarser: flagged).
    Interpolated,
}

impl Resampling {
    /// Position of output sample 0 from the series' start [m].
    pub fn first_sample_m(self, dx_ref: f64) -> f64 {
        match self {
            Resampling::None => 0.0,
            _ => 0.5 * dx_ref,
        }
    }
}

/// Resamples a uniform series at `dx` to `dx_ref`. Finer input: exact area
/// average of the piecewise-linear profile over windows
/// `[j·dx_ref, (j+1)·dx_ref)`; coarser input: linear interpolation at the
/// window centres (output sample j at `(j + 0.5)·dx_ref` in both); input
/// already at `dx_ref`: unchanged (a box over two linear pieces would smooth it).
pub fn resample_to_ref(y: &[f64], dx: f64, dx_ref: f64) -> (Vec<f64>, Resampling) {
    if (dx - dx_ref).abs() <= 1e-9 * dx_ref {
        return (y.to_vec(), Resampling::None);
    }
    if y.len() < 2 {
        return (Vec::new(), Resampling::BoxAverage);
    }
    let length = (y.len() - 1) as f64 * dx;
    let m = (length / dx_ref + 1e-9).floor() as usize;
    // The piece holding position x (in metres from y[0]) and how far into it
    // x lies. Positions are never negative, so truncation is the floor (a
    // call to libm's floor per sample on the baseline instruction set).
    let piece = |x: f64| {
        let p = x / dx;
        let i = (p as usize).min(y.len() - 2);
        (i, p - i as f64)
    };
    if dx > dx_ref {
        let at = |x: f64| {
            let (i, t) = piece(x);
            y[i] + t * (y[i + 1] - y[i])
        };
        return ((0..m).map(|j| at((j as f64 + 0.5) * dx_ref)).collect(), Resampling::Interpolated);
    }
    // ∫ of the piecewise-linear profile over a window: the whole pieces it
    // covers (trapezoids) plus its partial ends, summed per window. A running
    // integral of the whole run instead chained every sample's addition to
    // the last (7 % of a season job) and lost digits to the difference of
    // two large sums.
    let partial = |(i, t): (usize, f64)| dx * t * (y[i] + 0.5 * t * (y[i + 1] - y[i]));
    let edges: Vec<(usize, f64)> = (0..=m).map(|j| piece(j as f64 * dx_ref)).collect();
    let mut out = Vec::with_capacity(m);
    box_windows(y, dx, &edges, &mut out);
    // Each edge's partial piece once (a window's right edge is the next one's left).
    let partials: Vec<f64> = edges.iter().map(|&e| partial(e)).collect();
    for (o, p) in out.iter_mut().zip(partials.windows(2)) {
        *o = (*o + p[1] - p[0]) / dx_ref;
    }
    (out, Resampling::BoxAverage)
}

crate::kernel::isa::vectorised_fn! {
/// Per window `[edges[j], edges[j+1])`, the sum of the whole trapezoids
/// `0.5·(y[i] + y[i+1])·dx` it covers, in order from −0.0 (as
/// `Iterator::sum`). Four windows at a time, one a lane, over the
/// trapezoids computed once: a window's chain of additions no longer waits
/// on the last window's, and the loop's length (6 or 7 pieces at 25 mm) is
/// the longest of four, not a branch per window that the predictor missed.
fn box_windows(y: &[f64], dx: f64, edges: &[(usize, f64)], out: &mut Vec<f64>) {
    let m = edges.len() - 1;
    let longest = edges.windows(2).map(|w| w[1].0 - w[0].0).max().unwrap_or(0);
    // Padded so that a lane past its window's end reads within bounds.
    let mut trapezoids: Vec<f64> = y.windows(2).map(|w| 0.5 * (w[0] + w[1]) * dx).collect();
    trapezoids.resize(trapezoids.len() + longest, 0.0);
    let quads = m / 4;
    for q in 0..quads {
        let first: [usize; 4] = std::array::from_fn(|l| edges[4 * q + l].0);
        let pieces: [usize; 4] = std::array::from_fn(|l| edges[4 * q + l + 1].0 - first[l]);
        let mut whole = [-0.0f64; 4];
        for k in 0..pieces.into_iter().max().unwrap_or(0) {
            for l in 0..4 {
                let v = trapezoids[first[l] + k];
                whole[l] = if k < pieces[l] { whole[l] + v } else { whole[l] };
            }
        }
        out.extend_from_slice(&whole);
    }
    for j in 4 * quads..m {
        out.push(trapezoids[edges[j].0..edges[j + 1].0].iter().sum());
    }
}
}

/// Precomputed Simpson-weighted |H_a(f_k)|²·Δf of the TRRI truck.
pub struct TrriWeights {
    weights: Vec<f64>,
    welch: Welch,
    fs: f64,
}

impl TrriWeights {
    pub fn new(dt_ref: f64) -> Self {
        let truck = Vehicle::trri_truck();
        let fs = 1.0 / dt_ref;
        let df = fs / NFFT as f64;
        let simpson = simpson_weights(NFFT / 2 + 1);
        let weights = simpson.iter().enumerate().map(|(k, w)| w * response::accel_gain(&truck, k as f64 * df).powi(2) * df).collect();
        TrriWeights { weights, welch: Welch::new(NFFT), fs }
    }

    /// Runs `f` with this thread's weights for `dt_ref`, computed once per
    /// thread (a vehicle gain per bin and an FFT plan: more work than a run's TRRI).
    pub fn with_cached<R>(dt_ref: f64, f: impl FnOnce(&mut TrriWeights) -> R) -> R {
        thread_local! {
            static CACHE: std::cell::RefCell<Vec<(u64, TrriWeights)>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        CACHE.with_borrow_mut(|cache| {
            let i = match cache.iter().position(|(k, _)| *k == dt_ref.to_bits()) {
                Some(i) => i,
                None => {
                    // A job has one reference time step; keep a few for a process running several jobs.
                    if cache.len() >= 4 {
                        cache.clear();
                    }
                    cache.push((dt_ref.to_bits(), TrriWeights::new(dt_ref)));
                    cache.len() - 1
                }
            };
            f(&mut cache[i].1)
        })
    }

    /// TRRI [m/s²] of the differences `d` of one interval; `None` below
    /// [`NFFT`] samples.
    pub fn trri(&mut self, d: &[f64]) -> Option<f64> {
        let s = self.welch.psd(d, self.fs, Detrend::Mean)?;
        Some(s.iter().zip(&self.weights).map(|(s, w)| s * w).sum::<f64>().sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_average_of_a_line_is_its_value_at_the_window_centre() {
        let y: Vec<f64> = (0..101).map(|i| 2.0 + 0.3 * i as f64 * 0.025).collect();
        let (r, how) = resample_to_ref(&y, 0.025, DX_REF_M);
        assert_eq!(how, Resampling::BoxAverage);
        assert_eq!(r.len(), 16);
        for (j, v) in r.iter().enumerate() {
            let want = 2.0 + 0.3 * (j as f64 + 0.5) * DX_REF_M;
            assert!((v - want).abs() < 1e-12, "{j}: {v} vs {want}");
        }
    }

    #[test]
    fn box_windows_in_lanes_sum_each_window_as_iterator_sum_does() {
        // Regression guard for the four-lane sums: the same bits as one
        // window at a time, over windows of 6 and 7 pieces and a tail.
        let (dx, dx_ref) = (0.025, DX_REF_M);
        let y: Vec<f64> = (0..10_007).map(|i| ((i * 7919) % 1013) as f64 * 1e-4 - 0.05).collect();
        let m = (((y.len() - 1) as f64 * dx / dx_ref) + 1e-9).floor() as usize;
        assert_ne!(m % 4, 0, "a tail of windows");
        let edges: Vec<(usize, f64)> = (0..=m).map(|j| ((j as f64 * dx_ref / dx) as usize, 0.0)).collect();
        let mut lanes = Vec::new();
        box_windows(&y, dx, &edges, &mut lanes);
        for (j, w) in edges.windows(2).enumerate() {
            let one: f64 = (w[0].0..w[1].0).map(|i| 0.5 * (y[i] + y[i + 1]) * dx).sum();
            assert_eq!(lanes[j].to_bits(), one.to_bits(), "window {j}");
        }
    }

    #[test]
    fn a_long_runs_box_average_keeps_its_digits() {
        // Regression: a running integral of the whole run differenced per
        // window lost digits as the integral grew (over 3.9 km at a 10 m
        // offset, errors of 6e-11 m); summed per window they stay near the
        // rounding of the values themselves. Sample and window lengths are
        // powers of two, so that every window edge is exact and only the
        // sums can err.
        let (dx, dx_ref) = (1.0 / 32.0, 5.0 / 32.0);
        let line = |x: f64| 10.0 + 1e-3 * x;
        let y: Vec<f64> = (0..125_001).map(|i| line(i as f64 * dx)).collect();
        let (r, _) = resample_to_ref(&y, dx, dx_ref);
        assert_eq!(r.len(), 25_000);
        let worst = r.iter().enumerate().map(|(j, v)| (v - line((j as f64 + 0.5) * dx_ref)).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-12, "worst error {worst:e} m");
    }

    #[test]
    fn input_at_six_inches_is_used_unchanged() {
        // Regression: a "box average" at dx = dx_ref acted as a [½, ½] smoother.
        let y: Vec<f64> = (0..50).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
        let (r, how) = resample_to_ref(&y, DX_REF_M, DX_REF_M);
        assert_eq!(how, Resampling::None);
        assert_eq!(r, y);
    }

    #[test]
    fn coarse_input_is_interpolated_and_flagged() {
        let y: Vec<f64> = (0..11).map(|i| i as f64).collect();
        let (r, how) = resample_to_ref(&y, 0.25, DX_REF_M);
        assert_eq!(how, Resampling::Interpolated);
        assert!((r[0] - 0.5 * DX_REF_M / 0.25).abs() < 1e-12);
    }
}
