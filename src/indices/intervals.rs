//! Reporting units: fixed-length intervals or user segments, and the mapping
//! of a series' steps onto them.

use crate::engine::{Segment, NO_SLOT};

/// The default reporting interval, 0.1 mi [m].
pub const DEFAULT_INTERVAL_M: f64 = 160.9344;

/// One reporting unit of a run, `[from_m, to_m)` in station.
#[derive(Debug, Clone, PartialEq)]
pub struct Interval {
    pub from_m: f64,
    pub to_m: f64,
    /// User segment id (segment tables only).
    pub segment_id: Option<String>,
}

impl Interval {
    pub fn length(&self) -> f64 {
        self.to_m - self.from_m
    }
}

/// Fixed intervals of `length` from `start` that cover `[start, end]`
/// exactly (SPEC §4.5, §10): a last partial interval is its own row when at
/// least half as long (with its real end), else it is merged into the
/// interval before it; a run shorter than half an interval is one row. Empty
/// only when `end <= start`. An error when the intervals cannot be formed:
/// a length that is not a number > 0, more than `max_count` of them, or a
/// length below the resolution of f64 at these stations (where `from +
/// length == from`).
///
/// ```
/// use trri::indices::intervals::fixed;
/// let iv = fixed(100.0, 350.0, 100.0, 1000).unwrap();
/// assert_eq!(iv.len(), 3); // 100–200, 200–300, 300–350 (half long: its own row)
/// assert_eq!(iv[2].to_m, 350.0);
/// let iv = fixed(0.0, 240.0, 100.0, 1000).unwrap(); // the 40 m tail joins the row before it
/// assert_eq!((iv.len(), iv[1].from_m, iv[1].to_m), (2, 100.0, 240.0));
/// assert_eq!(fixed(0.0, 7.5, 100.0, 1000).unwrap().len(), 1); // a short run is one row
/// assert!(fixed(1e300, 2e300, 100.0, 1000).is_err()); // far more than 1000 rows
/// assert!(fixed(1e17, 1e17 + 1e3, 1.0, 10_000).is_err()); // 1 m is below f64's step at 1e17 m
/// ```
pub fn fixed(start: f64, end: f64, length: f64, max_count: u64) -> Result<Vec<Interval>, String> {
    if !check_grid(start, end, length, 0.0, max_count)? {
        return Ok(Vec::new());
    }
    let count = ((end - start) / length).ceil();
    let mut out: Vec<Interval> = Vec::with_capacity(count as usize + 1);
    for k in 0..=count as u64 {
        let from = start + k as f64 * length;
        let to = start + (k + 1) as f64 * length;
        if to <= end + 1e-9 * length {
            out.push(Interval { from_m: from, to_m: to, segment_id: None });
        } else {
            let tail = end - from;
            if tail >= 0.5 * length - 1e-9 * length || out.is_empty() {
                out.push(Interval { from_m: from, to_m: end, segment_id: None });
            } else if tail > 0.0 {
                out.last_mut().expect("not empty").to_m = end;
            }
            break;
        }
    }
    // The last row ends at the run's end, whatever rounding did.
    if let Some(last) = out.last_mut() {
        last.to_m = end;
    }
    Ok(out)
}

/// What becomes of the short pieces at a run's ends, where its sections are
/// cut at boundaries it does not start or end on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Tail {
    /// A piece shorter than half an interval joins its neighbour (a run shorter than that is one row).
    #[default]
    Merge,
    /// Every piece is its own row (23 CFR 490.309 allows the short section at a route end or a gap).
    Keep,
}

impl Tail {
    pub fn as_str(self) -> &'static str {
        match self {
            Tail::Merge => "merge",
            Tail::Keep => "keep",
        }
    }
}

/// Intervals of `length` [m] over a run from `start` to `end` [m], their
/// boundaries at `origin + k·length` (the station of the route measure's
/// zero, so that they fall at the same places every season) or, without an
/// origin, from the run's start; the short pieces at the ends as `tail` says.
/// Without an origin and with [`Tail::Merge`] this is [`fixed`].
///
/// ```
/// use trri::indices::intervals::{on_measure, Tail};
/// // The measure's zero 1000 m before station 0: boundaries at stations 100, 200, 300.
/// let rows = |tail| -> Vec<(f64, f64)> {
///     on_measure(70.0, 350.0, 100.0, Some(-1000.0), tail, 1000).unwrap().iter().map(|i| (i.from_m, i.to_m)).collect()
/// };
/// assert_eq!(rows(Tail::Keep), [(70.0, 100.0), (100.0, 200.0), (200.0, 300.0), (300.0, 350.0)]);
/// // The 30 m piece joins its neighbour; the 50 m one (half an interval) stays.
/// assert_eq!(rows(Tail::Merge), [(70.0, 200.0), (200.0, 300.0), (300.0, 350.0)]);
/// ```
pub fn on_measure(start: f64, end: f64, length: f64, origin: Option<f64>, tail: Tail, max_count: u64) -> Result<Vec<Interval>, String> {
    if origin.is_none() && tail == Tail::Merge {
        return fixed(start, end, length, max_count);
    }
    // A piece at each end may come on top of the whole intervals.
    if !check_grid(start, end, length, 1.0, max_count)? {
        return Ok(Vec::new());
    }
    let origin = origin.unwrap_or(start);
    if !origin.is_finite() {
        return Err(format!("the route measure's origin {origin} m is not finite"));
    }
    let tol = 1e-9 * length;
    // The first boundary after the run's start (a start on a boundary is not a piece).
    let mut k = ((start - origin + tol) / length).floor() + 1.0;
    let mut cuts = vec![start];
    loop {
        let b = origin + k * length;
        if b >= end - tol {
            break;
        }
        cuts.push(b);
        k += 1.0;
    }
    cuts.push(end);
    let mut pieces: Vec<(f64, f64)> = cuts.windows(2).map(|w| (w[0], w[1])).collect();
    if tail == Tail::Merge && pieces.len() > 1 {
        let short = |p: &(f64, f64)| p.1 - p.0 < 0.5 * length - tol;
        if short(&pieces[0]) {
            let first = pieces.remove(0);
            pieces[0].0 = first.0;
        }
        let n = pieces.len();
        if n > 1 && short(&pieces[n - 1]) {
            let last = pieces.pop().expect("n > 1");
            pieces[n - 2].1 = last.1;
        }
    }
    Ok(pieces.into_iter().map(|(from_m, to_m)| Interval { from_m, to_m, segment_id: None }).collect())
}

/// The checks of a run's intervals of `length` [m]: a length, finite
/// stations, at most `max_count` rows (`extra` beyond the whole intervals),
/// rows that advance. `Ok(false)`: the run has no length, so no interval.
fn check_grid(start: f64, end: f64, length: f64, extra: f64, max_count: u64) -> Result<bool, String> {
    if !(length > 0.0 && length.is_finite()) {
        return Err(format!("interval length {length}: must be a number > 0 m"));
    }
    if !(start.is_finite() && end.is_finite()) {
        return Err(format!("run from {start} m to {end} m: the stations are not finite"));
    }
    if !(end > start) {
        return Ok(false);
    }
    let count = ((end - start) / length).ceil() + extra;
    if !(count <= max_count as f64) {
        return Err(format!("{count:.3e} intervals of {length} m, more than the limit of {max_count} per run"));
    }
    // Every row must advance: at stations this large an interval shorter
    // than the f64 resolution would repeat the same bounds.
    let scale = start.abs().max(end.abs());
    if length <= scale * 4.0 * f64::EPSILON {
        return Err(format!("interval length {length} m is below the f64 resolution of stations near {scale:e} m"));
    }
    Ok(true)
}

/// Rounding allowance for "the run's end station lies in its last interval"
/// (relative, so that stations of hundreds of kilometres keep it).
fn end_tolerance(to_m: f64) -> f64 {
    1e-9 * to_m.abs().max(1.0)
}

/// Interval slot of each station, for sorted, non-overlapping intervals.
pub struct Locator<'a> {
    intervals: &'a [Interval],
}

impl<'a> Locator<'a> {
    pub fn new(intervals: &'a [Interval]) -> Self {
        Locator { intervals }
    }

    /// Slot whose `[from, to)` holds `x` (the run's last interval also holds
    /// its end station), or `NO_SLOT`.
    pub fn slot(&self, x: f64) -> u32 {
        let iv = self.intervals;
        let i = iv.partition_point(|v| v.from_m <= x);
        if i == 0 {
            return NO_SLOT;
        }
        let v = &iv[i - 1];
        let last = i == iv.len();
        if x < v.to_m || (last && x <= v.to_m + end_tolerance(v.to_m)) {
            (i - 1) as u32
        } else {
            NO_SLOT
        }
    }

    /// For each slot, the steps `k` in `0..n` (stations `x0 + k·dx`) that
    /// [`Locator::slot`] puts in it, as a half-open range (empty when none).
    /// O(1) per interval, no per-sample lookups (see [`Locator::range_of`]).
    pub fn index_ranges(&self, n: usize, x0: f64, dx: f64) -> Vec<std::ops::Range<usize>> {
        (0..self.intervals.len()).map(|i| self.range_of(i, n, x0, dx)).collect()
    }

    /// Interval i's range of [`Locator::index_ranges`]: each boundary is
    /// guessed from its station and then moved to the exact first step the
    /// comparison puts past it (the step a binary search finds; a season's
    /// continuous-IRI cells made binary searches 5 % of a job).
    #[inline]
    fn range_of(&self, i: usize, n: usize, x0: f64, dx: f64) -> std::ops::Range<usize> {
        let v = &self.intervals[i];
        let start = first_step_not(n, x0, dx, v.from_m, |x| x < v.from_m);
        self.range_from(i, start, n, x0, dx)
    }

    /// Interval i's range given its first step `start`.
    #[inline]
    fn range_from(&self, i: usize, start: usize, n: usize, x0: f64, dx: f64) -> std::ops::Range<usize> {
        let v = &self.intervals[i];
        let end = if i + 1 == self.intervals.len() {
            let to = v.to_m + end_tolerance(v.to_m);
            first_step_not(n, x0, dx, to, |x| x <= to)
        } else {
            first_step_not(n, x0, dx, v.to_m, |x| x < v.to_m)
        };
        start..end.max(start)
    }

    /// Segments for `n` steps whose k-th step is at station `x0 + k·dx`.
    /// Only the intervals near the steps are looked at (a sub-run of a long
    /// run meets a few of its thousands of continuous-IRI cells).
    pub fn segments(&self, n: usize, x0: f64, dx: f64) -> Vec<Segment> {
        let iv = self.intervals;
        // Intervals ending a step or more before the first station, or
        // starting a step or more past the last, hold none of the steps.
        let (first_x, last_x) = (x0 - dx, x0 + n as f64 * dx);
        let lo = iv.partition_point(|v| v.to_m + end_tolerance(v.to_m) < first_x);
        let hi = iv.partition_point(|v| v.from_m <= last_x).max(lo);
        let mut out: Vec<Segment> = Vec::new();
        let mut t = 0usize;
        // Where the previous interval ends (its `to_m`, and its last step + 1).
        let mut previous: Option<(f64, usize)> = None;
        for slot in lo..hi {
            // An interval that starts where the previous one ends (cells, fixed
            // intervals) starts at the step that one's end found: the same comparison.
            let r = match previous {
                Some((to, end)) if to == iv[slot].from_m => self.range_from(slot, end, n, x0, dx),
                _ => self.range_of(slot, n, x0, dx),
            };
            previous = (slot + 1 < iv.len()).then_some((iv[slot].to_m, r.end));
            if r.is_empty() {
                continue;
            }
            if r.start > t {
                out.push(Segment { len: (r.start - t) as u32, slot: NO_SLOT });
            }
            out.push(Segment { len: r.len() as u32, slot: slot as u32 });
            t = r.end;
        }
        if n > t {
            out.push(Segment { len: (n - t) as u32, slot: NO_SLOT });
        }
        out
    }
}

/// The first k in 0..n for which `below(x0 + k·dx)` is false (stations
/// increase with k, so `below` is true and then false), found from the
/// guess k ≈ (at − x0)/dx and stepped to it.
#[inline(always)]
fn first_step_not(n: usize, x0: f64, dx: f64, at: f64, below: impl Fn(f64) -> bool) -> usize {
    // (Through i64: one instruction, where usize → f64 takes several; the
    // same value for every k < 2⁵³.)
    let x = |k: usize| x0 + k as i64 as f64 * dx;
    // Truncated, not rounded up (`ceil` is a libm call on baseline x86-64):
    // the loops below step it to the exact k. A NaN or negative guess is 0
    // (`as` saturates), one past the end is n.
    // (A guess: times the reciprocal, not divided.)
    let mut k = (((at - x0) * (1.0 / dx)) as usize).min(n);
    while k > 0 && !below(x(k - 1)) {
        k -= 1;
    }
    while k < n && below(x(k)) {
        k += 1;
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_ranges_agree_with_slot_lookup() {
        let mut iv = fixed(3.0, 250.0, 16.09344, 1000).unwrap();
        iv.remove(4); // a hole
        let loc = Locator::new(&iv);
        // Steps before, inside and past the intervals; a run starting inside them.
        for (x0, dx, n) in [(3.0, 0.25, 990), (0.0, 0.1524, 1700), (2.9, 0.0317, 7800), (50.0, 0.1, 500), (-20.0, 0.3, 3000)] {
            let ranges = loc.index_ranges(n, x0, dx);
            for k in 0..n {
                let slot = loc.slot(x0 + k as f64 * dx);
                let found = ranges.iter().position(|r| r.contains(&k)).map_or(NO_SLOT, |p| p as u32);
                assert_eq!(slot, found, "k = {k}, x = {}", x0 + k as f64 * dx);
            }
            let segs = loc.segments(n, x0, dx);
            assert_eq!(segs.iter().map(|s| s.len as usize).sum::<usize>(), n);
            // The segments (from the intervals near the steps) give each step the slot of the lookup.
            let mut k = 0;
            for seg in &segs {
                for j in k..k + seg.len as usize {
                    assert_eq!(seg.slot, loc.slot(x0 + j as f64 * dx), "segments: k = {j}");
                }
                k += seg.len as usize;
            }
        }
    }
}
