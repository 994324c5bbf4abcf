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
            // Second differences, summed in 4 independent f64 lanes (one
            // vector each), scaled by the base once at the end.
            let (ahead, here, behind) = (&y[lo + k..hi + k], &y[lo..hi], &y[lo - k..hi - k]);
            let n = hi - lo;
            let (mut sq, mut ab) = quad_sums(ahead, here, behind);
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

/// Per lane l, Σd² and Σ|d| over the points 4c + l (in order of c) of
/// the whole quads, `d = ahead + behind − 2·here`.
fn quad_sums(ahead: &[f64], here: &[f64], behind: &[f64]) -> ([f64; 4], [f64; 4]) {
    #[cfg(target_arch = "x86_64")]
    if crate::kernel::isa::vector_loops() {
        // SAFETY: `vector_loops` holds only where the CPU reports AVX2.
        return unsafe { quad_sums_avx2(ahead, here, behind) };
    }
    quad_sums_portable(ahead, here, behind)
}

/// [`quad_sums`] on any instruction set.
fn quad_sums_portable(ahead: &[f64], here: &[f64], behind: &[f64]) -> ([f64; 4], [f64; 4]) {
    let (mut sq, mut ab) = ([0.0f64; 4], [0.0f64; 4]);
    for ((a, h), b) in ahead.chunks_exact(4).zip(here.chunks_exact(4)).zip(behind.chunks_exact(4)) {
        for l in 0..4 {
            let d = a[l] + b[l] - 2.0 * h[l];
            sq[l] += d * d;
            ab[l] += d.abs();
        }
    }
    (sq, ab)
}

/// [`quad_sums`] with one AVX2 vector per sum, the same operations in the
/// same order, so the same bits (compiled for AVX2, the loop above pairs
/// each lane's two sums in a vector instead).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn quad_sums_avx2(ahead: &[f64], here: &[f64], behind: &[f64]) -> ([f64; 4], [f64; 4]) {
    use std::arch::x86_64::*;
    let n = here.len() / 4 * 4;
    assert!(ahead.len() >= n && behind.len() >= n);
    let (mut sq, mut ab) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let (two, magnitude) = (_mm256_set1_pd(2.0), _mm256_castsi256_pd(_mm256_set1_epi64x(i64::MAX)));
    for i in (0..n).step_by(4) {
        // SAFETY: i + 4 ≤ n, within all three slices (asserted above).
        let (a, h, b) = unsafe {
            (_mm256_loadu_pd(ahead.as_ptr().add(i)), _mm256_loadu_pd(here.as_ptr().add(i)), _mm256_loadu_pd(behind.as_ptr().add(i)))
        };
        let d = _mm256_sub_pd(_mm256_add_pd(a, b), _mm256_mul_pd(two, h));
        sq = _mm256_add_pd(sq, _mm256_mul_pd(d, d));
        ab = _mm256_add_pd(ab, _mm256_and_pd(d, magnitude));
    }
    let (mut s, mut a) = ([0.0f64; 4], [0.0f64; 4]);
    // SAFETY: each array holds 4 f64.
    unsafe {
        _mm256_storeu_pd(s.as_mut_ptr(), sq);
        _mm256_storeu_pd(a.as_mut_ptr(), ab);
    }
    (s, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::print_stderr)] // says that the comparison was skipped, and why
    fn the_vector_build_of_the_lane_sums_gives_the_portable_loops_bits() {
        if !crate::kernel::isa::vector_loops() {
            eprintln!("SKIPPED the_vector_build_of_the_lane_sums_gives_the_portable_loops_bits: no AVX2 build dispatched on this CPU");
            return;
        }
        // A rough profile with a trend and steps: sums over 10⁴ points, 3 offsets of the base.
        let y: Vec<f64> =
            (0..10_007).map(|i| (i as f64 * 0.37).sin() * 1e-3 + i as f64 * 2e-5 + if i % 97 < 3 { 4e-3 } else { 0.0 }).collect();
        for k in [1, 6, 49] {
            let (ahead, here, behind) = (&y[2 * k..], &y[k..y.len() - k], &y[..y.len() - 2 * k]);
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `vector_loops` holds only where the CPU reports AVX2.
            let vector = unsafe { quad_sums_avx2(ahead, here, behind) };
            #[cfg(not(target_arch = "x86_64"))]
            let vector = quad_sums(ahead, here, behind);
            let portable = quad_sums_portable(ahead, here, behind);
            assert_eq!(vector, portable, "base of {k} samples");
            assert!(portable.0.iter().all(|&s| s > 0.0), "the sums are not empty");
        }
    }
}
