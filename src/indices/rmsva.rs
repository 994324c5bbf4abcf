//! RMSVA and MAVA (Hudson; report eq. 4–5 and program RSTAT):
//! `S_i = (y[i+k] + y[i−k] − 2·y[i]) / b²`, `b = k·dx`.

use crate::profile::SubRun;

/// Default bases [m]: 6 in (the report's programs), 4 ft and 16 ft.
pub const DEFAULT_BASES_M: [f64; 3] = [0.1524, 1.2192, 4.8768];

/// Column-name tags of the default bases.
pub const BASE_TAGS: [&str; 3] = ["6in", "4ft", "16ft"];

/// Samples per base actually used at sample interval `dx`.
pub fn base_samples(base_m: f64, dx: f64) -> usize {
    ((base_m / dx).round() as usize).max(1)
}

/// Per-slot sums for RMSVA/MAVA.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct VaSums {
    pub n: u64,
    pub s2: f64,
    pub s_abs: f64,
}

impl VaSums {
    pub fn rmsva(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.s2 / self.n as f64).sqrt())
    }
    pub fn mava(&self) -> Option<f64> {
        (self.n > 0).then(|| self.s_abs / self.n as f64)
    }
}

/// Accumulates S_i for every point whose ±k neighbours lie in the same
/// sub-run, into the slot of the point's station (`ranges` from
/// [`Locator::index_ranges`](super::intervals::Locator::index_ranges) over the grid points).
pub fn accumulate(y: &[f64], dx: f64, sub_runs: &[SubRun], k: usize, ranges: &[std::ops::Range<usize>], out: &mut [VaSums]) {
    let b2 = (k as f64 * dx).powi(2);
    for r in sub_runs.iter().filter(|r| r.len() > 2 * k) {
        for (slot, range) in ranges.iter().enumerate() {
            let (lo, hi) = (range.start.max(r.start + k), range.end.min(r.end - k));
            if hi <= lo {
                continue;
            }
            // Second differences, summed in 4 independent f64 lanes (vectorisable),
            // scaled by the base once at the end.
            let (mut sq, mut ab) = ([0.0f64; 4], [0.0f64; 4]);
            let (ahead, here, behind) = (&y[lo + k..hi + k], &y[lo..hi], &y[lo - k..hi - k]);
            let n = hi - lo;
            for c in 0..n / 4 {
                for l in 0..4 {
                    let i = 4 * c + l;
                    let d = ahead[i] + behind[i] - 2.0 * here[i];
                    sq[l] += d * d;
                    ab[l] += d.abs();
                }
            }
            for i in n / 4 * 4..n {
                let d = ahead[i] + behind[i] - 2.0 * here[i];
                sq[0] += d * d;
                ab[0] += d.abs();
            }
            let o = &mut out[slot];
            o.n += n as u64;
            o.s2 += sq.iter().sum::<f64>() / (b2 * b2);
            o.s_abs += ab.iter().sum::<f64>() / b2;
        }
    }
}
