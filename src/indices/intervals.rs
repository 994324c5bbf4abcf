//! Reporting units: fixed-length intervals or user segments, and the mapping
//! of a series' steps onto them.

use crate::kernel::{Segment, NO_SLOT};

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

/// Fixed intervals of `length` from `start`: a last partial interval is kept
/// when at least half as long (with its real end), else dropped (SPEC §10).
///
/// ```
/// let iv = trri::indices::intervals::fixed(100.0, 350.0, 100.0);
/// assert_eq!(iv.len(), 3); // 100–200, 200–300, 300–350 (half long: kept)
/// assert_eq!(iv[2].to_m, 350.0);
/// assert_eq!(trri::indices::intervals::fixed(0.0, 240.0, 100.0).len(), 2); // 40 m tail dropped
/// ```
pub fn fixed(start: f64, end: f64, length: f64) -> Vec<Interval> {
    let mut out = Vec::new();
    let mut k = 0u64;
    loop {
        let from = start + k as f64 * length;
        let to = start + (k + 1) as f64 * length;
        if to <= end + 1e-9 * length {
            out.push(Interval {
                from_m: from,
                to_m: to,
                segment_id: None,
            });
        } else {
            if end - from >= 0.5 * length - 1e-9 * length {
                out.push(Interval {
                    from_m: from,
                    to_m: end,
                    segment_id: None,
                });
            }
            break;
        }
        k += 1;
    }
    out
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
        if x < v.to_m || (last && x <= v.to_m + 1e-9) {
            (i - 1) as u32
        } else {
            NO_SLOT
        }
    }

    /// Segments for `n` steps whose k-th step is at station `x0 + k·dx`.
    pub fn segments(&self, n: usize, x0: f64, dx: f64) -> Vec<Segment> {
        let mut out: Vec<Segment> = Vec::new();
        for k in 0..n {
            let slot = self.slot(x0 + k as f64 * dx);
            match out.last_mut() {
                Some(s) if s.slot == slot => s.len += 1,
                _ => out.push(Segment { len: 1, slot }),
            }
        }
        out
    }
}
