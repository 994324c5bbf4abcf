//! A plan executed on the GPU: pass 1 in waves, then pass 2 two waves in
//! flight (`accumulate` and `reduce_blocks` in one submission each), over the
//! context's pooled buffers.

use super::{GpuContext, GpuError, Pending, Pool};
use crate::engine::{LaneSums, Wave, WaveLimits};
use crate::kernel::layout::LaneCoeffs;
use crate::kernel::layout::{AccumulateLane, BlockSums, DispatchParams, LaneState, SettleLane};

impl GpuContext {
    /// Starts executing a plan: its coefficients uploaded, and its slopes
    /// once for both passes where they fit one binding (else each wave
    /// uploads its own span). The session holds the context's buffers
    /// until it ends.
    pub fn session(&self, input: &[f32], coeffs: &[LaneCoeffs]) -> PlanSession<'_> {
        let mut pool = self.lock_pool();
        self.counters.plan_in_flight(true);
        let coeffs_buf = self.buffer(&mut pool.coeffs, std::mem::size_of_val(coeffs) as u64);
        self.upload(&coeffs_buf.1, coeffs);
        let whole = (std::mem::size_of_val(input) as u64) <= self.binding_bytes();
        let input_buf = if whole {
            let b = self.buffer(&mut pool.input, std::mem::size_of_val(input) as u64);
            self.upload(&b.1, input);
            Some(b)
        } else {
            None
        };
        PlanSession { ctx: self, pool, coeffs: coeffs_buf, whole_input: input_buf }
    }
}

/// Steps of one wave's lanes, for the counters.
fn steps_of<'a>(steps: impl Iterator<Item = &'a u32>) -> u64 {
    steps.map(|&s| s as u64).sum()
}

/// A plan being executed on the GPU: the context's buffers, with the plan's
/// coefficients and (where they fit one binding) its slopes on the device.
pub struct PlanSession<'a> {
    ctx: &'a GpuContext,
    pool: std::sync::MutexGuard<'a, Pool>,
    coeffs: (u64, wgpu::Buffer),
    /// The whole plan's slopes, read by both passes; `None`: each wave uploads its span.
    whole_input: Option<(u64, wgpu::Buffer)>,
}

impl Drop for PlanSession<'_> {
    fn drop(&mut self) {
        self.ctx.counters.plan_in_flight(false);
    }
}

impl PlanSession<'_> {
    /// Pass-2 wave limits: with the slopes on the device, a wave's input span is unbounded.
    pub fn wave_limits(&self) -> WaveLimits {
        let w = self.ctx.wave_limits();
        if self.whole_input.is_some() {
            WaveLimits { max_input: usize::MAX, ..w }
        } else {
            w
        }
    }

    /// Pass 1 for every lane, in waves within the binding limits.
    pub fn settle(&mut self, input: &[f32], lanes: &[SettleLane]) -> Result<Vec<LaneState>, GpuError> {
        let ctx = self.ctx;
        let b = ctx.binding_bytes();
        let max_lanes = ((b / std::mem::size_of::<SettleLane>() as u64) as usize).min(ctx.max_dispatch_lanes());
        let max_input = if self.whole_input.is_some() { usize::MAX } else { (b / 4) as usize };
        let mut out = Vec::with_capacity(lanes.len());
        let mut i = 0;
        while i < lanes.len() {
            // Lanes come in plan order, so a wave's input is one short span.
            let (mut lo, mut hi) = (usize::MAX, 0usize);
            let mut j = i;
            while j < lanes.len() && j - i < max_lanes {
                let (start, end) = (lanes[j].input_start as usize, (lanes[j].input_start + lanes[j].steps) as usize);
                let (a, z) = (lo.min(start), hi.max(end));
                if j > i && z - a > max_input {
                    break;
                }
                (lo, hi) = (a, z);
                j += 1;
            }
            let pool = &mut *self.pool;
            let (input_buf, base) = match &self.whole_input {
                Some(whole) => (whole.clone(), 0),
                None => {
                    let buf = ctx.buffer(&mut pool.input, ((hi - lo) * 4) as u64);
                    ctx.upload(&buf.1, &input[lo..hi]);
                    (buf, lo as u32)
                }
            };
            let wave: Vec<SettleLane> = lanes[i..j].iter().map(|l| SettleLane { input_start: l.input_start - base, ..*l }).collect();
            let n = wave.len();
            ctx.counters.lane_steps(0, steps_of(wave.iter().map(|l| &l.steps)));
            let set = &mut pool.settle;
            let params = ctx.buffer(&mut set.params, 16);
            ctx.upload(&params.1, &[DispatchParams { lane_count: n as u32, ..Default::default() }]);
            let lanes_buf = ctx.buffer(&mut set.lanes, std::mem::size_of_val(&wave[..]) as u64);
            ctx.upload(&lanes_buf.1, &wave);
            let state_bytes = (n * std::mem::size_of::<LaneState>()) as u64;
            let states = ctx.buffer(&mut set.states, state_bytes);
            let readback = ctx.buffer(&mut set.readback, ctx.readback_bytes(state_bytes));
            let stamps = ctx.stamps(&mut set.stamps);
            let bind = ctx.bind(&mut set.bind, &ctx.settle, &[&params, &input_buf, &self.coeffs, &lanes_buf, &states]);
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("settle") });
            ctx.dispatch(&mut enc, &ctx.settle, &bind, n, stamps.as_ref().map(|s| (s, true, true)));
            let p = ctx.submit_readback(enc, &states.1, &readback.1, state_bytes, stamps.as_ref());
            out.extend(ctx.collect::<LaneState>(p, n, "pass 1 (settle)")?);
            i = j;
        }
        Ok(out)
    }

    /// Pass 2 for every wave, two in flight: while one computes, the next is
    /// uploaded and the one before is read back. Each wave is two
    /// dispatches in one submission (`accumulate`, then `reduce_blocks`) and
    /// one record read back per (lane, slot).
    pub fn accumulate(
        &mut self,
        input: &[f32],
        waves: &mut dyn Iterator<Item = Wave>,
        done: &mut dyn FnMut(Wave, Vec<LaneSums>),
    ) -> Result<(), GpuError> {
        let mut pending: Option<(Wave, Option<Pending>)> = None;
        for (k, wave) in waves.enumerate() {
            let submitted = self.submit_wave(k % 2, input, &wave);
            if let Some((w, p)) = pending.take() {
                self.finish_wave(w, p, done)?;
            }
            pending = Some((wave, submitted));
        }
        if let Some((w, p)) = pending {
            self.finish_wave(w, p, done)?;
        }
        Ok(())
    }

    /// Uploads and submits one wave in buffer set `slot`; `None` when it keeps nothing.
    fn submit_wave(&mut self, slot: usize, input: &[f32], wave: &Wave) -> Option<Pending> {
        let ctx = self.ctx;
        let spans = wave.spans();
        if spans.is_empty() {
            return None;
        }
        let pool = &mut *self.pool;
        let set = &mut pool.waves[slot];
        let (input_buf, base) = match &self.whole_input {
            Some(whole) => (whole.clone(), 0),
            None => {
                let (lo, hi) = wave.input_span();
                let buf = ctx.buffer(&mut set.input, ((hi - lo) * 4) as u64);
                ctx.upload(&buf.1, &input[lo..hi]);
                (buf, lo as u32)
            }
        };
        let lanes: Vec<AccumulateLane> = wave.lanes.iter().map(|l| AccumulateLane { input_start: l.input_start - base, ..*l }).collect();
        ctx.counters.lane_steps(steps_of(lanes.iter().map(|l| &l.steps)), 0);
        let acc_params = ctx.buffer(&mut set.accumulate_params, 16);
        ctx.upload(&acc_params.1, &[DispatchParams { lane_count: lanes.len() as u32, block_len: wave.block_len, ..Default::default() }]);
        let reduce_params = ctx.buffer(&mut set.reduce_params, 16);
        ctx.upload(&reduce_params.1, &[DispatchParams { lane_count: spans.len() as u32, block_len: wave.block_len, ..Default::default() }]);
        let lanes_buf = ctx.buffer(&mut set.lanes, std::mem::size_of_val(&lanes[..]) as u64);
        ctx.upload(&lanes_buf.1, &lanes);
        let seg_buf = ctx.buffer(&mut set.segments, std::mem::size_of_val(&wave.segments[..]) as u64);
        ctx.upload(&seg_buf.1, &wave.segments);
        let span_buf = ctx.buffer(&mut set.spans, std::mem::size_of_val(&spans[..]) as u64);
        ctx.upload(&span_buf.1, &spans);
        let blocks = ctx.buffer(&mut set.blocks, wave.n_blocks as u64 * std::mem::size_of::<BlockSums>() as u64);
        let record_bytes = (spans.len() * std::mem::size_of::<BlockSums>()) as u64;
        let records = ctx.buffer(&mut set.records, record_bytes);
        let readback = ctx.buffer(&mut set.readback, ctx.readback_bytes(record_bytes));
        let stamps = ctx.stamps(&mut set.stamps);
        let acc_bind =
            ctx.bind(&mut set.accumulate_bind, &ctx.accumulate, &[&acc_params, &input_buf, &self.coeffs, &lanes_buf, &seg_buf, &blocks]);
        let reduce_bind = ctx.bind(&mut set.reduce_bind, &ctx.reduce_blocks, &[&reduce_params, &span_buf, &blocks, &records]);
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("accumulate") });
        ctx.dispatch(&mut enc, &ctx.accumulate, &acc_bind, lanes.len(), stamps.as_ref().map(|s| (s, true, false)));
        ctx.dispatch(&mut enc, &ctx.reduce_blocks, &reduce_bind, spans.len(), stamps.as_ref().map(|s| (s, false, true)));
        Some(ctx.submit_readback(enc, &records.1, &readback.1, record_bytes, stamps.as_ref()))
    }

    /// Reads a wave's records back and hands its lanes' sums to `done`.
    fn finish_wave(&self, wave: Wave, p: Option<Pending>, done: &mut dyn FnMut(Wave, Vec<LaneSums>)) -> Result<(), GpuError> {
        let records = match p {
            Some(p) => self.ctx.collect::<BlockSums>(p, wave.n_spans(), "pass 2 (accumulate, reduce_blocks)")?,
            None => Vec::new(),
        };
        let start = std::time::Instant::now();
        let sums = wave.from_records(&records);
        self.ctx.counters.reduced(start.elapsed());
        done(wave, sums);
        Ok(())
    }
}
