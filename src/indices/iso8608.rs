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
    with_bands(nfft, dx, |bands| {
        // The fit's bins only: the bands end below 2.83 cycles/m.
        let used = bands.last()?.bins.end;
        let psd = with_welch(nfft, |w| w.psd_below(y, 1.0 / dx, Detrend::Linear, used))?;
        let (mut sum, mut count) = (0.0, 0usize);
        for band in bands {
            let psum: f64 = psd[band.bins.clone()].iter().fold(0.0, |s, &g| s + g);
            if psum <= 0.0 {
                continue;
            }
            sum += (psum / band.bins.len() as f64).ln() + band.log_term;
            count += 1;
        }
        if count == 0 && !bands.is_empty() {
            return Some(0.0); // bins in range, all without power: a perfectly smooth profile
        }
        (count > 0).then(|| (sum / count as f64).exp())
    })
}

/// One third-octave band of the fit: its periodogram bins and
/// `2·ln(n_mid/n0)`, n_mid the geometric mean of its bins' frequencies.
struct Band {
    bins: std::ops::Range<usize>,
    log_term: f64,
}

/// The bands with bins of a periodogram of `nfft` points at `dx`, in order
/// (third-octave bands centred on n0·2^(j/3): bin n is in band
/// round(3·log2(n/n0)); only bands lying wholly inside the fit range count).
/// They depend on `nfft` and `dx` alone, so each thread keeps the few a job
/// uses: evaluated per interval, two logarithms per bin were 2.5 % of a
/// season's CPU time (issue 24).
fn bands_of(nfft: usize, dx: f64) -> Vec<Band> {
    let dn = 1.0 / (nfft as f64 * dx);
    let j_min = (3.0 * (N_MIN / N0).log2() + 0.5).ceil() as i32;
    let j_max = (3.0 * (N_MAX / N0).log2() - 0.5).floor() as i32;
    let k_lo = ((N_MIN / dn).floor() as usize).max(1);
    let k_hi = ((N_MAX / dn).ceil() as usize).min(nfft / 2);
    let mut bands: Vec<(i32, Band, f64)> = Vec::new();
    for k in k_lo..=k_hi {
        let n = k as f64 * dn;
        let j = (3.0 * (n / N0).log2()).round() as i32;
        if !(j_min..=j_max).contains(&j) {
            continue;
        }
        match bands.last_mut() {
            Some((last, band, lnsum)) if *last == j => {
                band.bins.end = k + 1;
                *lnsum += n.ln();
            }
            _ => bands.push((j, Band { bins: k..k + 1, log_term: 0.0 }, n.ln())),
        }
    }
    bands
        .into_iter()
        .map(|(_, mut band, lnsum)| {
            let n_mid = (lnsum / band.bins.len() as f64).exp();
            band.log_term = 2.0 * (n_mid / N0).ln();
            band
        })
        .collect()
}

/// Runs `f` on this thread's bands for `nfft` and `dx` ([`bands_of`]).
fn with_bands<R>(nfft: usize, dx: f64, f: impl FnOnce(&[Band]) -> R) -> R {
    use std::cell::RefCell;
    type Kept = Vec<((usize, u64), std::rc::Rc<Vec<Band>>)>;
    thread_local! { static KEPT: RefCell<Kept> = const { RefCell::new(Vec::new()) }; }
    let key = (nfft, dx.to_bits());
    let bands = KEPT.with(|k| {
        let mut k = k.borrow_mut();
        if let Some((_, b)) = k.iter().find(|(kk, _)| *kk == key) {
            return b.clone();
        }
        let b = std::rc::Rc::new(bands_of(nfft, dx));
        if k.len() >= 16 {
            k.remove(0);
        }
        k.push((key, b.clone()));
        b
    });
    f(&bands)
}
