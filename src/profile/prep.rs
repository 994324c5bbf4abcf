//! Resampling, dropout handling, enveloping and initial slope.

/// Elevations whose magnitude exceeds this [m] are treated as dropouts
/// (sensor codes such as ±9999 m or ±99999 ft); the highest roads are below
/// 5 900 m. A code of −9999 ft (−3 048 m) is not caught: profilers that use
/// it should write NaN/null instead.
pub const PLAUSIBLE_ELEVATION_M: f64 = 6000.0;

/// Median spacing of increasing stations; `None` for fewer than 2 points.
///
/// ```
/// assert_eq!(trri::profile::median_spacing(&[0.0, 0.5, 1.5, 2.0]), Some(0.5));
/// ```
pub fn median_spacing(stations: &[f64]) -> Option<f64> {
    let mut d: Vec<f64> = stations.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(d[mid])
}

/// Linear interpolation of `(stations, elev)` (stations strictly increasing)
/// onto `stations[0] + k·dx`. NaN elevations stay NaN in every output sample
/// whose interpolation uses them, so dropouts survive resampling; so do
/// output samples between stations more than `max_gap_m` apart.
pub fn resample_uniform(stations: &[f64], elev: &[f64], dx: f64, max_gap_m: f64) -> Vec<f64> {
    let (Some(&first), Some(&last)) = (stations.first(), stations.last()) else {
        return Vec::new();
    };
    let n = ((last - first) / dx + 1e-9).floor() as usize + 1;
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for k in 0..n {
        let x = first + k as f64 * dx;
        while j + 2 < stations.len() && stations[j + 1] <= x {
            j += 1;
        }
        if j + 1 >= stations.len() {
            out.push(elev[j]);
            continue;
        }
        let (x0, x1) = (stations[j], stations[j + 1]);
        let t = ((x - x0) / (x1 - x0)).clamp(0.0, 1.0);
        if x1 - x0 > max_gap_m + 1e-9 && t > 0.0 && t < 1.0 {
            out.push(f64::NAN);
            continue;
        }
        out.push(if t == 0.0 {
            elev[j]
        } else if t == 1.0 {
            elev[j + 1]
        } else {
            elev[j] + t * (elev[j + 1] - elev[j])
        });
    }
    out
}

/// A stretch of continuous samples `[start, end)` that is simulated on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SubRun {
    pub start: usize,
    pub end: usize,
}

impl SubRun {
    pub fn len(&self) -> usize {
        self.end - self.start
    }
    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }
}

/// Result of dropout handling on a uniform series.
#[derive(Debug, Clone, PartialEq)]
pub struct Dropouts {
    /// Continuous stretches after bridging short gaps.
    pub sub_runs: Vec<SubRun>,
    /// `measured[i]`: sample i was a plausible measurement (not bridged, not lost).
    pub measured: Vec<bool>,
}

/// Whether every sample is a plausible measurement (none NaN, none beyond
/// [`PLAUSIBLE_ELEVATION_M`]): a series [`bridge_dropouts`] leaves whole.
/// Tested a block at a time without an early exit inside it, which the
/// compiler vectorises (a test per sample that could stop the loop did not).
///
/// ```
/// use trri::profile::prep::all_measured;
/// assert!(all_measured(&[0.0, 1.5, -2.0]));
/// assert!(!all_measured(&[0.0, f64::NAN]));
/// assert!(!all_measured(&[0.0, 7000.0]));
/// ```
pub fn all_measured(elev: &[f64]) -> bool {
    let plausible = |y: &f64| y.abs() <= PLAUSIBLE_ELEVATION_M; // false for NaN
    elev.chunks(256).all(|block| block.iter().fold(true, |ok, y| ok & plausible(y)))
}

/// Bridges gaps (NaN or implausible values) of up to `max_gap_m` linearly,
/// in place; longer gaps split the series into sub-runs (SPEC §4.3).
/// Leading and trailing gaps are never bridged: they just shorten the run.
pub fn bridge_dropouts(elev: &mut [f64], dx: f64, max_gap_m: f64) -> Dropouts {
    // Fast path: a clean series (the common case) is one sub-run.
    if all_measured(elev) {
        return Dropouts { sub_runs: vec![SubRun { start: 0, end: elev.len() }], measured: vec![true; elev.len()] };
    }
    let measured: Vec<bool> = elev.iter().map(|y| y.is_finite() && y.abs() <= PLAUSIBLE_ELEVATION_M).collect();
    // A gap of g missing samples spans (g + 1)·dx between the good neighbours.
    let mut sub_runs = Vec::new();
    let mut start: Option<usize> = None;
    let mut last_good: Option<usize> = None;
    for i in 0..elev.len() {
        if !measured[i] {
            continue;
        }
        match last_good {
            Some(g) if i > g + 1 => {
                if (i - g) as f64 * dx <= max_gap_m + 1e-9 {
                    let (y0, y1) = (elev[g], elev[i]);
                    for k in g + 1..i {
                        let t = (k - g) as f64 / (i - g) as f64;
                        elev[k] = y0 + t * (y1 - y0);
                    }
                } else {
                    sub_runs.push(SubRun { start: start.unwrap_or(g), end: g + 1 });
                    start = Some(i);
                }
            }
            None => start = Some(i),
            _ => {}
        }
        last_good = Some(i);
    }
    if let (Some(s), Some(g)) = (start, last_good) {
        sub_runs.push(SubRun { start: s, end: g + 1 });
    }
    Dropouts { sub_runs, measured }
}

/// Slope input after tyre enveloping (SPEC §3): the 250 mm moving average
/// applied as the slope over a base of `ibase = max(round(base_m/dx), 1)`
/// samples, `s_i = (y[i+ibase] − y[i]) / (ibase·dx)`. `base_m = 0` gives the
/// plain sample-to-sample slope. Returns the slopes and `ibase`.
///
/// ```
/// let (s, ibase) = trri::profile::enveloped_slopes(&[0.0, 0.1, 0.3, 0.6], 0.1, 0.25);
/// assert_eq!(ibase, 3); // round(2.5) = 3: half away from zero
/// assert_eq!(s.len(), 1);
/// assert!((s[0] - 2.0).abs() < 1e-12);
/// ```
pub fn enveloped_slopes(y: &[f64], dx: f64, base_m: f64) -> (Vec<f64>, usize) {
    let ibase = enveloping_base_samples(dx, base_m);
    let w = ibase as f64 * dx;
    let s = if y.len() > ibase { (0..y.len() - ibase).map(|i| (y[i + ibase] - y[i]) / w).collect() } else { Vec::new() };
    (s, ibase)
}

/// `ibase = max(round(base_m/dx), 1)`; 1 when enveloping is off (`base_m = 0`).
pub fn enveloping_base_samples(dx: f64, base_m: f64) -> usize {
    if base_m > 0.0 {
        ((base_m / dx).round() as usize).max(1)
    } else {
        1
    }
}

/// The kernel's input: [`enveloped_slopes`] less `grade`, in f32, in one pass.
pub fn kernel_slopes(y: &[f64], dx: f64, base_m: f64, grade: f64) -> (Vec<f32>, usize) {
    let mut s = Vec::new();
    let ibase = extend_kernel_slopes(y, dx, base_m, grade, &mut s);
    (s, ibase)
}

/// [`kernel_slopes`] appended to `out` (a lane plan's input, with no copy
/// in between); returns `ibase`. `y.len() − ibase` slopes, none where `y`
/// is not longer than the base.
pub fn extend_kernel_slopes(y: &[f64], dx: f64, base_m: f64, grade: f64, out: &mut Vec<f32>) -> usize {
    let ibase = enveloping_base_samples(dx, base_m);
    let w = ibase as f64 * dx;
    if y.len() > ibase {
        append_slopes(&y[ibase..], &y[..y.len() - ibase], w, grade, out);
    }
    ibase
}

crate::kernel::isa::vectorised_fn! {
/// `out` += `(ahead − behind)/w − grade` in f32, element by element (the
/// divisions four at a time in the AVX2 build, the same bits).
fn append_slopes(ahead: &[f64], behind: &[f64], w: f64, grade: f64, out: &mut Vec<f32>) {
    out.extend(ahead.iter().zip(behind).map(|(&a, &b)| ((a - b) / w - grade) as f32));
}
}

/// The initial slope for z1 = z3, and whether the series was shorter than its lead-in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeadIn {
    pub slope: f64,
    /// The series ends before `lead_m`: the slope is over all of it (flag `lead_in_short`).
    pub short: bool,
}

/// Initial slope for z1 = z3: mean slope over the first `lead_m` metres of the
/// uniform series `y` (linear interpolation at `lead_m`). A series shorter
/// than its lead-in uses the slope over all of it, as UMTRI's code does (its
/// lead-in point is min(lead-in, last point)). `None` for fewer than 2 points.
///
/// ```
/// use trri::profile::{lead_in_slope, LeadIn};
/// let y = [0.0, 0.5, 1.0, 1.5, 2.0, 2.0];
/// assert_eq!(lead_in_slope(&y, 0.5, 1.25), Some(LeadIn { slope: 1.0, short: false }));
/// assert_eq!(lead_in_slope(&y, 0.5, 5.0), Some(LeadIn { slope: 0.8, short: true })); // over 2.5 m
/// assert_eq!(lead_in_slope(&y[..1], 0.5, 1.0), None);
/// ```
pub fn lead_in_slope(y: &[f64], dx: f64, lead_m: f64) -> Option<LeadIn> {
    if y.len() < 2 || !(lead_m > 0.0) {
        return None;
    }
    let last = (y.len() - 1) as f64;
    let pos = lead_m / dx;
    if pos > last + 1e-9 {
        return Some(LeadIn { slope: (y[y.len() - 1] - y[0]) / (last * dx), short: true });
    }
    let i = pos.floor() as usize;
    let yl = if i + 1 < y.len() { y[i] + (pos - i as f64) * (y[i + 1] - y[i]) } else { y[y.len() - 1] };
    Some(LeadIn { slope: (yl - y[0]) / lead_m, short: false })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_gap_is_bridged_long_gap_splits() {
        let nan = f64::NAN;
        let mut y = vec![0.0, 1.0, nan, 3.0, 4.0, nan, nan, nan, nan, 9.0, 10.0];
        let d = bridge_dropouts(&mut y, 0.25, 0.5);
        assert_eq!(y[2], 2.0);
        assert_eq!(d.sub_runs, vec![SubRun { start: 0, end: 5 }, SubRun { start: 9, end: 11 }]);
        assert_eq!(d.measured.iter().filter(|m| **m).count(), 6);
    }

    #[test]
    fn implausible_values_are_dropouts() {
        let mut y = vec![0.0, -99999.0 * 0.3048, 2.0];
        let d = bridge_dropouts(&mut y, 0.1, 1.0);
        assert_eq!(y[1], 1.0);
        assert!(!d.measured[1]);
    }

    #[test]
    fn resample_marks_holes_longer_than_max_gap() {
        let x = [0.0, 0.25, 0.5, 5.0, 5.25];
        let y = [0.0, 1.0, 2.0, 20.0, 21.0];
        let r = resample_uniform(&x, &y, 0.25, 1.0);
        assert_eq!(r.len(), 22);
        assert_eq!(r[2], 2.0);
        assert!(r[3..20].iter().all(|v| v.is_nan()));
        assert_eq!(r[20], 20.0);
    }

    #[test]
    fn resample_keeps_exact_points_and_interpolates() {
        let x = [0.0, 0.3, 1.0];
        let y = [0.0, 3.0, 10.0];
        let r = resample_uniform(&x, &y, 0.1, 1.0);
        assert_eq!(r.len(), 11);
        assert!((r[3] - 3.0).abs() < 1e-12);
        assert!((r[2] - 2.0).abs() < 1e-12);
        assert!((r[10] - 10.0).abs() < 1e-12);
    }
}
