//! Spectral estimation: Welch's averaged periodogram and Simpson weights;
//! the spectral fleet method in [`fleet`].

pub mod fleet;
pub mod gains;
pub mod plans;

use rustfft::{num_complex::Complex, FftPlanner};

/// What to remove from each Welch segment before windowing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detrend {
    Mean,
    Linear,
}

/// One-sided PSD by Welch's method with a Hann window and 50 % overlap.
///
/// `fs` is the sample rate (1/s for time series, 1/dx for spatial series);
/// the result has `nfft/2 + 1` bins at `k·fs/nfft`, in units² per unit of
/// `fs`, scaled so that `Σ S_k·Δf` equals the mean windowed power (≈ the
/// variance of a stationary signal). `None` when `x` is shorter than `nfft`.
///
/// ```
/// // White noise of variance 1 has a flat one-sided PSD of 2/fs.
/// let x: Vec<f64> = (0..4096).map(|i| if i % 2 == 0 { 1.0 } else { -1.0 }).collect();
/// let s = trri::spectral::welch(&x, 256, 100.0, trri::spectral::Detrend::Mean).unwrap();
/// let power: f64 = s.iter().sum::<f64>() * 100.0 / 256.0;
/// assert!((power - 1.0).abs() < 1e-9);
/// ```
pub fn welch(x: &[f64], nfft: usize, fs: f64, detrend: Detrend) -> Option<Vec<f64>> {
    let mut w = Welch::new(nfft);
    w.psd(x, fs, detrend)
}

/// Reusable Welch estimator (FFT plan and buffers).
pub struct Welch {
    nfft: usize,
    fft: std::sync::Arc<dyn rustfft::Fft<f64>>,
    window: Vec<f64>,
    /// Σ window² (the PSD's scale), summed once here rather than per estimate.
    window_power: f64,
    buf: Vec<Complex<f64>>,
    scratch: Vec<Complex<f64>>,
}

impl Welch {
    pub fn new(nfft: usize) -> Self {
        let fft = FftPlanner::new().plan_fft_forward(nfft);
        // Periodic Hann (the usual choice for Welch: exact 50 % overlap-add).
        let window: Vec<f64> = (0..nfft).map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / nfft as f64).cos()).collect();
        let window_power = window.iter().map(|w| w * w).sum();
        let scratch = vec![Complex::default(); fft.get_inplace_scratch_len()];
        Welch { nfft, fft, window, window_power, buf: vec![Complex::default(); nfft], scratch }
    }

    pub fn nfft(&self) -> usize {
        self.nfft
    }

    /// See [`welch`].
    pub fn psd(&mut self, x: &[f64], fs: f64, detrend: Detrend) -> Option<Vec<f64>> {
        welch_psd(self, x, fs, detrend, usize::MAX)
    }

    /// [`Self::psd`]'s first `bins` bins only (the same values): an
    /// estimate that uses the low bins alone skips summing the others
    /// (ISO 8608's fit stops at 2.83 cycles/m, a seventh of the bins at 25 mm).
    ///
    /// ```
    /// let x: Vec<f64> = (0..4096).map(|i| ((i * i) % 17) as f64).collect();
    /// let mut w = trri::spectral::Welch::new(512);
    /// let all = w.psd(&x, 40.0, trri::spectral::Detrend::Linear).unwrap();
    /// let low = w.psd_below(&x, 40.0, trri::spectral::Detrend::Linear, 37).unwrap();
    /// assert_eq!(low.len(), 37);
    /// assert_eq!(low[..], all[..37]);
    /// ```
    pub fn psd_below(&mut self, x: &[f64], fs: f64, detrend: Detrend, bins: usize) -> Option<Vec<f64>> {
        welch_psd(self, x, fs, detrend, bins)
    }
}

crate::kernel::isa::vectorised_fn! {
/// [`Welch::psd`]: the segments' trends, windowing and bin sums over
/// samples, for the first `keep` bins.
fn welch_psd(est: &mut Welch, x: &[f64], fs: f64, detrend: Detrend, keep: usize) -> Option<Vec<f64>> {
    let n = est.nfft;
    if x.len() < n || n < 2 {
        return None;
    }
    let step = n / 2;
    let bins = (n / 2 + 1).min(keep.max(1));
    let mut acc = vec![0.0; bins];
    let mut count = 0usize;
    let w2 = est.window_power;
    // Two real segments per complex FFT (z = x + i·y): X_k = (Z_k + Z*_{N−k})/2,
    // Y_k = (Z_k − Z*_{N−k})/2i, so |X_k|² + |Y_k|² = (|Z_k + Z*_{N−k}|² + |Z_k − Z*_{N−k}|²)/4.
    let starts: Vec<usize> = (0..).map(|i| i * step).take_while(|s| s + n <= x.len()).collect();
    for pair in starts.chunks(2) {
        let a = &x[pair[0]..pair[0] + n];
        let (a0, a1) = trend(a, detrend);
        let w = &est.window;
        if let [_, second] = *pair {
            let b = &x[second..second + n];
            let (b0, b1) = trend(b, detrend);
            detrended_windowed(&mut est.buf, w, a, (a0, a1), Some((b, (b0, b1))));
        } else {
            detrended_windowed(&mut est.buf, w, a, (a0, a1), None);
        }
        est.fft.process_with_scratch(&mut est.buf, &mut est.scratch);
        if let [_, _] = *pair {
            let both = |zk: Complex<f64>, zn: Complex<f64>| 0.5 * ((zk + zn).norm_sqr() + (zk - zn).norm_sqr()) / 2.0;
            // Bin 0 pairs with itself; bin k ≥ 1 with N − k (no division per bin).
            acc[0] += both(est.buf[0], est.buf[0].conj());
            // Bins 1..bins against N−1 down to N+1−bins: a reversed slice, which vectorises.
            let (low, high) = (&est.buf[1..bins], &est.buf[n + 1 - bins..]);
            for ((s, &zk), &zn) in acc[1..].iter_mut().zip(low).zip(high.iter().rev()) {
                *s += both(zk, zn.conj());
            }
        } else {
            for (s, z) in acc.iter_mut().zip(&est.buf) {
                *s += z.norm_sqr();
            }
        }
        count += pair.len();
    }
    let scale = 1.0 / (fs * w2 * count as f64);
    for (k, s) in acc.iter_mut().enumerate() {
        let one_sided = if k == 0 || (n.is_multiple_of(2) && k == n / 2) { 1.0 } else { 2.0 };
        *s *= one_sided * scale;
    }
    Some(acc)
}
}

/// Fills `buf` with segment `a` less its trend `(offset, slope per sample)`,
/// windowed by `w`, as the real parts, and segment `b` so (or zero) as the
/// imaginary parts. The sample index is a float, exact below 2⁵³, in four
/// lanes stepped by four: one index stepped by one held each sample for an
/// addition's latency, and kept the loop scalar (the same values either way).
#[inline(always)]
fn detrended_windowed(buf: &mut [Complex<f64>], w: &[f64], a: &[f64], trend_a: (f64, f64), b: Option<(&[f64], (f64, f64))>) {
    match b {
        Some((b, trend_b)) => fill_lanes(buf, w, a, trend_a, |i, t| (b[i] - trend_b.0 - trend_b.1 * t) * w[i]),
        None => fill_lanes(buf, w, a, trend_a, |_, _| 0.0),
    }
}

#[inline(always)]
fn fill_lanes(buf: &mut [Complex<f64>], w: &[f64], a: &[f64], (a0, a1): (f64, f64), im: impl Fn(usize, f64) -> f64) {
    let (n, mut t) = (buf.len(), [0.0, 1.0, 2.0, 3.0]);
    let (w, a) = (&w[..n], &a[..n]);
    let whole = n - n % 4;
    for i in (0..whole).step_by(4) {
        for l in 0..4 {
            buf[i + l] = Complex::new((a[i + l] - a0 - a1 * t[l]) * w[i + l], im(i + l, t[l]));
            t[l] += 4.0;
        }
    }
    for (i, l) in (whole..n).zip(0..) {
        buf[i] = Complex::new((a[i] - a0 - a1 * t[l]) * w[i], im(i, t[l]));
    }
}

/// Offset and slope (per sample) removed from a segment, in one pass: the
/// sums in 4 independent lanes (a single chain of additions held each
/// sample for an addition's latency, twice per sample at 50 % overlap).
#[inline(always)]
fn trend(seg: &[f64], detrend: Detrend) -> (f64, f64) {
    let n = seg.len() as f64;
    let (mut lv, mut liv) = ([0.0f64; 4], [0.0f64; 4]);
    let quads = seg.chunks_exact(4);
    let tail = quads.remainder();
    // Sample indices as floats, stepped exactly (integers below 2⁵³).
    let mut idx = [0.0, 1.0, 2.0, 3.0];
    for q in quads {
        for l in 0..4 {
            lv[l] += q[l];
            liv[l] += idx[l] * q[l];
            idx[l] += 4.0;
        }
    }
    let first_tail = seg.len() - tail.len();
    for (i, &v) in tail.iter().enumerate() {
        lv[0] += v;
        liv[0] += (first_tail + i) as f64 * v;
    }
    let (sv, siv) = ((lv[0] + lv[1]) + (lv[2] + lv[3]), (liv[0] + liv[1]) + (liv[2] + liv[3]));
    let mean = sv / n;
    match detrend {
        Detrend::Mean => (mean, 0.0),
        Detrend::Linear => {
            // Least squares about the centre tm: b = Σ(i − tm)(v − mean) / Σ(i − tm)².
            let tm = (n - 1.0) / 2.0;
            let b = (siv - tm * sv) / (n * (n * n - 1.0) / 12.0);
            (mean - b * tm, b)
        }
    }
}

/// Composite Simpson's 1/3 weights (1, 4, 2, …, 4, 1)/3 for an odd number of
/// points; multiply by the spacing.
///
/// ```
/// let w = trri::spectral::simpson_weights(5);
/// assert_eq!(w, vec![1.0 / 3.0, 4.0 / 3.0, 2.0 / 3.0, 4.0 / 3.0, 1.0 / 3.0]);
/// ```
pub fn simpson_weights(n: usize) -> Vec<f64> {
    assert!(n >= 3 && n % 2 == 1, "Simpson's rule needs an odd number of points >= 3");
    (0..n)
        .map(|k| {
            if k == 0 || k == n - 1 {
                1.0 / 3.0
            } else if k % 2 == 1 {
                4.0 / 3.0
            } else {
                2.0 / 3.0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sinusoid_power_lands_in_its_bin() {
        // A bin-centred sinusoid of amplitude 1 has power 1/2.
        let fs = 100.0;
        let x: Vec<f64> = (0..2560).map(|i| (2.0 * std::f64::consts::PI * 12.5 * i as f64 / fs).sin()).collect();
        let s = welch(&x, 256, fs, Detrend::Mean).unwrap();
        let total: f64 = s.iter().sum::<f64>() * fs / 256.0;
        assert!((total - 0.5).abs() < 1e-3, "{total}");
        let peak = s.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
        assert_eq!(peak, 32);
    }

    #[test]
    fn linear_detrend_removes_a_ramp() {
        let x: Vec<f64> = (0..512).map(|i| 3.0 + 0.01 * i as f64).collect();
        let s = welch(&x, 256, 1.0, Detrend::Linear).unwrap();
        assert!(s.iter().all(|v| *v < 1e-20));
    }
}
