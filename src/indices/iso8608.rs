//! ISO 8608 road class from the displacement PSD of an interval: Gd(n) over
//! 0.011–2.83 cycles/m, averaged in third-octave bands, fitted as
//! `Gd(n0)·(n/n0)⁻²` (n0 = 0.1 cycles/m) by least squares in log space with
//! the exponent fixed at 2.

use crate::spectral::plans::with_welch;
use crate::spectral::Detrend;

pub const N0: f64 = 0.1;
pub const N_MIN: f64 = 0.011;
pub const N_MAX: f64 = 2.83;

/// Class limits on Gd(n0) [10⁻⁶ m³]: A < 32 ≤ B < 128 … ≤ H.
const LIMITS: [f64; 7] = [32.0, 128.0, 512.0, 2048.0, 8192.0, 32768.0, 131072.0];
const CLASSES: [&str; 8] = ["A", "B", "C", "D", "E", "F", "G", "H"];

/// Class letter for Gd(n0) in m³.
///
/// ```
/// assert_eq!(trri::indices::iso8608::class(256e-6), "C");
/// assert_eq!(trri::indices::iso8608::class(1e-6), "A");
/// assert_eq!(trri::indices::iso8608::class(1.0), "H");
/// ```
pub fn class(gd_n0: f64) -> &'static str {
    let g = gd_n0 * 1e6;
    CLASSES[LIMITS.iter().take_while(|&&l| g >= l).count()]
}

/// Estimates Gd(n0) [m³] of a contiguous uniform elevation series. Segment
/// length: the largest power of two that fits (at most 2¹⁶). `None` when the
/// series resolves no band of the fit range.
pub fn gd_n0(y: &[f64], dx: f64) -> Option<f64> {
    if y.len() < 64 {
        return None;
    }
    let nfft = (1usize << (usize::BITS - 1 - y.len().leading_zeros())).min(1 << 16);
    let psd = with_welch(nfft, |w| w.psd(y, 1.0 / dx, Detrend::Linear))?;
    let dn = 1.0 / (nfft as f64 * dx);
    // Third-octave bands centred on n0·2^(j/3): bin n is in band round(3·log2(n/n0)).
    // Only bands lying wholly inside the fit range count.
    let j_min = (3.0 * (N_MIN / N0).log2() + 0.5).ceil() as i32;
    let j_max = (3.0 * (N_MAX / N0).log2() - 0.5).floor() as i32;
    let bands = (j_max - j_min + 1) as usize;
    let (mut psum, mut lnsum, mut nb) = (vec![0.0; bands], vec![0.0; bands], vec![0usize; bands]);
    let k_lo = ((N_MIN / dn).floor() as usize).max(1);
    let k_hi = ((N_MAX / dn).ceil() as usize).min(psd.len() - 1);
    for (k, &g) in psd.iter().enumerate().take(k_hi + 1).skip(k_lo) {
        let n = k as f64 * dn;
        let j = (3.0 * (n / N0).log2()).round() as i32;
        if (j_min..=j_max).contains(&j) {
            let b = (j - j_min) as usize;
            psum[b] += g;
            lnsum[b] += n.ln();
            nb[b] += 1;
        }
    }
    let (mut sum, mut count) = (0.0, 0usize);
    for b in 0..bands {
        if nb[b] == 0 || psum[b] <= 0.0 {
            continue;
        }
        let n_mid = (lnsum[b] / nb[b] as f64).exp();
        sum += (psum[b] / nb[b] as f64).ln() + 2.0 * (n_mid / N0).ln();
        count += 1;
    }
    if count == 0 && nb.iter().any(|&n| n > 0) {
        return Some(0.0); // bins in range, all without power: a perfectly smooth profile
    }
    (count > 0).then(|| (sum / count as f64).exp())
}
