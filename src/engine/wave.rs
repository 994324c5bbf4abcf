//! Pass 2 in waves: batches of accumulate lanes that fit a backend's limits,
//! each with the record of whose blocks are whose: the CPU backend reduces a
//! lane's blocks per slot in f64 here; a GPU sums them per (lane, slot) on the
//! device (`reduce_blocks`, over the wave's [`Wave::spans`]) and reads back
//! one record each ([`Wave::from_records`]).

use super::plan::{self, LanePlan, Segment, NO_SLOT};
use super::Sums;
use crate::kernel::layout::{blocks_in, AccumulateLane, BlockSums, LaneSegment, ReduceSpan};

/// How much one pass-2 wave may hold.
#[derive(Debug, Clone, Copy)]
pub struct WaveLimits {
    pub max_lanes: usize,
    pub max_blocks: usize,
    /// Span of input one wave may read [f32 values].
    pub max_input: usize,
    pub max_segments: usize,
}

/// One lane's kept segments, reduced: (slot, sums) in step order.
pub type LaneSums = Vec<(u32, Sums)>;

/// Reduces one lane's blocks (in order) into the sums of its kept segments,
/// in f64. Every backend's blocks go through here.
fn reduce_lane(kept: &[KeptSegment], blocks: &[BlockSums]) -> LaneSums {
    let mut b = 0usize;
    kept.iter()
        .map(|k| {
            let n = k.blocks as usize;
            let s = Sums::from_blocks(k.steps as u64, &blocks[b..b + n]);
            b += n;
            (k.slot, s)
        })
        .collect()
}

/// Where a kept segment's blocks go.
#[derive(Debug, Clone, Copy)]
struct KeptSegment {
    slot: u32,
    steps: u32,
    blocks: u32,
}

/// A batch of pass-2 lanes with their segments; block indices start at 0.
pub struct Wave {
    /// Steps per block.
    pub block_len: u32,
    pub lanes: Vec<AccumulateLane>,
    pub segments: Vec<LaneSegment>,
    pub n_blocks: u32,
    /// Per lane: its series and variant, and its kept segments in order.
    owners: Vec<(usize, usize, Vec<KeptSegment>)>,
}

impl Wave {
    fn new(block_len: u32) -> Self {
        Wave { block_len, lanes: Vec::new(), segments: Vec::new(), n_blocks: 0, owners: Vec::new() }
    }

    /// Orders the lanes longest first (plan order among equals) and lays
    /// their blocks out in that order: a SIMD batch or a GPU subgroup of
    /// neighbouring lanes then runs lanes of one length, and the variant
    /// lanes of a chunk stay side by side.
    fn sort_by_length(&mut self) {
        let mut idx: Vec<usize> = (0..self.lanes.len()).collect();
        idx.sort_by_key(|&i| (std::cmp::Reverse(self.lanes[i].steps), i));
        let mut owners: Vec<Option<(usize, usize, Vec<KeptSegment>)>> = std::mem::take(&mut self.owners).into_iter().map(Some).collect();
        let old = std::mem::take(&mut self.lanes);
        let mut next = 0u32;
        for i in idx {
            let owner = owners[i].take().expect("each lane once");
            let mut lane = old[i];
            lane.first_block = next;
            next += owner.2.iter().map(|k| k.blocks).sum::<u32>();
            self.lanes.push(lane);
            self.owners.push(owner);
        }
        debug_assert_eq!(next, self.n_blocks);
    }
    /// Reduces the blocks of lanes `first..first + n` (`blocks` holds exactly theirs).
    pub fn reduce(&self, first: usize, n: usize, blocks: &[BlockSums]) -> Vec<LaneSums> {
        let base = self.lanes[first].first_block as usize;
        (first..first + n)
            .map(|i| {
                let start = self.lanes[i].first_block as usize - base;
                let end = self.lanes.get(i + 1).map_or(self.n_blocks as usize, |l| l.first_block as usize) - base;
                reduce_lane(&self.owners[i].2, &blocks[start..end])
            })
            .collect()
    }

    /// One span per kept segment of each lane (one lane, one output slot),
    /// lanes in wave order: the `reduce_blocks` stage's input.
    pub fn spans(&self) -> Vec<ReduceSpan> {
        let mut out = Vec::with_capacity(self.n_spans());
        for (lane, (_, _, kept)) in self.lanes.iter().zip(&self.owners) {
            let mut b = lane.first_block;
            for k in kept {
                out.push(ReduceSpan { first_block: b, blocks: k.blocks });
                b += k.blocks;
            }
        }
        out
    }

    /// Kept segments over all lanes: the records a GPU reads back.
    pub fn n_spans(&self) -> usize {
        self.owners.iter().map(|o| o.2.len()).sum()
    }

    /// Every lane's sums from one reduced record per span ([`Self::spans`] order), in f64.
    pub fn from_records(&self, records: &[BlockSums]) -> Vec<LaneSums> {
        debug_assert_eq!(records.len(), self.n_spans());
        let mut next = records.iter();
        self.owners
            .iter()
            .map(|(_, _, kept)| {
                kept.iter()
                    .map(|k| {
                        let rec = next.next().expect("one record per span");
                        (k.slot, Sums::from_blocks(k.steps as u64, std::slice::from_ref(rec)))
                    })
                    .collect()
            })
            .collect()
    }

    /// Per lane, in wave order: its series and variant in the plan.
    pub fn lane_owners(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.owners.iter().map(|(s, v, _)| (*s, *v))
    }

    /// First and one-past-last input value its lanes read.
    pub fn input_span(&self) -> (usize, usize) {
        let lo = self.lanes.iter().map(|l| l.input_start as usize).min().unwrap_or(0);
        let hi = self.lanes.iter().map(|l| (l.input_start + l.steps) as usize).max().unwrap_or(0);
        (lo, hi)
    }
}

/// Cuts the plan's pass-2 lanes into waves within the backend's limits.
pub(super) struct WaveBuilder<'a> {
    plan: &'a LanePlan,
    starts: &'a [Vec<[f64; 4]>],
    limits: WaveLimits,
    block_len: u32,
    /// Next lane: (series, chunk, variant).
    series: usize,
    chunk: usize,
    variant: usize,
    /// The current series' segments split by chunk, and per chunk its kept
    /// segments and block count (shared by all its variants).
    chunk_segments: Vec<Vec<Segment>>,
    kept: Vec<(Vec<KeptSegment>, u32)>,
}

impl<'a> WaveBuilder<'a> {
    pub(super) fn new(plan: &'a LanePlan, starts: &'a [Vec<[f64; 4]>], limits: WaveLimits, block_len: u32) -> Self {
        let mut w =
            WaveBuilder { plan, starts, limits, block_len, series: 0, chunk: 0, variant: 0, chunk_segments: Vec::new(), kept: Vec::new() };
        w.load_series();
        w
    }

    /// Moves to the next series with work (from `self.series` on).
    fn load_series(&mut self) {
        while let Some(s) = self.plan.series.get(self.series) {
            if s.len > 0 && !s.variants.is_empty() {
                self.chunk_segments = plan::split_segments(&s.segments, s.len, s.chunk);
                self.kept = self
                    .chunk_segments
                    .iter()
                    .map(|segs| {
                        let mut t = 0u32;
                        let mut kept = Vec::new();
                        for seg in segs {
                            if seg.slot != NO_SLOT {
                                kept.push(KeptSegment { slot: seg.slot, steps: seg.len, blocks: blocks_in(t, seg.len, self.block_len) });
                            }
                            t += seg.len;
                        }
                        let n = kept.iter().map(|k| k.blocks).sum();
                        (kept, n)
                    })
                    .collect();
                return;
            }
            self.series += 1;
        }
    }
}

impl Iterator for WaveBuilder<'_> {
    type Item = Wave;
    fn next(&mut self) -> Option<Wave> {
        let mut wave = Wave::new(self.block_len);
        let mut span: Option<(usize, usize)> = None;
        // The wave's copy of the current chunk's segments, once per chunk.
        let mut chunk_in_wave: Option<(usize, usize, u32)> = None;
        while let Some(s) = self.plan.series.get(self.series) {
            let r = s.chunk_range(self.chunk);
            let (kept, blocks) = &self.kept[self.chunk];
            let lo = s.input_start + r.start;
            let hi = s.input_start + r.end;
            let new_span = span.map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi)));
            let fits = wave.lanes.len() < self.limits.max_lanes
                && wave.n_blocks as usize + *blocks as usize <= self.limits.max_blocks
                && new_span.1 - new_span.0 <= self.limits.max_input
                && wave.segments.len() + self.chunk_segments[self.chunk].len() <= self.limits.max_segments;
            if !fits && !wave.lanes.is_empty() {
                break;
            }
            span = Some(new_span);
            let first_segment = match chunk_in_wave {
                Some((si, j, first)) if si == self.series && j == self.chunk => first,
                _ => {
                    let first = wave.segments.len() as u32;
                    let segs = &self.chunk_segments[self.chunk];
                    wave.segments.extend(segs.iter().map(|seg| LaneSegment { len: seg.len, keep: (seg.slot != NO_SLOT) as u32 }));
                    chunk_in_wave = Some((self.series, self.chunk, first));
                    first
                }
            };
            let nv = s.variants.len();
            let v = self.variant;
            wave.lanes.push(AccumulateLane {
                z0: self.starts[self.series][self.chunk * nv + v].map(|x| x as f32),
                input_start: lo as u32,
                steps: r.len() as u32,
                coeff: (s.coeff_start + v) as u32,
                first_segment,
                segment_count: self.chunk_segments[self.chunk].len() as u32,
                first_block: wave.n_blocks,
                _pad0: 0,
                _pad1: 0,
            });
            wave.n_blocks += blocks;
            wave.owners.push((self.series, v, kept.clone()));
            // Next lane: variants of a chunk first, then chunks, then series.
            self.variant += 1;
            if self.variant == nv {
                self.variant = 0;
                self.chunk += 1;
                if self.chunk == s.n_chunks() {
                    self.chunk = 0;
                    self.series += 1;
                    self.load_series();
                }
            }
        }
        if wave.lanes.is_empty() {
            return None;
        }
        wave.sort_by_length();
        Some(wave)
    }
}
