//! The neutral lane plan of a group of runs: every slope series (a sub-run of
//! a wheel path, or TRRI's 6-in difference series) with its vehicle variants
//! and reporting segments, cut into chunks. Lanes are (series, chunk,
//! variant), in that order, so that the variant lanes of one chunk sit side
//! by side and share its input. Backends execute the lanes; the plan knows
//! nothing of files or backends.

use crate::kernel::layout::LaneCoeffs;
use crate::model::discrete::mat_pow;
use crate::model::{Discrete, Vehicle};

/// Accumulation target meaning "integrate, but keep nothing" (lead-in before
/// the first interval).
pub const NO_SLOT: u32 = u32::MAX;

/// Default (shortest) chunk length [samples].
pub const DEFAULT_CHUNK: usize = 8192;

/// Longest chunk [samples]: keeps one chunk's input far below any storage
/// binding limit (4 MiB of slopes).
pub const MAX_CHUNK: usize = 1 << 20;

/// Variants per series from which a hardware GPU lengthens chunks to a few
/// pass-1 windows ([`LanePlan::fit_chunks_within`]): each chunk then still
/// brings a warp of lanes.
pub const WIDE_FLEET_VARIANTS: usize = 32;

/// Memory tolerance of the pass-1 window: f32's unit roundoff (2⁻²⁴). The
/// chunk end state it leaves out is below the rounding of the f32 state itself.
pub const SETTLE_TOL: f64 = f32::EPSILON as f64 / 2.0;

/// A run of `len` consecutive steps whose sums go to output slot `slot`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    pub len: u32,
    pub slot: u32,
}

/// One vehicle at one speed, discretised for a series' sample interval.
#[derive(Debug, Clone)]
pub struct Variant {
    pub coeffs: LaneCoeffs,
    pub st: [[f64; 4]; 4],
    /// Initial state at the series' start.
    pub z0: [f64; 4],
    /// Pass-1 window [steps]: a damped vehicle forgets its state
    /// (‖ST^settle‖∞ < [`SETTLE_TOL`], f32's unit roundoff), so only the last
    /// `settle` steps of a chunk shape its end state. An undamped one (c = 0)
    /// never forgets: the window is then the whole chunk.
    pub settle: usize,
}

impl Variant {
    pub fn new(vehicle: &Vehicle, d: &Discrete, z0: [f64; 4]) -> Self {
        Variant { coeffs: LaneCoeffs::new(d, vehicle), st: d.st, z0, settle: d.settle_steps_cached(SETTLE_TOL, MAX_CHUNK) }
    }
}

/// One slope series of the plan.
#[derive(Debug, Clone)]
pub struct Series {
    /// Where the series starts in [`LanePlan::input`].
    pub input_start: usize,
    pub len: usize,
    /// First of its variants' coefficients in [`LanePlan::coeffs`].
    pub coeff_start: usize,
    pub variants: Vec<Variant>,
    /// Cover `0..len` in order.
    pub segments: Vec<Segment>,
    pub n_slots: usize,
    /// Chunk length [steps].
    pub chunk: usize,
}

impl Series {
    pub fn n_chunks(&self) -> usize {
        self.len.div_ceil(self.chunk)
    }
    /// Steps of chunk `j`, relative to the series' start.
    pub fn chunk_range(&self, j: usize) -> std::ops::Range<usize> {
        j * self.chunk..((j + 1) * self.chunk).min(self.len)
    }
    /// `ST^chunk` of each variant (the chunk map's linear part), in f64.
    pub fn chunk_maps(&self) -> Vec<[[f64; 4]; 4]> {
        self.variants.iter().map(|v| mat_pow(&v.st, self.chunk)).collect()
    }
}

/// Everything a backend needs: the slopes of every series in one f32 buffer,
/// one coefficient record per (series, variant), and the series.
#[derive(Debug, Clone, Default)]
pub struct LanePlan {
    pub input: Vec<f32>,
    pub coeffs: Vec<LaneCoeffs>,
    pub series: Vec<Series>,
}

impl LanePlan {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a series and returns its index. `segments` must cover `slopes`;
    /// `chunk` is the shortest chunk, made longer when the plan's backend has
    /// lanes enough without it (see [`auto_chunk`]).
    pub fn add(&mut self, slopes: &[f32], variants: Vec<Variant>, segments: Vec<Segment>, n_slots: usize, chunk: usize) -> usize {
        self.add_from(|input| input.extend_from_slice(slopes), variants, segments, n_slots, chunk)
    }

    /// [`Self::add`] of the slopes `fill` appends to the plan's input (computed
    /// in place, not copied from a series of their own).
    pub fn add_from(
        &mut self,
        fill: impl FnOnce(&mut Vec<f32>),
        variants: Vec<Variant>,
        segments: Vec<Segment>,
        n_slots: usize,
        chunk: usize,
    ) -> usize {
        let input_start = self.input.len();
        fill(&mut self.input);
        let len = self.input.len() - input_start;
        debug_assert_eq!(segments.iter().map(|s| s.len as usize).sum::<usize>(), len, "segments must cover the series");
        let s = Series { input_start, len, coeff_start: self.coeffs.len(), variants, segments, n_slots, chunk: chunk.clamp(1, MAX_CHUNK) };
        self.coeffs.extend(s.variants.iter().map(|v| v.coeffs));
        self.series.push(s);
        self.series.len() - 1
    }

    /// Adds a series over the slopes series `over` already holds (no copy):
    /// other variants and reporting segments on the same input.
    pub fn add_over(&mut self, over: usize, variants: Vec<Variant>, segments: Vec<Segment>, n_slots: usize, chunk: usize) -> usize {
        let (input_start, len) = (self.series[over].input_start, self.series[over].len);
        debug_assert_eq!(segments.iter().map(|s| s.len as usize).sum::<usize>(), len, "segments must cover the series");
        let s = Series { input_start, len, coeff_start: self.coeffs.len(), variants, segments, n_slots, chunk: chunk.clamp(1, MAX_CHUNK) };
        self.coeffs.extend(s.variants.iter().map(|v| v.coeffs));
        self.series.push(s);
        self.series.len() - 1
    }

    /// Moves `other`'s series to the end of this plan; returns the index of its first series here.
    pub fn append(&mut self, other: LanePlan) -> usize {
        let base = self.series.len();
        let (input, coeffs) = (self.input.len(), self.coeffs.len());
        self.input.extend_from_slice(&other.input);
        self.coeffs.extend_from_slice(&other.coeffs);
        self.series.extend(other.series.into_iter().map(|mut s| {
            s.input_start += input;
            s.coeff_start += coeffs;
            s
        }));
        base
    }

    /// Lane-steps of pass 2 (every step of every series × variant).
    pub fn lane_steps(&self) -> u64 {
        self.series.iter().map(|s| (s.len * s.variants.len()) as u64).sum()
    }

    /// Lengthens each series' chunks so that the series alone would have
    /// about `target_lanes` lanes (never below its shortest chunk): longer
    /// chunks shrink pass 1's share of the work. Each series' chunks depend
    /// on that series only, not on the other runs that share its plan, so a
    /// run's numbers do not depend on how runs are grouped: a shard of a job
    /// (`--shard K/N`) computes every run bit for bit as the whole job does.
    pub fn fit_chunks(&mut self, target_lanes: usize) {
        self.fit_chunks_within(target_lanes, MAX_CHUNK, 0);
    }

    /// [`Self::fit_chunks`] with no chunk longer than `max_chunk` steps (a
    /// backend's limit on the steps one lane may take: see
    /// [`crate::engine::Backend::max_lane_steps`]), and, where
    /// `windows_per_chunk` > 0, every series of a wide fleet (at least
    /// [`WIDE_FLEET_VARIANTS`] variants) in chunks of at least that many of
    /// its longest pass-1 window: pass 1 then costs at most 1/`windows_per_chunk`
    /// of pass 2, where short chunks would settle almost every step twice
    /// (a hardware GPU, whose lanes such a fleet fills anyway).
    pub fn fit_chunks_within(&mut self, target_lanes: usize, max_chunk: usize, windows_per_chunk: usize) {
        // A series alone gets an eighth of the plan's target: a long run
        // alone still fills every SIMD lane of every thread, and a plan of
        // many series keeps its chunks long (each chunk costs pass-1 work).
        let per_series = target_lanes.div_ceil(8).max(1);
        for s in &mut self.series {
            let mut chunk = auto_chunk(s.len, s.variants.len(), s.chunk, per_series);
            if windows_per_chunk > 0 && s.variants.len() >= WIDE_FLEET_VARIANTS {
                let window = s.variants.iter().map(|v| v.settle).max().unwrap_or(0);
                chunk = chunk.max(window.saturating_mul(windows_per_chunk).min(s.len));
            }
            s.chunk = chunk.clamp(1, max_chunk.max(1));
        }
    }
}

/// Chunk length for `n` steps and `variants` lanes per chunk: at least
/// `min_chunk`, and longer while the series still has `target_lanes` lanes.
///
/// ```
/// use trri::engine::plan::auto_chunk;
/// assert_eq!(auto_chunk(1000, 1, 8192, 64), 8192);
/// assert_eq!(auto_chunk(1 << 20, 4, 8192, 64), 65536); // 16 chunks × 4 variants
/// ```
pub fn auto_chunk(n: usize, variants: usize, min_chunk: usize, target_lanes: usize) -> usize {
    let chunks = target_lanes.div_ceil(variants.max(1)).max(1);
    min_chunk.max(1).max(n.div_ceil(chunks)).min(MAX_CHUNK.max(min_chunk))
}

/// Splits `segments` (covering `0..n`) at multiples of `chunk`: the segments of each chunk.
pub fn split_segments(segments: &[Segment], n: usize, chunk: usize) -> Vec<Vec<Segment>> {
    let n_chunks = n.div_ceil(chunk);
    let mut out = vec![Vec::new(); n_chunks];
    let mut t = 0usize;
    for seg in segments {
        let mut left = seg.len as usize;
        while left > 0 {
            let j = t / chunk;
            let room = (j + 1) * chunk - t;
            let take = left.min(room);
            out[j].push(Segment { len: take as u32, slot: seg.slot });
            t += take;
            left -= take;
        }
    }
    debug_assert_eq!(t, n, "segments must cover the series");
    out
}
