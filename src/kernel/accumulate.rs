//! Pass 2, the CPU twin of `shaders/accumulate.wgsl`: each lane integrates
//! its slopes from its true start state and writes plain f32 sums of the
//! response signals per block (a block ends every `block_len` steps from the
//! lane's start and where a segment ends). The host reduces blocks in f64,
//! the same way for every backend. N lanes run side by side, left-aligned;
//! the steps past a shorter lane's end are integrated and discarded.

use super::isa::{Isa, AVX512_LANES};
use super::lane_step::{Fused, LanesN, MulAdd, Separate};
use super::layout::{AccumulateLane, BlockSums, LaneCoeffs, LaneSegment};
use super::transpose::{self, fill_tile, Interleave, TILE};

/// Runs up to `isa.lanes()` lanes, writing lane k's j-th kept block to
/// `out[lanes[k].first_block + j - block_base]`.
#[allow(clippy::too_many_arguments)] // the stage's bindings, as the WGSL twin has them
pub fn accumulate(
    isa: Isa,
    input: &[f32],
    coeffs: &[LaneCoeffs],
    lanes: &[AccumulateLane],
    segments: &[LaneSegment],
    block_len: u32,
    out: &mut [BlockSums],
    block_base: u32,
) {
    let b = Blocks { len: block_len as usize, base: block_base };
    match isa.supported() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `supported` only returns what the CPU reports.
        Isa::Avx512 => unsafe { accumulate_avx512(input, coeffs, lanes, segments, out, b) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        Isa::Avx2 => unsafe { accumulate_avx2(input, coeffs, lanes, segments, out, b) },
        _ => accumulate_n::<8, Separate, transpose::Scalar>(input, coeffs, lanes, segments, out, b),
    }
}

/// Block length, and the block index of `out[0]`.
#[derive(Clone, Copy)]
struct Blocks {
    len: usize,
    base: u32,
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn accumulate_avx512(i: &[f32], c: &[LaneCoeffs], l: &[AccumulateLane], s: &[LaneSegment], o: &mut [BlockSums], b: Blocks) {
    accumulate_n::<AVX512_LANES, Fused, transpose::Avx512>(i, c, l, s, o, b)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn accumulate_avx2(i: &[f32], c: &[LaneCoeffs], l: &[AccumulateLane], s: &[LaneSegment], o: &mut [BlockSums], b: Blocks) {
    accumulate_n::<16, Fused, transpose::Avx2>(i, c, l, s, o, b)
}

/// Every lane's place in its segments, as arrays over the lanes: a step
/// run ends wherever some lane's segment ends, and where lanes have
/// boundaries of their own (a series of one vehicle cut into short pieces,
/// `--continuous`) that is every few steps, so finding the next one and
/// the lanes it ends is a loop over plain arrays, not over lane structs.
struct Cursors<'a, const N: usize> {
    segments: [&'a [LaneSegment]; N],
    next: [usize; N],
    /// Steps left in each lane's current segment (`usize::MAX` past its last one).
    left: [usize; N],
    /// Bit l: lane l's current segment is kept.
    keep: u64,
}

impl<'a, const N: usize> Cursors<'a, N> {
    fn new(segments: [&'a [LaneSegment]; N]) -> Self {
        let mut c = Cursors { segments, next: [0; N], left: [0; N], keep: 0 };
        for l in 0..N {
            c.advance(l);
        }
        c
    }

    /// Lane l moves on to its next segment of any length.
    fn advance(&mut self, l: usize) {
        let segs = self.segments[l];
        let mut next = self.next[l];
        while next < segs.len() && segs[next].len == 0 {
            next += 1;
        }
        match segs.get(next) {
            Some(s) => {
                self.left[l] = s.len as usize;
                self.keep = self.keep & !(1 << l) | u64::from(s.keep != 0) << l;
                self.next[l] = next + 1;
            }
            None => {
                self.left[l] = usize::MAX;
                self.keep &= !(1 << l);
                self.next[l] = next;
            }
        }
    }

    /// Steps until some lane's segment ends.
    #[inline(always)]
    fn shortest(&self) -> usize {
        self.left.iter().copied().fold(usize::MAX, usize::min)
    }

    /// Takes `run` steps off every lane; the lanes whose segment ended (bit l).
    #[inline(always)]
    fn take(&mut self, run: usize) -> u64 {
        let mut ended = 0u64;
        for (l, left) in self.left.iter_mut().enumerate() {
            // usize::MAX stays far above any run.
            *left = left.wrapping_sub(run);
            ended |= u64::from(*left == 0) << l;
        }
        ended
    }
}

/// The set bits of `mask`, lowest first.
#[inline(always)]
fn lanes_of(mut mask: u64) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (mask != 0).then(|| {
            let l = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            l
        })
    })
}

#[inline(always)]
fn accumulate_n<const N: usize, M: MulAdd, X: Interleave<N>>(
    input: &[f32],
    coeffs: &[LaneCoeffs],
    lanes: &[AccumulateLane],
    segments: &[LaneSegment],
    out: &mut [BlockSums],
    blocks: Blocks,
) {
    assert!(blocks.len > 0, "block length must be > 0");
    assert!(lanes.len() <= N, "batch of {} lanes exceeds the kernel's {N}", lanes.len());
    let z0: Vec<[f32; 4]> = lanes.iter().map(|l| l.z0).collect();
    let mut k = LanesN::<N>::new(&lanes.iter().map(|l| &coeffs[l.coeff as usize]).collect::<Vec<_>>(), &z0);
    let steps = lanes.iter().map(|l| l.steps as usize).max().unwrap_or(0);
    let src: [&[f32]; N] = std::array::from_fn(|l| {
        lanes.get(l).map_or(&[][..], |lane| &input[lane.input_start as usize..(lane.input_start + lane.steps) as usize])
    });
    let mut cursors = Cursors::<N>::new(std::array::from_fn(|l| match lanes.get(l) {
        Some(lane) => &segments[lane.first_segment as usize..(lane.first_segment + lane.segment_count) as usize],
        None => &[][..],
    }));
    // Where each lane's next kept block goes in `out`.
    let mut next_block: [usize; N] = std::array::from_fn(|l| lanes.get(l).map_or(0, |lane| (lane.first_block - blocks.base) as usize));
    let mut tile = [[0.0f32; N]; TILE];
    let mut t0 = 0;
    while t0 < steps {
        let len = TILE.min(steps - t0);
        // SAFETY: `accumulate_n` is instantiated with X only inside the
        // #[target_feature] function of X's instruction set.
        unsafe { fill_tile::<N, X>(&mut tile[..len], &src, &[0; N], t0) };
        let mut p = 0;
        while p < len {
            // Steps until the tile ends, a block ends or some lane's segment ends.
            let t = t0 + p;
            let to_block = blocks.len - t % blocks.len;
            let run = cursors.shortest().min(len - p).min(to_block);
            for row in &tile[p..p + run] {
                k.step::<M, true>(row);
            }
            let block_end = (t + run) % blocks.len == 0;
            let segment_end = cursors.take(run);
            // A block ends for every lane at a multiple of the block length, and for a lane where its segment ends.
            let ended = if block_end { (1u64 << N).wrapping_sub(1) | segment_end } else { segment_end };
            let kept = ended & cursors.keep;
            for l in lanes_of(kept) {
                out[next_block[l]] = LanesN::<N>::block_of(&k.acc, l);
                next_block[l] += 1;
            }
            for l in lanes_of(segment_end) {
                cursors.advance(l);
            }
            if ended != 0 {
                k.clear_blocks(ended);
            }
            p += run;
        }
        t0 += len;
    }
}
