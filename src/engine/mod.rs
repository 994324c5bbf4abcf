//! The engine: executes a [`LanePlan`] on a backend. Both backends run the
//! same two kernel stages (pass 1: `settle`, pass 2: `accumulate`; WGSL in
//! `shaders/`, Rust twins in `kernel/`); this module does the host side that
//! they share: the f64 scan that turns chunk end states into true start
//! states, cutting pass 2 into waves that fit the backend, and the f64
//! reduction of block sums into per-slot [`Sums`].

pub mod cpu;
pub mod gpu;
pub mod plan;
pub mod sums;

pub use plan::{LanePlan, Segment, Variant, DEFAULT_CHUNK, NO_SLOT};
pub use sums::Sums;

use crate::kernel::isa::Isa;
use crate::kernel::layout::{blocks_in, AccumulateLane, BlockSums, LaneSegment, LaneState, SettleLane};
use gpu::{GpuContext, GpuError};

/// Where the lanes run.
#[derive(Clone)]
pub enum Backend {
    /// The Rust twins, SIMD across lanes, rayon across batches.
    Cpu(Isa),
    /// The WGSL shaders on a wgpu adapter.
    Gpu(std::sync::Arc<GpuContext>),
}

impl std::fmt::Debug for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.describe())
    }
}

impl Backend {
    /// The CPU backend with the instruction set this machine dispatches to.
    pub fn cpu() -> Self {
        Backend::Cpu(crate::kernel::isa::isa())
    }

    /// "cpu" or "gpu".
    pub fn kind(&self) -> &'static str {
        match self {
            Backend::Cpu(_) => "cpu",
            Backend::Gpu(_) => "gpu",
        }
    }

    /// What runs, for logs and `trri.config`: the ISA, or the adapter.
    pub fn describe(&self) -> String {
        match self {
            Backend::Cpu(isa) => format!("cpu ({isa:?}, {} threads)", rayon::current_num_threads()),
            Backend::Gpu(g) => format!("gpu ({})", g.describe()),
        }
    }

    /// Lanes a plan should have to keep this backend busy.
    pub fn target_lanes(&self) -> usize {
        match self {
            // A few batches per thread, for load balance.
            Backend::Cpu(isa) => 4 * rayon::current_num_threads() * isa.lanes(),
            Backend::Gpu(g) => g.target_lanes(),
        }
    }

    /// Steps per f32 block of pass 2 (see [`crate::kernel::layout::CPU_BLOCK`]).
    pub fn block_len(&self) -> u32 {
        match self {
            Backend::Cpu(_) => crate::kernel::layout::CPU_BLOCK,
            Backend::Gpu(g) => g.block_len(),
        }
    }

    fn limits(&self) -> WaveLimits {
        match self {
            Backend::Cpu(_) => WaveLimits { max_lanes: usize::MAX, max_blocks: CPU_WAVE_BLOCKS, max_input: usize::MAX },
            Backend::Gpu(g) => g.wave_limits(),
        }
    }

    fn settle(&self, input: &[f32], plan: &LanePlan, lanes: &[SettleLane]) -> Result<Vec<LaneState>, GpuError> {
        match self {
            Backend::Cpu(isa) => Ok(cpu::settle(*isa, input, &plan.coeffs, lanes)),
            Backend::Gpu(g) => g.settle(input, &plan.coeffs, lanes),
        }
    }

    /// Runs every wave's accumulate lanes and hands each wave with its lanes' reduced sums to `done`, in order.
    fn accumulate(
        &self,
        plan: &LanePlan,
        waves: &mut dyn Iterator<Item = Wave>,
        done: &mut dyn FnMut(Wave, Vec<LaneSums>),
    ) -> Result<(), GpuError> {
        match self {
            Backend::Cpu(isa) => {
                for wave in waves {
                    let sums = cpu::accumulate(*isa, &plan.input, &plan.coeffs, &wave);
                    done(wave, sums);
                }
                Ok(())
            }
            Backend::Gpu(g) => g.accumulate(&plan.input, &plan.coeffs, waves, done),
        }
    }
}

/// What the user asked for (`--backend`, `--adapter`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BackendChoice {
    /// A hardware GPU when there is one and the job is big enough, else the CPU.
    Auto,
    Cpu,
    /// A GPU adapter: the one named (a part of its name), else the preferred
    /// one (a CPU adapter such as llvmpipe only when there is no other).
    Gpu {
        adapter: Option<String>,
    },
}

/// Jobs with less input than this [bytes of inventory] stay on the CPU under
/// `auto`: the GPU's start-up (device, pipelines) would cost more than it saves.
pub const AUTO_GPU_MIN_INPUT_BYTES: u64 = 64 << 20;

/// The backend for `choice` and a job of `input_bytes`, and why it was chosen.
pub fn select(choice: &BackendChoice, input_bytes: u64) -> Result<(Backend, String), GpuError> {
    let env_adapter = std::env::var(gpu::ADAPTER_ENV).ok().filter(|s| !s.is_empty());
    match choice {
        BackendChoice::Cpu => Ok((Backend::cpu(), "--backend cpu".into())),
        BackendChoice::Gpu { adapter } => {
            let wanted = adapter.clone().or(env_adapter);
            let ctx = GpuContext::open(wanted.as_deref())?;
            Ok((Backend::Gpu(std::sync::Arc::new(ctx)), "--backend gpu".into()))
        }
        BackendChoice::Auto => {
            if let Some(w) = env_adapter {
                let ctx = GpuContext::open(Some(&w))?;
                return Ok((Backend::Gpu(std::sync::Arc::new(ctx)), format!("auto: {} names it", gpu::ADAPTER_ENV)));
            }
            if input_bytes < AUTO_GPU_MIN_INPUT_BYTES {
                return Ok((
                    Backend::cpu(),
                    format!("auto: input under {} MiB, too small to gain from a GPU", AUTO_GPU_MIN_INPUT_BYTES >> 20),
                ));
            }
            match GpuContext::open_hardware() {
                Ok(Some(ctx)) => Ok((Backend::Gpu(std::sync::Arc::new(ctx)), "auto: hardware GPU found".into())),
                Ok(None) => Ok((Backend::cpu(), "auto: no hardware GPU adapter (CPU adapters such as llvmpipe are not used)".into())),
                Err(e) => Ok((Backend::cpu(), format!("auto: GPU unusable ({e})"))),
            }
        }
    }
}

/// Blocks of one CPU wave (24 B each: 24 MiB), so that block sums of a
/// large fleet never pile up in memory.
const CPU_WAVE_BLOCKS: usize = 1 << 20;

/// How much one pass-2 wave may hold.
#[derive(Debug, Clone, Copy)]
pub struct WaveLimits {
    pub max_lanes: usize,
    pub max_blocks: usize,
    /// Span of input one wave may read [f32 values].
    pub max_input: usize,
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

    /// First and one-past-last input value its lanes read.
    pub fn input_span(&self) -> (usize, usize) {
        let lo = self.lanes.iter().map(|l| l.input_start as usize).min().unwrap_or(0);
        let hi = self.lanes.iter().map(|l| (l.input_start + l.steps) as usize).max().unwrap_or(0);
        (lo, hi)
    }
}

/// Errors of plan execution.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("the plan needs {0} values in one buffer, more than 32-bit lane offsets address; use a smaller --memory-gb")]
    TooLarge(usize),
}

/// Runs `plan` on `backend`: per series, per variant, the sums of each slot.
pub fn execute(backend: &Backend, plan: &LanePlan) -> Result<Vec<Vec<Vec<Sums>>>, EngineError> {
    if plan.input.len() >= u32::MAX as usize {
        return Err(EngineError::TooLarge(plan.input.len()));
    }
    let mut out: Vec<Vec<Vec<Sums>>> = plan.series.iter().map(|s| vec![vec![Sums::default(); s.n_slots]; s.variants.len()]).collect();

    // Pass 1: end state of every chunk but the last, from a zero state, over the settle window.
    let mut settle_lanes = Vec::new();
    for s in &plan.series {
        if s.len == 0 {
            continue;
        }
        for j in 0..s.n_chunks() - 1 {
            let r = s.chunk_range(j);
            for (v, var) in s.variants.iter().enumerate() {
                let steps = var.settle.min(r.len());
                let start = s.input_start + r.end - steps;
                settle_lanes.push(SettleLane {
                    input_start: start as u32,
                    steps: steps as u32,
                    coeff: (s.coeff_start + v) as u32,
                    _pad: 0,
                });
            }
        }
    }
    let ends = backend.settle(&plan.input, plan, &settle_lanes)?;

    // Scan: true start state of every chunk, in f64.
    let mut starts: Vec<Vec<[f64; 4]>> = Vec::with_capacity(plan.series.len());
    let mut e = 0usize;
    for s in &plan.series {
        let nv = s.variants.len();
        let n_chunks = if s.len == 0 { 0 } else { s.n_chunks() };
        let mut st = vec![[0.0f64; 4]; n_chunks * nv];
        let maps = s.chunk_maps();
        for (v, var) in s.variants.iter().enumerate() {
            let p = &maps[v];
            let mut x = var.z0;
            for j in 0..n_chunks {
                st[j * nv + v] = x;
                if j + 1 < n_chunks {
                    let end = ends[e + j * nv + v].z;
                    let mut next = [0.0; 4];
                    for i in 0..4 {
                        next[i] = end[i] as f64 + (0..4).map(|k| p[i][k] * x[k]).sum::<f64>();
                    }
                    x = next;
                }
            }
        }
        e += n_chunks.saturating_sub(1) * nv;
        starts.push(st);
    }

    // Pass 2 in waves; blocks reduced per lane, merged in lane order.
    let mut waves = WaveBuilder::new(plan, &starts, backend.limits(), backend.block_len());
    let mut done = |wave: Wave, per_lane: Vec<LaneSums>| {
        for ((si, v, _), sums) in wave.owners.iter().zip(per_lane) {
            for (slot, s) in sums {
                out[*si][*v][slot as usize].merge(&s);
            }
        }
    };
    backend.accumulate(plan, &mut waves, &mut done)?;
    Ok(out)
}

/// Cuts the plan's pass-2 lanes into waves within the backend's limits.
struct WaveBuilder<'a> {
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
    fn new(plan: &'a LanePlan, starts: &'a [Vec<[f64; 4]>], limits: WaveLimits, block_len: u32) -> Self {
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
                && new_span.1 - new_span.0 <= self.limits.max_input;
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
