//! Chunked two-pass integration (SPEC §7). The recursion is affine, so a
//! chunk's end state is `ST^C·x_start + r_chunk`: pass 1 finds every chunk's
//! response from a zero state, a short sequential f64 scan composes the chunk
//! maps into true start states, and pass 2 re-integrates every chunk from its
//! true start, accumulating per-slot sums. Both passes run lanes
//! (chunk × variant) in parallel.
//!
//! Pass 1 integrates only the last `settle` steps of a chunk: a damped
//! vehicle forgets its state (‖ST^settle‖∞ < 1e-9, far below f32 rounding), so
//! earlier inputs cannot change the chunk's end state. An undamped one (c = 0)
//! never forgets: `settle` is then capped at 2³⁰ steps, i.e. the whole chunk.

use rayon::prelude::*;

use super::lane::{integrate_batch, lanes_per_batch, Lane, LaneCoeffs, Segment};
use super::Sums;
use crate::model::discrete::mat_pow;
use crate::model::{Discrete, Vehicle};

/// Default chunk length [samples].
pub const DEFAULT_CHUNK: usize = 8192;

/// Memory tolerance for the pass-1 window.
const SETTLE_TOL: f64 = 1e-9;

/// One vehicle at one speed, discretised for the series' sample interval.
#[derive(Debug, Clone)]
pub struct Variant {
    pub coeffs: LaneCoeffs,
    pub st: [[f64; 4]; 4],
    /// Initial state at the series' start.
    pub z0: [f64; 4],
    /// Pass-1 window [steps].
    pub settle: usize,
}

impl Variant {
    pub fn new(vehicle: &Vehicle, d: &Discrete, z0: [f64; 4]) -> Self {
        Variant { coeffs: LaneCoeffs::new(d, vehicle), st: d.st, z0, settle: d.settle_steps(SETTLE_TOL, 1 << 30) }
    }
}

/// Chunk length for `n` steps and `variants` lanes per chunk: at least
/// `min_chunk`, and longer when there are lanes enough to keep every thread
/// busy (a few batches each), which shrinks pass 1's share of the work.
///
/// ```
/// use trri::kernel::chunked::auto_chunk;
/// assert_eq!(auto_chunk(1000, 1, 8192), 8192);
/// assert!(auto_chunk(16 << 20, 1, 8192) > 8192);
/// ```
pub fn auto_chunk(n: usize, variants: usize, min_chunk: usize) -> usize {
    let target_lanes = 4 * rayon::current_num_threads() * lanes_per_batch();
    let chunks = target_lanes.div_ceil(variants.max(1)).max(1);
    min_chunk.max(1).max(n.div_ceil(chunks))
}

/// Splits `segments` (covering `0..n`) at multiples of `chunk`.
fn split_segments(segments: &[Segment], n: usize, chunk: usize) -> Vec<Vec<Segment>> {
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

/// Integrates `series` (slopes) for every variant and returns, per variant,
/// the sums of each of `n_slots` slots. `segments` must cover the series.
pub fn integrate_series(series: &[f32], variants: &[Variant], segments: &[Segment], n_slots: usize, chunk: usize) -> Vec<Vec<Sums>> {
    let n = series.len();
    let chunk = chunk.max(1);
    let mut out = vec![vec![Sums::default(); n_slots]; variants.len()];
    if n == 0 || variants.is_empty() {
        return out;
    }
    let n_chunks = n.div_ceil(chunk);
    let range = |j: usize| j * chunk..((j + 1) * chunk).min(n);
    let batch = lanes_per_batch();

    // Pass 1: end state of every chunk but the last, from a zero state.
    let pass1: Vec<(usize, usize)> = (0..n_chunks - 1).flat_map(|j| (0..variants.len()).map(move |v| (j, v))).collect();
    let ends: Vec<[f32; 4]> = pass1
        .par_chunks(batch)
        .flat_map_iter(|group| {
            let lanes: Vec<Lane> = group
                .iter()
                .map(|&(j, v)| {
                    let r = range(j);
                    let start = r.end - variants[v].settle.min(r.len());
                    Lane { input: &series[start..r.end], coeffs: &variants[v].coeffs, z0: [0.0; 4], segments: &[] }
                })
                .collect();
            integrate_batch(&lanes).end_states
        })
        .collect();

    // Scan: true start state of every chunk, in f64.
    let mut starts = vec![[0.0f64; 4]; n_chunks * variants.len()];
    for (v, var) in variants.iter().enumerate() {
        let p = mat_pow(&var.st, chunk);
        let mut x = var.z0;
        for j in 0..n_chunks {
            starts[j * variants.len() + v] = x;
            if j + 1 < n_chunks {
                let e = ends[j * variants.len() + v];
                let mut next = [0.0; 4];
                for i in 0..4 {
                    next[i] = e[i] as f64 + (0..4).map(|k| p[i][k] * x[k]).sum::<f64>();
                }
                x = next;
            }
        }
    }

    // Pass 2: accumulate from the true start states.
    let chunk_segments = split_segments(segments, n, chunk);
    let lanes2: Vec<(usize, usize)> = (0..n_chunks).flat_map(|j| (0..variants.len()).map(move |v| (j, v))).collect();
    let results: Vec<Vec<(usize, u32, Sums)>> = lanes2
        .par_chunks(batch)
        .map(|group| {
            let lanes: Vec<Lane> = group
                .iter()
                .map(|&(j, v)| Lane {
                    input: &series[range(j)],
                    coeffs: &variants[v].coeffs,
                    z0: starts[j * variants.len() + v].map(|x| x as f32),
                    segments: &chunk_segments[j],
                })
                .collect();
            let res = integrate_batch(&lanes);
            res.sums.into_iter().map(|(l, slot, s)| (group[l].1, slot, s)).collect()
        })
        .collect();
    // Merge in lane order: the result does not depend on the schedule.
    for (v, slot, s) in results.into_iter().flatten() {
        out[v][slot as usize].merge(&s);
    }
    out
}
