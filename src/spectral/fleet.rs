//! The spectral fleet method (SPEC §6): per interval and wheel path, the
//! periodogram of the kernel's own slope series, its power shared between
//! frequency nodes; per vehicle at a speed, the squared gain of the §3
//! recursion itself, averaged over each node's share; every response
//! variance is then one matrix product (interval-paths × nodes · nodes ×
//! variant-quantities, [`crate::kernel::spectral_response`]).
//!
//! The gain is that of the discrete recursion `z_n = ST·z_{n−1} + PR·s_n`,
//! not of the continuous model, so a profile's sampling and the
//! piecewise-linear input are the time method's exactly; what differs is
//! only what a spectrum cannot hold (see the README's "Spectral method").

use rustfft::num_complex::Complex;

use super::gains::{Modes, Phasors, MODAL_QUANTITIES};
pub use super::plans::{transform_len, LADDER};
use crate::model::{Discrete, FleetEntry};

/// Widest ratio of neighbouring frequency nodes: 10 % steps, narrow enough
/// that a road's slope spectrum is flat over one, few enough (≈ 64 nodes at
/// dx = 0.25 m) that the matrix product stays far cheaper than simulating.
/// A fleet with a sharper resonance gets closer nodes ([`node_ratio`]).
pub const MAX_NODE_RATIO: f64 = 1.1;

/// Smallest node ratio (≈ 300 nodes at dx = 0.25 m).
pub const MIN_NODE_RATIO: f64 = 1.02;

/// Points per step between nodes at which gains are averaged.
const GAIN_POINTS: usize = 16;

/// The lowest node above zero [cycles/m] (200 m wavelength): below it no
/// vehicle at a road speed responds (every gain vanishes at zero frequency).
pub const LOWEST_NODE: f64 = 0.005;

/// Response quantities per variant, in column order.
pub const QUANTITIES: usize = 4;
/// Column of the sprung-mass acceleration `a_s = v·z2` [m/s²].
pub const Q_ACCEL: usize = 0;
/// Column of the dynamic tyre load per unit sprung mass `f = v·(z2 + mu·z4)` [m/s²].
pub const Q_LOAD: usize = 1;
/// Column of the suspension slope `z3 − z1` (rectified: ARS) [m/m].
pub const Q_SLOPE: usize = 2;
/// Column of the sprung-mass acceleration weighted by ISO 2631-1's Wk [m/s²].
pub const Q_ACCEL_WK: usize = 3;

/// The mean of `|x|` for a zero-mean Gaussian `x` of unit standard deviation: sqrt(2/π).
pub const GAUSSIAN_MEAN_ABS: f64 = 0.797_884_560_802_865_4;

/// The node ratio for a fleet: 1 + the smallest damping ratio of its body
/// and wheel modes, within [`MIN_NODE_RATIO`, `MAX_NODE_RATIO`]. A step
/// between nodes is then no wider than half the sharpest resonance's
/// half-power width (2ζ). (A resonance narrower than that, ζ ≈ 0.03 of
/// `todd_truck`, responds to a few periodogram bins whose power scatters:
/// see the README's "Fleets at scale" for what that does.)
///
/// ```
/// use trri::model::{FleetEntry, Vehicle};
/// use trri::spectral::fleet::node_ratio;
/// let truck = FleetEntry { vehicle: Vehicle::preset("quarter_truck").unwrap(), speed_kmh: 80.0 };
/// assert_eq!(node_ratio(&[truck.clone()]), 1.1);
/// let todd = FleetEntry { vehicle: Vehicle::preset("todd_truck").unwrap(), speed_kmh: 80.0 };
/// assert!((node_ratio(&[truck, todd]) - 1.0295).abs() < 1e-3);
/// ```
pub fn node_ratio(fleet: &[FleetEntry]) -> f64 {
    let zeta = fleet
        .iter()
        .map(|e| {
            let v = &e.vehicle;
            // Body on the series spring k1·k2/(k1 + k2); wheel on k1 + k2 with mass ratio mu.
            let body = v.c / (2.0 * (v.k1 * v.k2 / (v.k1 + v.k2)).sqrt());
            let wheel = v.c / (2.0 * v.mu * ((v.k1 + v.k2) / v.mu).sqrt());
            body.min(wheel)
        })
        .fold(f64::INFINITY, f64::min);
    (1.0 + zeta).clamp(MIN_NODE_RATIO, MAX_NODE_RATIO)
}

/// Frequency nodes of a profile sampled at `dx`, from 0 to the Nyquist
/// frequency 1/(2·dx): 0, [`LOWEST_NODE`], then geometric steps of
/// `ratio`, and Nyquist. A spectrum is carried as its power shared between
/// the two nodes around each frequency (linear "hat" functions), so a gain
/// that varies smoothly between nodes is weighed at each bin's own
/// frequency, to second order.
///
/// ```
/// use trri::spectral::fleet::FrequencyGrid;
/// let g = FrequencyGrid::new(0.25, 1.1);
/// assert_eq!(g.nodes()[0], 0.0);
/// assert_eq!(*g.nodes().last().unwrap(), 2.0); // Nyquist at 0.25 m
/// assert_eq!(g.locate(0.0025), (0, 0.5));
/// let (j, t) = g.locate(2.0);
/// assert_eq!((j, t), (g.len() - 2, 1.0));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FrequencyGrid {
    nodes: Vec<f64>,
    ratio: f64,
}

impl FrequencyGrid {
    pub fn new(dx: f64, ratio: f64) -> Self {
        assert!(ratio > 1.0, "FrequencyGrid: the ratio of nodes must exceed 1");
        let nyquist = 0.5 / dx;
        let mut nodes = vec![0.0];
        let mut e = LOWEST_NODE;
        // The last step ends at Nyquist; one shorter than a fifth of a step joins its neighbour.
        while e < nyquist / ratio.powf(0.2) {
            nodes.push(e);
            e *= ratio;
        }
        nodes.push(nyquist);
        FrequencyGrid { nodes, ratio }
    }

    /// The nodes [cycles/m].
    pub fn nodes(&self) -> &[f64] {
        &self.nodes
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The frequencies [cycles/m] at which [`Self::node_means`] evaluates,
    /// in its order: [`GAIN_POINTS`] midpoints per step between nodes.
    pub fn gain_points(&self) -> impl Iterator<Item = f64> + '_ {
        self.nodes.windows(2).flat_map(|w| (0..GAIN_POINTS).map(move |i| w[0] + (i as f64 + 0.5) / GAIN_POINTS as f64 * (w[1] - w[0])))
    }

    /// Per node, the mean of `f` weighted by the node's hat function: a
    /// flat spectrum's power at node j times this mean is its exact share of
    /// `∫ f·G dn`, so that no resonance between nodes is lost, and a smooth
    /// `f` is weighed at each frequency to second order. `f(k, n)` gets the
    /// k-th of [`Self::gain_points`] and its frequency.
    pub fn node_means<const Q: usize>(&self, f: impl Fn(usize, f64) -> [f64; Q]) -> Vec<[f64; Q]> {
        let mut num = vec![[0.0; Q]; self.len()];
        let mut den = vec![0.0; self.len()];
        for j in 0..self.len() - 1 {
            let (a, b) = (self.nodes[j], self.nodes[j + 1]);
            for i in 0..GAIN_POINTS {
                let t = (i as f64 + 0.5) / GAIN_POINTS as f64;
                let (n, dn) = (a + t * (b - a), (b - a) / GAIN_POINTS as f64);
                let v = f(j * GAIN_POINTS + i, n);
                for (node, share) in [(j, 1.0 - t), (j + 1, t)] {
                    den[node] += share * dn;
                    for q in 0..Q {
                        num[node][q] += share * dn * v[q];
                    }
                }
            }
        }
        num.iter().zip(&den).map(|(n, &d)| n.map(|x| x / d)).collect()
    }

    /// The step `[nodes[j], nodes[j+1]]` holding `n` [cycles/m] (clamped to
    /// the grid) and the share `t` of its power that goes to node `j + 1`.
    pub fn locate(&self, n: f64) -> (usize, f64) {
        let last = self.nodes.len() - 2;
        if n <= LOWEST_NODE {
            return (0, (n / LOWEST_NODE).clamp(0.0, 1.0));
        }
        let guess = 1 + ((n / LOWEST_NODE).ln() / self.ratio.ln()).floor() as usize;
        let mut j = guess.min(last);
        // The closed form can be one off at a node (rounding): settle on the nodes.
        while j > 1 && n < self.nodes[j] {
            j -= 1;
        }
        while j < last && n > self.nodes[j + 1] {
            j += 1;
        }
        self.share(j, n)
    }

    fn share(&self, j: usize, n: f64) -> (usize, f64) {
        let (a, b) = (self.nodes[j], self.nodes[j + 1]);
        (j, ((n - a) / (b - a)).clamp(0.0, 1.0))
    }
}

/// Node powers of slope pieces, weighted by their length: `add` each
/// measured piece of one interval and path, then [`NodePower::finish`].
pub struct NodePower<'a> {
    grid: &'a FrequencyGrid,
    dx: f64,
    power: Vec<f64>,
    samples: usize,
}

impl<'a> NodePower<'a> {
    pub fn new(grid: &'a FrequencyGrid, dx: f64) -> Self {
        NodePower { grid, dx, power: vec![0.0; grid.len()], samples: 0 }
    }

    /// Adds one contiguous piece of the slope series: its periodogram (mean
    /// removed, no window, zero-padded to [`transform_len`]; by Parseval the
    /// bins sum to the piece's variance) shared between the grid's nodes.
    pub fn add(&mut self, slopes: &[f32]) {
        let n = slopes.len();
        if n < 2 {
            return;
        }
        let m = transform_len(n);
        let mean = slopes.iter().map(|&s| s as f64).sum::<f64>() / n as f64;
        let fft = super::plans::real_fft(m);
        let mut input: Vec<f64> = slopes.iter().map(|&s| s as f64 - mean).collect();
        input.resize(m, 0.0);
        let mut spectrum = fft.make_output_vec();
        fft.process(&mut input, &mut spectrum).expect("buffers made by the plan have its lengths");
        NodePower::add_bins([self], n, m, |buf, half| {
            for (p, x) in buf[0][1..=half].iter_mut().zip(&spectrum[1..=half]) {
                *p = x.norm_sqr();
            }
        });
    }

    /// Adds the pieces of both wheel paths over the same steps, and of their
    /// mean, from one complex FFT of `left + i·right`: by linearity the mean
    /// path's slopes are `(left + right)/2` wherever both paths share their
    /// dropouts (the caller's condition), so its spectrum is `(X + Y)/2`.
    /// Equal to three [`Self::add`]s but for rounding, for a third of the
    /// transforms, and none of them the odd-length real transforms a run's
    /// last interval often needs. The transform is in f32, as the slopes
    /// are and the node powers are kept (`RunSpectra`): in the tests, a
    /// node's power is within 1e-6 of the f64 transform's or 1e-7 of the
    /// mean node's (white noise, up to 1 000 samples), and within 6e-7 of
    /// its own on a kilometre at 25 mm of red slopes; the files' responses
    /// moved by at most 2.3e-7 (two f32 roundings) at 256 variants over 200
    /// lane-km; and the transforms take half the time (9.5 % of that job's
    /// CPU time before, 5.8 % after). Paths whose dropouts differ take
    /// [`Self::add`]'s f64 transforms instead, so a run's results carry this
    /// rounding or not by whether its paths share their dropouts.
    pub fn add_pair(acc: [&mut NodePower<'a>; 3], left: &[f32], right: &[f32]) {
        let n = left.len();
        debug_assert_eq!(n, right.len());
        if n < 2 {
            return;
        }
        // Both sums in one pass: two chains of additions side by side
        // (each as `Iterator::sum` adds, from −0.0 in order).
        let (sl, sr) = left.iter().zip(right).fold((-0.0f64, -0.0f64), |(a, b), (&l, &r)| (a + l as f64, b + r as f64));
        let (ml, mr) = (sl / n as f64, sr / n as f64);
        let m = transform_len(n);
        super::plans::with_complex_fft(m, |fft, buf, scratch| {
            fill_pair(buf, left, right, ml, mr, m);
            fft.process_with_scratch(buf, scratch);
            add_pair_bins(acc, n, m, buf);
        });
    }

    /// Shares the one-sided bins `1..=m/2` of a piece of `n` samples
    /// transformed at length `m` ≥ n, `|X_k|²` per accumulator, between the
    /// nodes: bin k is at k/(m·dx) cycles/m, with power `|X_k|²/(n·m)` per
    /// sign of frequency (Parseval: `Σ|X_k|² = m·Σx²`).
    #[inline(always)] // into the AVX2 build of its callers
    fn add_bins<const K: usize>(acc: [&mut NodePower<'a>; K], n: usize, m: usize, norm_sqr: impl FnOnce(&mut [Vec<f64>; 3], usize)) {
        const { assert!(K <= 3, "BIN_POWERS holds three accumulators") };
        // Out of the thread's cell and back: work done in a closure would stay on the baseline build.
        let mut buf = BIN_POWERS.with_borrow_mut(std::mem::take);
        let half = m / 2;
        // Grown, never cleared: `norm_sqr` writes bins 1..=m/2 before they are read.
        for b in buf.iter_mut().take(K) {
            if b.len() < half + 1 {
                b.resize(half + 1, 0.0);
            }
        }
        // |X_k|² of bins 1..=m/2 into buf[q][k].
        norm_sqr(&mut buf, half);
        // A bin's power weighted by the piece's length: two_sided·|X_k|²/(n·m)·n.
        // One-sided: bins 1..=m/2 carry both signs of frequency, except Nyquist (m even).
        let per_bin = 1.0 / m as f64;
        let both_signs = if m.is_multiple_of(2) { half - 1 } else { half };
        for b in buf.iter_mut().take(K) {
            for p in &mut b[1..=both_signs] {
                *p = 2.0 * *p * per_bin;
            }
            // Nyquist's bin, where m is even: one sign (1·p is p exactly).
            for p in &mut b[both_signs + 1..=half] {
                *p *= per_bin;
            }
        }
        let powers: [&[f64]; K] = std::array::from_fn(|q| &buf[q][..=half]);
        share_bins(acc, n, m, powers);
        BIN_POWERS.with_borrow_mut(|b| *b = buf);
    }

    /// Samples added so far.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Mean-square slope per node [(m/m)²], or `None` when nothing was added.
    pub fn finish(self) -> Option<Vec<f64>> {
        let n = self.samples as f64;
        (self.samples > 0).then(|| self.power.into_iter().map(|p| p / n).collect())
    }
}

thread_local! {
    /// A thread's per-bin powers of the piece at hand, one array per accumulator ([`NodePower::add_bins`]).
    static BIN_POWERS: std::cell::RefCell<[Vec<f64>; 3]> = const { std::cell::RefCell::new([Vec::new(), Vec::new(), Vec::new()]) };
}

/// Lanes of the partial sums of [`share_bins`]: four f64, one AVX2 vector
/// (joined as `(l0 + l1) + (l2 + l3)`).
const BIN_LANES: usize = 4;

/// Adds the weighted bin powers `powers[q][k]` (bins `1..=m/2` of a piece
/// of `n` samples at length `m`) to the nodes around each bin's frequency,
/// a step between nodes at a time: within a step, the shares of its two
/// nodes are summed in [`BIN_LANES`] partial sums side by side (vector
/// lanes) and joined at the step's end. (Bin by bin, with a branch per bin
/// to find its step, this was 9 % of a fleet-only spectral job.)
#[inline(always)]
fn share_bins<const K: usize>(mut acc: [&mut NodePower<'_>; K], n: usize, m: usize, powers: [&[f64]; K]) {
    let (nodes, dx) = (&acc[0].grid.nodes, acc[0].dx);
    let last = nodes.len() - 2;
    let half = m / 2;
    let df = 1.0 / (m as f64 * dx);
    let freq = |k: usize| k as f64 * df;
    let mut k = 1;
    for j in 0..=last {
        if k > half {
            break;
        }
        // The step's bins: up to the last at or below its upper node (every one left, in the last step).
        let end = if j == last {
            half
        } else {
            let upper = nodes[j + 1];
            let mut e = ((upper / df).floor() as usize).clamp(k - 1, half);
            while e < half && freq(e + 1) <= upper {
                e += 1;
            }
            while e >= k && freq(e) > upper {
                e -= 1;
            }
            e
        };
        if end < k {
            continue;
        }
        let (from, inv_width) = (nodes[j], 1.0 / (nodes[j + 1] - nodes[j]));
        let mut lower = [[0.0f64; BIN_LANES]; K];
        let mut upper = [[0.0f64; BIN_LANES]; K];
        let mut b = k;
        // Each lane's bin number as f64 (exact), stepped by the lanes: `k as f64 · df` as bin by bin.
        let mut lane_k: [f64; BIN_LANES] = std::array::from_fn(|l| (b + l) as f64);
        // max/min, not clamp: the same values for these finite shares, without clamp's NaN branches.
        #[allow(clippy::manual_clamp)]
        let share = |kf: f64| ((kf * df - from) * inv_width).max(0.0).min(1.0);
        while b + BIN_LANES <= end + 1 {
            let t: [f64; BIN_LANES] = std::array::from_fn(|l| share(lane_k[l]));
            for q in 0..K {
                let p = &powers[q][b..b + BIN_LANES];
                for l in 0..BIN_LANES {
                    lower[q][l] += (1.0 - t[l]) * p[l];
                    upper[q][l] += t[l] * p[l];
                }
            }
            b += BIN_LANES;
            lane_k = lane_k.map(|x| x + BIN_LANES as f64);
        }
        for (l, bin) in (b..=end).enumerate() {
            let t = share(bin as f64);
            for q in 0..K {
                let p = powers[q][bin];
                lower[q][l] += (1.0 - t) * p;
                upper[q][l] += t * p;
            }
        }
        const { assert!(BIN_LANES == 4, "the lanes are joined as (l0 + l1) + (l2 + l3)") };
        for (a, (lo, up)) in acc.iter_mut().zip(lower.iter().zip(&upper)) {
            a.power[j] += (lo[0] + lo[1]) + (lo[2] + lo[3]);
            a.power[j + 1] += (up[0] + up[1]) + (up[2] + up[3]);
        }
        k = end + 1;
    }
    for a in acc.iter_mut() {
        a.samples += n;
    }
}

crate::kernel::isa::vectorised_fn! {
/// `buf` ← `left − ml + i·(right − mr)` (each difference taken in f64, then
/// rounded to f32), zero-padded to `m` points.
fn fill_pair(buf: &mut Vec<Complex<f32>>, left: &[f32], right: &[f32], ml: f64, mr: f64, m: usize) {
    buf.clear();
    buf.extend(left.iter().zip(right).map(|(&l, &r)| Complex::new((l as f64 - ml) as f32, (r as f64 - mr) as f32)));
    buf.resize(m, Complex::default());
}
}

crate::kernel::isa::vectorised_fn! {
/// [`NodePower::add_pair`]'s bins from the transform `z` of `left + i·right`.
fn add_pair_bins(acc: [&mut NodePower<'_>; 3], n: usize, m: usize, z: &[Complex<f32>]) {
    NodePower::add_bins(acc, n, m, |buf, half| {
        let [xs, ys, means] = buf;
        pair_norms(z, m, &mut xs[1..=half], &mut ys[1..=half], &mut means[1..=half]);
    });
}
}

crate::kernel::isa::vectorised_fn! {
/// `|X_k|²`, `|Y_k|²` and `|(X_k + Y_k)/2|²` of bins `1..=xs.len()` from the
/// transform `z` (length `m`) of `x + i·y`: Z = X + iY for real x, y, so
/// X_k = (Z_k + Z*_{m−k})/2 and Y_k = (Z_k − Z*_{m−k})/2i (k ≥ 1: m − k < m).
fn pair_norms(z: &[Complex<f32>], m: usize, xs: &mut [f64], ys: &mut [f64], means: &mut [f64]) {
    let half = xs.len();
    let ahead = z[1..=half].iter().zip(z[m - half..m].iter().rev());
    let out = xs.iter_mut().zip(ys.iter_mut()).zip(means.iter_mut());
    let wide = |c: &Complex<f32>| Complex::new(c.re as f64, c.im as f64);
    for ((zk, zn), ((px, py), pm)) in ahead.zip(out) {
        let (zk, zn) = (wide(zk), wide(zn).conj());
        let x = (zk + zn) * 0.5;
        let y = (zk - zn) * Complex::new(0.0, -0.5);
        (*px, *py, *pm) = (x.norm_sqr(), y.norm_sqr(), ((x + y) * 0.5).norm_sqr());
    }
}
}

/// Squared gains |a_s|², |f|², |z3 − z1|², |Wk·a_s|² per unit slope amplitude at `theta` [rad/sample].
pub fn squared_gains(d: &Discrete, mu: f64, theta: f64) -> [f64; QUANTITIES] {
    let f_hz = theta / (2.0 * std::f64::consts::PI) * d.v / d.dx;
    squared_gains_at(d, mu, Complex::from_polar(1.0, -theta), crate::model::iso2631::WK.power_gain(f_hz))
}

/// [`squared_gains`] given the phasor `e^{−jθ}`, which a fleet's entries
/// share, and ISO 2631-1's |Wk|² at its frequency in time (θ/2π samples at
/// v/dx per second), which the entries at one speed share.
fn squared_gains_at(d: &Discrete, mu: f64, e: Complex<f64>, wk_power: f64) -> [f64; QUANTITIES] {
    with_wk(super::gains::elimination_gains(d, mu, e), wk_power)
}

/// The squared gains of [`QUANTITIES`] from those of the acceleration, the
/// load and the suspension slope, and ISO 2631-1's |Wk|² at the frequency.
fn with_wk(g: [f64; MODAL_QUANTITIES], wk_power: f64) -> [f64; QUANTITIES] {
    let mut out = [0.0; QUANTITIES];
    out[Q_ACCEL] = g[0];
    out[Q_LOAD] = g[1];
    out[Q_SLOPE] = g[2];
    // ISO 2631-1: the seated person's weighting of the body's acceleration.
    out[Q_ACCEL_WK] = g[0] * wk_power;
    out
}

/// The weight matrix of one fleet at one sample interval: per frequency
/// node (rows), per fleet entry and quantity (columns `entry·QUANTITIES + q`),
/// the squared gain at the node, in f32 for the kernels.
#[derive(Debug, Clone, PartialEq)]
pub struct ResponseWeights {
    /// Frequency nodes (rows).
    pub nodes: usize,
    pub cols: usize,
    pub w: Vec<f32>,
}

impl ResponseWeights {
    pub fn new(grid: &FrequencyGrid, dx: f64, fleet: &[FleetEntry]) -> Self {
        use rayon::prelude::*;
        // One phasor per frequency for every entry (a sine and a cosine each).
        let phasors = Phasors::new(grid.gain_points().map(|n| 2.0 * std::f64::consts::PI * n * dx));
        // |Wk|² per speed of the fleet (a sweep has a few speeds and many vehicles).
        let mut speeds: Vec<f64> = fleet.iter().map(FleetEntry::speed_m_s).collect();
        speeds.sort_by(f64::total_cmp);
        speeds.dedup();
        let wk: Vec<Vec<f64>> =
            speeds.par_iter().map(|&v| grid.gain_points().map(|n| crate::model::iso2631::WK.power_gain(n * v)).collect()).collect();
        // The modal sum is checked against the elimination at the lowest
        // frequencies (where the modes' terms cancel most) and every 23rd.
        let check = || (0..4).chain((4..phasors.len()).step_by(23)).filter(|&k| k < phasors.len());
        let per_entry: Vec<Vec<[f64; QUANTITIES]>> = fleet
            .par_iter()
            .map(|e| {
                let d = Discrete::new(&e.vehicle, e.speed_m_s(), dx);
                let wk = &wk[speeds.partition_point(|&v| v < e.speed_m_s())];
                match Modes::new(&d, e.vehicle.mu, &phasors, check()) {
                    Some(modes) => {
                        let mut g: [Vec<f64>; MODAL_QUANTITIES] = Default::default();
                        modes.squared_gains(&phasors, &mut g);
                        grid.node_means(|k, _| with_wk([g[0][k], g[1][k], g[2][k]], wk[k]))
                    }
                    None => grid.node_means(|k, _| squared_gains_at(&d, e.vehicle.mu, phasors.e(k), wk[k])),
                }
            })
            .collect();
        let cols = fleet.len() * QUANTITIES;
        let mut w = vec![0.0f32; grid.len() * cols];
        for (e, gains) in per_entry.iter().enumerate() {
            for (b, g) in gains.iter().enumerate() {
                for q in 0..QUANTITIES {
                    w[b * cols + e * QUANTITIES + q] = g[q] as f32;
                }
            }
        }
        ResponseWeights { nodes: grid.len(), cols, w }
    }
}

/// Weight matrices kept for reuse: a job's groups share one sample interval and fleet.
const CACHED_WEIGHTS: usize = 8;

type WeightsKey = (u64, u64, Vec<[u64; 5]>);

impl ResponseWeights {
    /// [`ResponseWeights::new`], computed once per sample interval and fleet in this process.
    pub fn cached(grid: &FrequencyGrid, dx: f64, fleet: &[FleetEntry]) -> std::sync::Arc<Self> {
        use std::sync::{Arc, Mutex};
        static CACHE: Mutex<Vec<(WeightsKey, Arc<ResponseWeights>)>> = Mutex::new(Vec::new());
        let key: WeightsKey = (
            dx.to_bits(),
            grid.ratio.to_bits(),
            fleet
                .iter()
                .map(|e| {
                    let v = &e.vehicle;
                    [v.k1.to_bits(), v.k2.to_bits(), v.c.to_bits(), v.mu.to_bits(), e.speed_kmh.to_bits()]
                })
                .collect(),
        );
        if let Some((_, w)) = CACHE.lock().unwrap_or_else(|p| p.into_inner()).iter().find(|(k, _)| *k == key) {
            return w.clone();
        }
        let w = Arc::new(ResponseWeights::new(grid, dx, fleet));
        let mut cache = CACHE.lock().unwrap_or_else(|p| p.into_inner());
        if cache.len() >= CACHED_WEIGHTS {
            cache.remove(0);
        }
        cache.push((key, w.clone()));
        w
    }
}

/// RMS metrics of one variant from its response variances, as a Gaussian
/// process gives them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpectralMetrics {
    pub accel_rms: f64,
    /// RMS of the Wk-weighted sprung-mass acceleration, a_w [m/s²].
    pub accel_wk_rms: f64,
    /// Standard deviation of the dynamic tyre load per unit sprung mass [m/s²].
    pub load_std: f64,
    /// Mean rectified suspension slope through the Gaussian factor sqrt(2/π) [m/m].
    pub mean_r: f64,
    /// RMS suspension slope [m/m] (× speed: the RMS stroke rate).
    pub rms_r: f64,
}

impl SpectralMetrics {
    pub fn from_variances(var: &[f32]) -> Self {
        let sd = |q: usize| (var[q].max(0.0) as f64).sqrt();
        SpectralMetrics {
            accel_rms: sd(Q_ACCEL),
            accel_wk_rms: sd(Q_ACCEL_WK),
            load_std: sd(Q_LOAD),
            mean_r: GAUSSIAN_MEAN_ABS * sd(Q_SLOPE),
            rms_r: sd(Q_SLOPE),
        }
    }
}

/// Road stress factor of a Gaussian load: E[(1 + x)⁴] for x of standard deviation `dlc`.
///
/// ```
/// assert_eq!(trri::spectral::fleet::gaussian_road_stress_factor(0.0), 1.0);
/// assert!((trri::spectral::fleet::gaussian_road_stress_factor(0.1) - 1.0603).abs() < 1e-12);
/// ```
pub fn gaussian_road_stress_factor(dlc: f64) -> f64 {
    1.0 + 6.0 * dlc * dlc + 3.0 * dlc.powi(4)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{response, Vehicle};

    #[test]
    fn discrete_gain_tends_to_the_continuous_model_at_fine_sampling() {
        // Per unit slope, |a_s| = |H_a(f)|/(2πn): the continuous transfer function of model::response.
        let v = Vehicle::preset("quarter_truck").unwrap();
        let speed = 80.0 / 3.6;
        let dx = 0.001;
        let d = Discrete::new(&v, speed, dx);
        for n in [0.02, 0.1, 0.5, 1.0] {
            let g = squared_gains(&d, v.mu, 2.0 * std::f64::consts::PI * n * dx);
            let h = response::at(&v, n * speed);
            let per_slope = |c: response::Complex| c.abs() / (2.0 * std::f64::consts::PI * n);
            let expect_a = per_slope(h.accel);
            let expect_f = per_slope(h.tyre_load);
            let expect_r = h.stroke_rate.abs() / speed / (2.0 * std::f64::consts::PI * n);
            for (got, want) in [(g[Q_ACCEL].sqrt(), expect_a), (g[Q_LOAD].sqrt(), expect_f), (g[Q_SLOPE].sqrt(), expect_r)] {
                assert!((got / want - 1.0).abs() < 2e-3, "n = {n}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn node_powers_sum_to_the_variance_of_each_piece() {
        let grid = FrequencyGrid::new(0.25, 1.1);
        let mut rng = crate::synth::Rng::new(3);
        // 401 is a prime: its piece is zero-padded to 405.
        let a: Vec<f32> = (0..401).map(|_| rng.normal() as f32).collect();
        let b: Vec<f32> = (0..160).map(|_| 3.0 * rng.normal() as f32).collect();
        let var = |x: &[f32]| {
            let m = x.iter().map(|&v| v as f64).sum::<f64>() / x.len() as f64;
            x.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / x.len() as f64
        };
        let mut p = NodePower::new(&grid, 0.25);
        p.add(&a);
        p.add(&b);
        let total: f64 = p.finish().unwrap().iter().sum();
        let expect = (var(&a) * 401.0 + var(&b) * 160.0) / 561.0;
        assert!((total / expect - 1.0).abs() < 1e-9, "{total} vs {expect}");
    }

    #[test]
    fn a_pair_of_paths_gives_what_each_path_and_their_mean_give_alone() {
        let grid = FrequencyGrid::new(0.1, 1.05);
        let mut rng = crate::synth::Rng::new(9);
        for n in [1000, 997, 2] {
            let l: Vec<f32> = (0..n).map(|_| rng.normal() as f32).collect();
            let r: Vec<f32> = (0..n).map(|_| 0.5 * rng.normal() as f32 + 0.1).collect();
            let m: Vec<f32> = l.iter().zip(&r).map(|(a, b)| 0.5 * (a + b)).collect();
            let mut alone: Vec<NodePower<'_>> = (0..3).map(|_| NodePower::new(&grid, 0.1)).collect();
            for (acc, x) in alone.iter_mut().zip([&l, &r, &m]) {
                acc.add(x);
            }
            let (mut a, mut b, mut c) = (NodePower::new(&grid, 0.1), NodePower::new(&grid, 0.1), NodePower::new(&grid, 0.1));
            NodePower::add_pair([&mut a, &mut b, &mut c], &l, &r);
            // They differ by the pair's f32 transform (the references' are
            // f64), and the mean's reference rounds (l + r)/2 to f32 (≤ 6e-8
            // a sample): within 1e-6 of a node's power, or 1e-7 of the mean
            // node's where a node holds little (a transform's rounding is
            // spread over all its bins).
            for (pair, one) in [a, b, c].into_iter().zip(alone) {
                let (pair, one) = (pair.finish().unwrap(), one.finish().unwrap());
                let mean = one.iter().sum::<f64>() / one.len() as f64;
                for (x, y) in pair.iter().zip(&one) {
                    assert!((x - y).abs() <= 1e-6 * y.abs() + 1e-7 * mean, "n = {n}: {x} against {y}");
                }
                // Parseval: the nodes hold the piece's variance, to f32 rounding.
                let (total, want) = (pair.iter().sum::<f64>(), one.iter().sum::<f64>());
                assert!((total / want - 1.0).abs() < 1e-6, "n = {n}: total {total} against {want}");
            }
        }
    }

    /// The f32 pair transform on what roads give: a kilometre at 25 mm of
    /// slopes with a red spectrum (a random walk's, power falling 100-fold
    /// over the band), whose weak high-frequency nodes carry the transform's
    /// rounding least well.
    #[test]
    fn the_f32_pair_transform_holds_a_red_spectrum_of_a_kilometre() {
        let (dx, n) = (0.025, 40_000);
        let grid = FrequencyGrid::new(dx, 1.1);
        let mut rng = crate::synth::Rng::new(5);
        let walk = |rng: &mut crate::synth::Rng, scale: f64| -> Vec<f32> {
            let mut x = 0.0;
            (0..n)
                .map(|_| {
                    x = 0.995 * x + rng.normal();
                    (scale * (x + 0.1 * rng.normal())) as f32
                })
                .collect()
        };
        let (l, r) = (walk(&mut rng, 1e-3), walk(&mut rng, 2e-3));
        let m: Vec<f32> = l.iter().zip(&r).map(|(a, b)| 0.5 * (a + b)).collect();
        let (mut a, mut b, mut c) = (NodePower::new(&grid, dx), NodePower::new(&grid, dx), NodePower::new(&grid, dx));
        NodePower::add_pair([&mut a, &mut b, &mut c], &l, &r);
        for (pair, x) in [a, b, c].into_iter().zip([&l, &r, &m]) {
            let mut one = NodePower::new(&grid, dx);
            one.add(x);
            let (pair, one) = (pair.finish().unwrap(), one.finish().unwrap());
            let (lo, hi) = one.iter().skip(1).fold((f64::MAX, 0.0f64), |(lo, hi), &p| (lo.min(p), hi.max(p)));
            assert!(hi > 30.0 * lo, "a red spectrum: nodes from {lo:.3e} to {hi:.3e}");
            let worst = pair.iter().zip(&one).map(|(p, o)| (p - o).abs() / o).fold(0.0f64, f64::max);
            assert!(worst < 2e-6, "worst node {worst:.2e} of its own power");
        }
    }

    #[test]
    fn node_powers_are_each_bins_power_shared_by_its_hat_functions() {
        // Reference: bin by bin, its step found by the grid's own `locate`.
        let dx = 0.025;
        let grid = FrequencyGrid::new(dx, 1.1);
        let mut rng = crate::synth::Rng::new(21);
        for n in [40_000, 39_989, 1_001, 17] {
            let x: Vec<f32> = (0..n).map(|_| rng.normal() as f32).collect();
            let m = transform_len(n);
            let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n as f64;
            let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v as f64 - mean, 0.0)).collect();
            buf.resize(m, Complex::default());
            rustfft::FftPlanner::new().plan_fft_forward(m).process(&mut buf);
            let mut want = vec![0.0; grid.len()];
            for k in 1..=m / 2 {
                let two_sided = if 2 * k == m { 1.0 } else { 2.0 };
                let p = two_sided * buf[k].norm_sqr() / m as f64;
                let (j, t) = grid.locate(k as f64 / (m as f64 * dx));
                want[j] += (1.0 - t) * p;
                want[j + 1] += t * p;
            }
            let mut got = NodePower::new(&grid, dx);
            got.add(&x);
            for (j, (g, w)) in got.finish().unwrap().iter().zip(&want).enumerate() {
                let w = w / n as f64;
                assert!((g - w).abs() <= 1e-12 * w.abs() + 1e-300, "n {n} node {j}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn weights_by_modal_sums_are_the_eliminations_within_f32_rounding() {
        // Reference: every gain point by elimination, as the weights were
        // computed before the modal sums; dx 5 m at 10 km/h is left to the elimination.
        for (dx, kmh) in [(0.025, [50.0, 110.0]), (0.25, [30.0, 80.0]), (5.0, [10.0, 90.0])] {
            let fleet: Vec<FleetEntry> = ["quarter_truck", "golden_car", "todd_truck"]
                .iter()
                .flat_map(|p| kmh.map(|speed_kmh| FleetEntry { vehicle: crate::model::Vehicle::preset(p).unwrap(), speed_kmh }))
                .collect();
            let grid = FrequencyGrid::new(dx, node_ratio(&fleet));
            let got = ResponseWeights::new(&grid, dx, &fleet);
            let points: Vec<f64> = grid.gain_points().collect();
            for (k, e) in fleet.iter().enumerate() {
                let d = Discrete::new(&e.vehicle, e.speed_m_s(), dx);
                let want = grid.node_means(|i, n| {
                    let wk = crate::model::iso2631::WK.power_gain(n * e.speed_m_s());
                    squared_gains_at(&d, e.vehicle.mu, Complex::from_polar(1.0, -2.0 * std::f64::consts::PI * points[i] * dx), wk)
                });
                for (b, w) in want.iter().enumerate() {
                    for q in 0..QUANTITIES {
                        let g = got.w[b * got.cols + k * QUANTITIES + q] as f64;
                        assert!((g - w[q]).abs() <= 2.5e-7 * w[q].abs(), "dx {dx}, entry {k}, node {b}, quantity {q}: {g} vs {}", w[q]);
                    }
                }
            }
        }
    }

    #[test]
    fn every_frequency_lies_between_two_nodes() {
        for dx in [0.01, 0.0254, 0.25, 1.0, 9.0] {
            let g = FrequencyGrid::new(dx, 1.05);
            assert!(g.nodes().windows(2).all(|w| w[1] > w[0]), "dx {dx}");
            for k in 1..=2000 {
                let n = k as f64 / 2000.0 * 0.5 / dx;
                let (j, t) = g.locate(n);
                assert!(n >= g.nodes()[j] * (1.0 - 1e-12) && n <= g.nodes()[j + 1] * (1.0 + 1e-12), "dx {dx} n {n} step {j}");
                assert!((0.0..=1.0).contains(&t));
            }
        }
    }

    #[test]
    fn node_weights_interpolate_a_power_law_gain_to_second_order() {
        // A gain ∝ n², as the sprung acceleration per unit slope below resonance.
        let g = FrequencyGrid::new(0.25, 1.1);
        let exact = |n: f64| n * n;
        for n in [0.013, 0.07, 0.31, 1.7] {
            let (j, t) = g.locate(n);
            let interp = (1.0 - t) * exact(g.nodes()[j]) + t * exact(g.nodes()[j + 1]);
            assert!((interp / exact(n) - 1.0).abs() < 0.005, "n {n}: {interp} vs {}", exact(n));
        }
    }
}
