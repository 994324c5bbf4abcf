//! The CPU backend: batches of lanes through the Rust twins of the shaders,
//! rayon across batches. Batches hold lanes of equal length where possible
//! (a batch runs as long as its longest lane); a lane's result does not
//! depend on which batch it ran in.

use rayon::prelude::*;

use super::{LaneSums, Wave};
use crate::kernel::isa::Isa;
use crate::kernel::layout::{BlockSums, LaneCoeffs, LaneState, SettleLane};
use crate::kernel::{accumulate as accumulate_stage, settle as settle_stage};

/// Lane indices ordered for batching: longest first, plan order within a
/// length (so the variant lanes of one chunk stay side by side and share
/// their input).
fn batch_order(steps: impl Iterator<Item = u32>) -> Vec<usize> {
    let mut order: Vec<(u32, usize)> = steps.enumerate().map(|(i, s)| (s, i)).collect();
    order.sort_by_key(|&(s, i)| (std::cmp::Reverse(s), i));
    order.into_iter().map(|(_, i)| i).collect()
}

/// Pass 1 for every lane: end states in lane order.
pub fn settle(isa: Isa, input: &[f32], coeffs: &[LaneCoeffs], lanes: &[SettleLane]) -> Vec<LaneState> {
    let order = batch_order(lanes.iter().map(|l| l.steps));
    let per_batch: Vec<(Vec<usize>, Vec<LaneState>)> = order
        .par_chunks(isa.lanes())
        .map(|idx| {
            let batch: Vec<SettleLane> = idx.iter().map(|&i| lanes[i]).collect();
            (idx.to_vec(), settle_stage::settle(isa, input, coeffs, &batch))
        })
        .collect();
    let mut out = vec![LaneState::default(); lanes.len()];
    for (idx, states) in per_batch {
        for (i, s) in idx.into_iter().zip(states) {
            out[i] = s;
        }
    }
    out
}

thread_local! {
    static BLOCKS: std::cell::RefCell<Vec<BlockSums>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Pass 2 for one wave: each lane's reduced sums. The wave's lanes come
/// longest first with their blocks in lane order ([`super::Wave`]), so
/// consecutive lanes form the batches; each batch's blocks are reduced by the
/// worker that wrote them, while they are still in cache.
pub fn accumulate(isa: Isa, input: &[f32], coeffs: &[LaneCoeffs], wave: &Wave) -> Vec<LaneSums> {
    let n = isa.lanes();
    let lanes = &wave.lanes;
    let batches: Vec<usize> = (0..lanes.len()).step_by(n).collect();
    let per_batch: Vec<Vec<LaneSums>> = batches
        .par_iter()
        .map(|&first| {
            let batch = &lanes[first..(first + n).min(lanes.len())];
            let end = lanes.get(first + n).map_or(wave.n_blocks, |l| l.first_block);
            // Each worker reuses its block buffer (fresh pages cost more than the reduction).
            BLOCKS.with_borrow_mut(|out| {
                out.clear();
                out.resize((end - batch[0].first_block) as usize, BlockSums::default());
                accumulate_stage::accumulate(isa, input, coeffs, batch, &wave.segments, wave.block_len, out, batch[0].first_block);
                wave.reduce(first, batch.len(), out)
            })
        })
        .collect();
    per_batch.into_iter().flatten().collect()
}
