//! The engine: executes a [`LanePlan`] on a backend. Both backends run the
//! same kernel stages (pass 1: `settle`, pass 2: `accumulate`; WGSL in
//! `shaders/`, Rust twins in `kernel/`); this module does the host side that
//! they share: the f64 scan that turns chunk end states into true start
//! states, cutting pass 2 into waves that fit the backend, and the f64
//! reduction into per-slot [`Sums`] (of block sums on the CPU; of one record
//! per lane and slot, summed on the device by `reduce_blocks`, on a GPU).
//! The spectral fleet
//! method's one stage (`spectral_response`) runs on the same backends.

pub mod counters;
pub mod cpu;
pub mod device_queue;
pub mod gpu;
pub mod plan;
pub mod reference;
pub mod sums;
mod wave;

pub use plan::{LanePlan, Segment, Variant, DEFAULT_CHUNK, NO_SLOT};
pub use sums::Sums;

use crate::kernel::isa::Isa;
use crate::kernel::layout::{LaneState, SettleLane, SpectralParams};
use gpu::{GpuContext, GpuError};
use wave::WaveBuilder;
pub use wave::{LaneSums, Wave, WaveLimits};

/// A wide fleet's chunks on a hardware GPU, in pass-1 windows: pass 1 costs
/// at most a quarter of pass 2 (docs/backends.md, the H100 model).
pub const HARDWARE_SETTLE_WINDOWS_PER_CHUNK: usize = 4;

/// Lane length on a CPU Vulkan adapter (half of llvmpipe's 65 535 loop iterations).
pub const LLVMPIPE_MAX_LANE_STEPS: usize = 1 << 15;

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

    /// The GPU context's counters so far (`None` on the CPU backend).
    pub fn gpu_counts(&self) -> Option<counters::GpuCounts> {
        match self {
            Backend::Cpu(_) => None,
            Backend::Gpu(g) => Some(g.counts()),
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
            Backend::Cpu(isa) => 8 * rayon::current_num_threads() * isa.lanes(),
            Backend::Gpu(g) => g.target_lanes(),
        }
    }

    /// Cuts `plan`'s series into chunks for this backend: lanes enough to
    /// keep it busy, none longer than it allows, and on a hardware GPU a wide
    /// fleet's chunks at least [`HARDWARE_SETTLE_WINDOWS_PER_CHUNK`] pass-1 windows long.
    pub fn fit_chunks(&self, plan: &mut LanePlan) {
        let windows = if self.fills_a_device() { HARDWARE_SETTLE_WINDOWS_PER_CHUNK } else { 0 };
        plan.fit_chunks_within(self.target_lanes(), self.max_lane_steps(), windows);
    }

    /// A hardware GPU, which wants groups as large as memory allows (to have lanes enough in flight).
    pub fn fills_a_device(&self) -> bool {
        matches!(self, Backend::Gpu(g) if g.adapter().is_hardware())
    }

    /// The most steps one lane may take on this backend: llvmpipe (Mesa's
    /// CPU Vulkan driver) ends every shader loop after 65 535 iterations
    /// (gallivm's loop limiter), so a longer lane silently loses its last
    /// steps there; lanes are cut into chunks of at most half that.
    pub fn max_lane_steps(&self) -> usize {
        match self {
            Backend::Cpu(_) => plan::MAX_CHUNK,
            Backend::Gpu(g) if g.adapter().is_hardware() => plan::MAX_CHUNK,
            Backend::Gpu(_) => LLVMPIPE_MAX_LANE_STEPS,
        }
    }

    /// Steps per f32 block of pass 2 (see [`crate::kernel::layout::CPU_BLOCK`]).
    pub fn block_len(&self) -> u32 {
        match self {
            Backend::Cpu(_) => crate::kernel::layout::CPU_BLOCK,
            Backend::Gpu(g) => g.block_len(),
        }
    }

    /// Starts executing `plan` (on a GPU: its coefficients and slopes uploaded).
    fn session<'a>(&'a self, plan: &LanePlan) -> Session<'a> {
        match self {
            Backend::Cpu(isa) => Session::Cpu(*isa),
            Backend::Gpu(g) => Session::Gpu(g.session(&plan.input, &plan.coeffs)),
        }
    }
}

/// A plan being executed on a backend.
enum Session<'a> {
    Cpu(Isa),
    Gpu(gpu::PlanSession<'a>),
}

impl Session<'_> {
    fn limits(&self) -> WaveLimits {
        match self {
            Session::Cpu(_) => {
                WaveLimits { max_lanes: usize::MAX, max_blocks: CPU_WAVE_BLOCKS, max_input: usize::MAX, max_segments: usize::MAX }
            }
            Session::Gpu(g) => g.wave_limits(),
        }
    }

    fn settle(&mut self, plan: &LanePlan, lanes: &[SettleLane]) -> Result<Vec<LaneState>, GpuError> {
        match self {
            Session::Cpu(isa) => Ok(cpu::settle(*isa, &plan.input, &plan.coeffs, lanes)),
            Session::Gpu(g) => g.settle(&plan.input, lanes),
        }
    }

    /// Runs every wave's accumulate lanes and hands each wave with its lanes' reduced sums to `done`, in order.
    fn accumulate(
        &mut self,
        plan: &LanePlan,
        waves: &mut dyn Iterator<Item = Wave>,
        done: &mut dyn FnMut(Wave, Vec<LaneSums>),
    ) -> Result<(), GpuError> {
        match self {
            Session::Cpu(isa) => {
                for wave in waves {
                    let sums = cpu::accumulate(*isa, &plan.input, &plan.coeffs, &wave);
                    done(wave, sums);
                }
                Ok(())
            }
            Session::Gpu(g) => g.accumulate(&plan.input, waves, done),
        }
    }
}

impl Backend {
    /// The spectral method's response variances (`power` rows × nodes times
    /// `weights` nodes × cols), on this backend's twin of `spectral_response`.
    pub fn spectral_response(&self, params: &SpectralParams, power: &[f32], weights: &[f32]) -> Result<Vec<f32>, EngineError> {
        match self {
            Backend::Cpu(_) => Ok(crate::kernel::spectral_response::spectral_response(params, power, weights)),
            Backend::Gpu(g) => Ok(g.spectral_response(params, power, weights)?),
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

/// What `--backend auto` weighs: a hardware GPU pays off once the CPU would
/// spend longer on pass 2 than the GPU takes to start (device, pipelines),
/// [`GPU_STARTUP_S`]; the CPU does about [`CPU_LANE_STEPS_PER_CORE_S`]
/// lane-steps per second per core through a whole job.
pub fn auto_gpu_min_lane_steps(cores: usize) -> u64 {
    (GPU_STARTUP_S * CPU_LANE_STEPS_PER_CORE_S * cores.max(1) as f64) as u64
}

/// A GPU context's start-up [s]: llvmpipe opens in 0.10–0.15 s here (the
/// figure `trri bench` prints as "opened in"); a hardware driver compiling four
/// pipelines for the first time is taken to need up to 0.5 s (not measured
/// here: no hardware GPU was lent; the device script prints it).
pub const GPU_STARTUP_S: f64 = 0.5;

/// Pass-2 lane-steps per second per core of the CPU backend through a whole
/// job, settle pass included (`trri bench --backend cpu`, Zen 3, AVX2: 0.9 G/s on 2 cores).
pub const CPU_LANE_STEPS_PER_CORE_S: f64 = 0.45e9;

/// The backend for `choice` and a job of about `lane_steps` pass-2 lane-steps, and why it was chosen.
pub fn select(choice: &BackendChoice, lane_steps: u64) -> Result<(Backend, String), GpuError> {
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
            let min = auto_gpu_min_lane_steps(rayon::current_num_threads());
            if lane_steps < min {
                return Ok((
                    Backend::cpu(),
                    format!(
                        "auto: {:.2e} lane-steps, under the {:.1e} at which a GPU's start-up pays off on {} cores",
                        lane_steps as f64,
                        min as f64,
                        rayon::current_num_threads()
                    ),
                ));
            }
            match GpuContext::open_hardware() {
                Ok(Some(ctx)) => {
                    Ok((Backend::Gpu(std::sync::Arc::new(ctx)), format!("auto: hardware GPU found, {:.2e} lane-steps", lane_steps as f64)))
                }
                Ok(None) => Ok((Backend::cpu(), "auto: no hardware GPU adapter (CPU adapters such as llvmpipe are not used)".into())),
                Err(e) => Ok((Backend::cpu(), format!("auto: GPU unusable ({e})"))),
            }
        }
    }
}

/// Blocks of one CPU wave (36 B each: 36 MiB), so that block sums of a
/// large fleet never pile up in memory.
const CPU_WAVE_BLOCKS: usize = 1 << 20;

/// Errors of plan execution.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("the plan needs {0} values in one buffer, more than 32-bit lane offsets address; use a smaller --memory-gb")]
    TooLarge(usize),
    #[error(transparent)]
    Interrupted(#[from] crate::interrupt::Interrupted),
    #[error("the GPU's host thread stopped before it answered (an internal error: please report it with the command line)")]
    DeviceThread,
}

/// Runs `plan` on `backend`: per series, per variant, the sums of each slot;
/// `cancel` is polled between the passes and the waves.
pub fn execute(backend: &Backend, plan: &LanePlan, cancel: &crate::interrupt::Cancel) -> Result<device_queue::PlanSums, EngineError> {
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
    cancel.check()?;
    let mut session = backend.session(plan);
    let ends = session.settle(plan, &settle_lanes)?;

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
    let mut waves = WaveBuilder::new(plan, &starts, session.limits(), backend.block_len());
    let mut done = |wave: Wave, per_lane: Vec<LaneSums>| {
        for ((si, v), sums) in wave.lane_owners().zip(per_lane) {
            for (slot, s) in sums {
                out[si][v][slot as usize].merge(&s);
            }
        }
    };
    // A stop request ends the waves early; the partial sums are then discarded.
    let mut until_stopped = std::iter::from_fn(|| if cancel.check().is_ok() { waves.next() } else { None });
    session.accumulate(plan, &mut until_stopped, &mut done)?;
    drop(session);
    cancel.check()?;
    Ok(out)
}
