//! Pass 2's second stage, the CPU twin of `shaders/reduce_blocks.wgsl`: the
//! f32 blocks of each kept segment of a lane (one lane, one output slot) are
//! summed by a pairwise tree in a fixed order, so that a GPU reads back one
//! record per (lane, slot) instead of one per block. The twin reproduces the
//! shader bit for bit (additions and maxima only, in the same order: the
//! test `gpu_reduce_blocks_stage_matches_its_twin_bit_for_bit`).
//!
//! **Error.** Pairwise summation of m values in f32 is within
//! γ_d · Σ|bᵢ| of the exact sum, d = ⌈log₂ m⌉ the tree's depth and
//! γ_d = d·u/(1 − d·u), u = 2⁻²⁴ (Higham, *Accuracy and Stability of
//! Numerical Algorithms*, 2nd ed., §4.2). The longest slot one lane holds is
//! a whole chunk ([`crate::engine::plan::MAX_CHUNK`] = 2²⁰ steps) in blocks
//! of [`super::layout::CPU_BLOCK`] = 64 steps: m = 16 384, d = 14, a bound of
//! 8.3e-7 of Σ|bᵢ| ([`tree_error_bound`]); at the 0.1-mi intervals of a
//! 25-mm profile (26 blocks of 256 steps) it is 3.0e-7. The maxima are exact.
//! The CPU backend keeps its f64 reduction of the blocks.

use super::layout::{BlockSums, ReduceSpan};

/// Two blocks' sums as one: sums add, maxima take the larger.
#[inline]
pub fn combine(a: &BlockSums, b: &BlockSums) -> BlockSums {
    BlockSums {
        r: a.r + b.r,
        r2: a.r2 + b.r2,
        a2: a.a2 + b.a2,
        f: a.f + b.f,
        f2: a.f2 + b.f2,
        q4: a.q4 + b.q4,
        a_max: a.a_max.max(b.a_max),
        lift: a.lift.max(b.lift),
        q_max: a.q_max.max(b.q_max),
    }
}

/// The pairwise sum of `blocks`, computed in place as the shader does
/// (stride 1, 2, 4, …: block j takes block j + stride); the root is left in
/// `blocks[0]` and returned. An empty span sums to zero.
///
/// ```
/// use trri::kernel::layout::BlockSums;
/// use trri::kernel::reduce_blocks::reduce_span;
/// let mut b: Vec<BlockSums> = (1..=5).map(|k| BlockSums { r: k as f32, a_max: k as f32, ..Default::default() }).collect();
/// let s = reduce_span(&mut b);
/// assert_eq!((s.r, s.a_max), (15.0, 5.0)); // ((1+2)+(3+4))+5
/// ```
pub fn reduce_span(blocks: &mut [BlockSums]) -> BlockSums {
    let n = blocks.len();
    if n == 0 {
        return BlockSums::default();
    }
    let mut stride = 1;
    while stride < n {
        let mut j = 0;
        while j + stride < n {
            blocks[j] = combine(&blocks[j], &blocks[j + stride]);
            j += 2 * stride;
        }
        stride *= 2;
    }
    blocks[0]
}

/// The stage: `sums[i]` is the pairwise sum of span i's blocks (the blocks
/// are overwritten, as on the device).
pub fn reduce_blocks(spans: &[ReduceSpan], blocks: &mut [BlockSums], sums: &mut [BlockSums]) {
    for (span, out) in spans.iter().zip(sums.iter_mut()) {
        let lo = span.first_block as usize;
        *out = reduce_span(&mut blocks[lo..lo + span.blocks as usize]);
    }
}

/// The bound on the tree's error for `m` blocks, as a fraction of Σ|bᵢ|
/// (see the module's documentation).
///
/// ```
/// use trri::kernel::reduce_blocks::tree_error_bound;
/// assert_eq!(tree_error_bound(1), 0.0);
/// assert!((tree_error_bound(16_384) - 8.34e-7).abs() < 1e-9);
/// ```
pub fn tree_error_bound(m: usize) -> f64 {
    let depth = if m <= 1 { 0 } else { usize::BITS - (m - 1).leading_zeros() } as f64;
    let u = f64::from(f32::EPSILON) / 2.0;
    depth * u / (1.0 - depth * u)
}
