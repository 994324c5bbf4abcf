//! The wgpu backend: one device and its compute pipelines per process,
//! buffers sized from the adapter's limits and kept from one dispatch, wave
//! and group to the next, a 2-D dispatch grid, and only the pass outputs read
//! back (chunk end states; one record per lane and output slot, summed on the
//! device by `reduce_blocks`). A plan's slopes are uploaded once for both
//! passes; the next pass-2 wave is uploaded and submitted before the previous
//! one is read back, so transfers overlap compute.

mod adapter;
mod pool;
mod session;

use std::sync::{Arc, Mutex};

pub use adapter::{adapters, AdapterSummary};
use adapter::{choose, summary};
use pool::{CachedBind, Pending, Pool, Pooled, Stamps};
pub use session::PlanSession;

use super::counters::{GpuCounters, GpuCounts};
use super::WaveLimits;
use crate::kernel::layout::{AccumulateLane, BlockSums, DispatchParams, ReduceSpan, SpectralParams, CPU_BLOCK, GPU_BLOCK, WORKGROUP_SIZE};

/// Environment variable naming the adapter (a case-insensitive part of its name), like `--adapter`.
pub const ADAPTER_ENV: &str = "TRRI_ADAPTER";

/// WGSL of pass 1: the shared step functions, then the stage.
pub const SETTLE_WGSL: &str = concat!(include_str!("../../../shaders/lane_step.wgsl"), "\n", include_str!("../../../shaders/settle.wgsl"));
/// WGSL of pass 2.
pub const ACCUMULATE_WGSL: &str =
    concat!(include_str!("../../../shaders/lane_step.wgsl"), "\n", include_str!("../../../shaders/accumulate.wgsl"));
/// WGSL of pass 2's second stage (the device-side reduction).
pub const REDUCE_BLOCKS_WGSL: &str =
    concat!(include_str!("../../../shaders/lane_step.wgsl"), "\n", include_str!("../../../shaders/reduce_blocks.wgsl"));
/// WGSL of the spectral method's response stage (self-contained).
pub const SPECTRAL_RESPONSE_WGSL: &str = include_str!("../../../shaders/spectral_response.wgsl");

/// Plans a context executes at once (each with its own buffers): one
/// uploads, settles and scans while the other's pass 2 runs.
pub const PLANS_IN_FLIGHT: usize = 2;

/// Lanes a hardware GPU's plan aims at (see [`GpuContext::target_lanes`]).
pub const HARDWARE_TARGET_LANES: usize = 1 << 19;

/// Most block sums one wave writes on the device (36 B each: 288 MiB), whatever the adapter allows.
const MAX_WAVE_BLOCKS: u64 = 8 << 20;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found (wgpu's Vulkan backend saw none); install a Vulkan driver (on Debian: mesa-vulkan-drivers and libvulkan1), or use --backend cpu")]
    NoAdapter,
    #[error(
        "no GPU adapter matches '{wanted}' (--adapter or {ADAPTER_ENV}); adapters found: {found}; name one of them, or use --backend cpu"
    )]
    NoMatch { wanted: String, found: String },
    #[error("GPU adapter '{adapter}': could not open a device: {source}")]
    Device {
        adapter: String,
        #[source]
        source: wgpu::RequestDeviceError,
    },
    #[error("GPU adapter '{adapter}': {what}")]
    Runtime { adapter: String, what: String },
}

/// One device, its queue, the pipelines and the buffers they reuse.
pub struct GpuContext {
    adapter: AdapterSummary,
    device: wgpu::Device,
    queue: wgpu::Queue,
    limits: wgpu::Limits,
    settle: wgpu::ComputePipeline,
    accumulate: wgpu::ComputePipeline,
    reduce_blocks: wgpu::ComputePipeline,
    spectral_response: wgpu::ComputePipeline,
    /// The first error wgpu reported outside an explicit check.
    error: Arc<Mutex<Option<String>>>,
    /// Steps per pass-2 block.
    block_len: u32,
    /// Largest buffer one binding gets [bytes] (the adapter's limit, or less for tests).
    binding_limit: u64,
    /// Buffers and bind groups kept from one dispatch, wave and group to the
    /// next: one set per plan in flight ([`PLANS_IN_FLIGHT`]).
    pools: [Mutex<Pool>; PLANS_IN_FLIGHT],
    /// What this context has moved and made.
    counters: GpuCounters,
    /// Nanoseconds per timestamp tick, where the adapter has timestamp queries.
    timestamp_period_ns: Option<f64>,
}

impl GpuContext {
    /// Opens the adapter `wanted` names (else the preferred one, a CPU
    /// adapter such as llvmpipe only when there is no other).
    pub fn open(wanted: Option<&str>) -> Result<GpuContext, GpuError> {
        match choose(wanted, false)? {
            Some(a) => Self::with_adapter(a),
            None => Err(GpuError::NoAdapter),
        }
    }

    /// Opens the preferred hardware adapter, if there is one (for `--backend auto`).
    pub fn open_hardware() -> Result<Option<GpuContext>, GpuError> {
        choose(None, true)?.map(Self::with_adapter).transpose()
    }

    fn with_adapter(adapter: wgpu::Adapter) -> Result<GpuContext, GpuError> {
        let info = summary(&adapter);
        // Ask for everything the adapter offers: the storage-binding and
        // buffer limits size the batches.
        let limits = adapter.limits();
        // Timestamp queries, where the adapter has them, time the device's work (the counters' device time).
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let required_features = if timestamps { wgpu::Features::TIMESTAMP_QUERY } else { wgpu::Features::empty() };
        let desc = wgpu::DeviceDescriptor { label: Some("trri"), required_limits: limits.clone(), required_features, ..Default::default() };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&desc)).map_err(|source| GpuError::Device { adapter: info.name.clone(), source })?;
        let error = Arc::new(Mutex::new(None));
        let sink = error.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            let mut slot = sink.lock().unwrap_or_else(|p| p.into_inner());
            slot.get_or_insert_with(|| e.to_string());
        }));
        let pipeline = |name: &str, src: &str| {
            let module = device
                .create_shader_module(wgpu::ShaderModuleDescriptor { label: Some(name), source: wgpu::ShaderSource::Wgsl(src.into()) });
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(name),
                layout: None,
                module: &module,
                entry_point: Some(name),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let settle = pipeline("settle", SETTLE_WGSL);
        let accumulate = pipeline("accumulate", ACCUMULATE_WGSL);
        let reduce_blocks = pipeline("reduce_blocks", REDUCE_BLOCKS_WGSL);
        let spectral_response = pipeline("spectral_response", SPECTRAL_RESPONSE_WGSL);
        // A CPU adapter shares the host's memory: it keeps the CPU backend's blocks.
        let block_len = if info.is_hardware() { GPU_BLOCK } else { CPU_BLOCK };
        let binding_limit = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        let timestamp_period_ns = timestamps.then(|| queue.get_timestamp_period() as f64);
        let ctx = GpuContext {
            adapter: info,
            device,
            queue,
            limits,
            settle,
            accumulate,
            reduce_blocks,
            spectral_response,
            error,
            block_len,
            binding_limit,
            pools: std::array::from_fn(|_| Mutex::new(Pool::default())),
            counters: GpuCounters::default(),
            timestamp_period_ns,
        };
        ctx.check("building the compute pipelines")?;
        Ok(ctx)
    }

    /// Steps per pass-2 block.
    pub fn block_len(&self) -> u32 {
        self.block_len
    }

    /// The same device with another block length (tests compare lengths).
    pub fn with_block_len(mut self, block_len: u32) -> Self {
        self.block_len = block_len.max(1);
        self
    }

    /// The same device with smaller buffers per binding (tests: many waves).
    pub fn with_binding_limit(mut self, bytes: u64) -> Self {
        self.binding_limit = self.binding_limit.min(bytes.max(4096));
        self
    }

    pub fn adapter(&self) -> &AdapterSummary {
        &self.adapter
    }

    pub fn describe(&self) -> String {
        self.adapter.to_string()
    }

    /// Lanes to keep the device busy: a CPU adapter wants few (like the CPU
    /// backend), a GPU enough to fill it several times over (an H100 holds
    /// 132 SMs × 2048 resident invocations = 270 336).
    pub fn target_lanes(&self) -> usize {
        if self.adapter.is_hardware() {
            HARDWARE_TARGET_LANES
        } else {
            16 * std::thread::available_parallelism().map_or(2, |n| n.get()) * WORKGROUP_SIZE as usize
        }
    }

    fn binding_bytes(&self) -> u64 {
        self.binding_limit
    }

    /// Lanes per dispatch: what the 2-D grid of workgroups can hold.
    fn max_dispatch_lanes(&self) -> usize {
        let d = self.limits.max_compute_workgroups_per_dimension as u64;
        (d * d * WORKGROUP_SIZE as u64).min(u32::MAX as u64) as usize
    }

    /// Pass-2 wave limits when each wave brings its own input span.
    pub fn wave_limits(&self) -> WaveLimits {
        let b = self.binding_bytes();
        WaveLimits {
            max_lanes: ((b / std::mem::size_of::<AccumulateLane>() as u64) as usize).min(self.max_dispatch_lanes()),
            max_blocks: (b / std::mem::size_of::<BlockSums>() as u64).min(MAX_WAVE_BLOCKS) as usize,
            max_input: (b / 4) as usize,
            max_segments: (b / std::mem::size_of::<crate::kernel::layout::LaneSegment>() as u64) as usize,
        }
    }

    fn check(&self, what: &str) -> Result<(), GpuError> {
        match self.error.lock().unwrap_or_else(|p| p.into_inner()).take() {
            Some(e) => Err(GpuError::Runtime { adapter: self.adapter.name.clone(), what: format!("{what}: {e}") }),
            None => Ok(()),
        }
    }

    fn runtime(&self, what: &str, e: impl std::fmt::Display) -> GpuError {
        GpuError::Runtime { adapter: self.adapter.name.clone(), what: format!("{what}: {e}") }
    }

    /// The 2-D grid for `lanes` invocations.
    fn grid(&self, lanes: usize) -> (u32, u32) {
        let groups = lanes.div_ceil(WORKGROUP_SIZE as usize).max(1) as u64;
        let max = self.limits.max_compute_workgroups_per_dimension as u64;
        let x = groups.min(max);
        (x as u32, groups.div_ceil(x) as u32)
    }

    /// `pooled`'s buffer, at least `bytes` long.
    fn buffer(&self, pooled: &mut Pooled, bytes: u64) -> (u64, wgpu::Buffer) {
        pooled.at_least(&self.device, &self.counters, bytes, self.binding_limit)
    }

    /// Writes `data` at the start of `buffer` (queued before the next submission).
    fn upload<T: bytemuck::Pod>(&self, buffer: &wgpu::Buffer, data: &[T]) {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if !bytes.is_empty() {
            self.queue.write_buffer(buffer, 0, bytes);
            self.counters.uploaded(bytes.len() as u64);
        }
    }

    /// The bind group of `pipeline` over `buffers` (binding k = buffers[k]),
    /// made again only when one of them was.
    fn bind(&self, cache: &mut Option<CachedBind>, pipeline: &wgpu::ComputePipeline, buffers: &[&(u64, wgpu::Buffer)]) -> wgpu::BindGroup {
        let key: Vec<u64> = buffers.iter().map(|(id, _)| *id).collect();
        if let Some(c) = cache.as_ref().filter(|c| c.key == key) {
            return c.group.clone();
        }
        let entries: Vec<wgpu::BindGroupEntry<'_>> = buffers
            .iter()
            .enumerate()
            .map(|(k, (_, b))| wgpu::BindGroupEntry { binding: k as u32, resource: b.as_entire_binding() })
            .collect();
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        self.counters.bind_group_created();
        *cache = Some(CachedBind { key, group: group.clone() });
        group
    }

    /// A buffer set's timestamp queries (made on first use), where the adapter has them.
    fn stamps(&self, slot: &mut Option<Stamps>) -> Option<Stamps> {
        self.timestamp_period_ns?;
        if slot.is_none() {
            let set =
                self.device.create_query_set(&wgpu::QuerySetDescriptor { label: Some("trri"), ty: wgpu::QueryType::Timestamp, count: 2 });
            let resolve = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps"),
                size: 16,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            self.counters.buffer_created();
            *slot = Some(Stamps { set, resolve });
        }
        slot.clone()
    }

    /// Bytes a readback buffer needs for `bytes` of output and, where the
    /// adapter has them, the submission's two timestamps after it.
    fn readback_bytes(&self, bytes: u64) -> u64 {
        if self.timestamp_period_ns.is_some() {
            bytes.next_multiple_of(8) + 16
        } else {
            bytes
        }
    }

    /// Records one dispatch of `lanes` invocations into `enc`; `stamp`
    /// writes the start (`first`) and/or the end (`last`) of the pass.
    fn dispatch(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        bind: &wgpu::BindGroup,
        lanes: usize,
        stamp: Option<(&Stamps, bool, bool)>,
    ) {
        let timestamp_writes = stamp.map(|(s, first, last)| wgpu::ComputePassTimestampWrites {
            query_set: &s.set,
            beginning_of_pass_write_index: first.then_some(0),
            end_of_pass_write_index: last.then_some(1),
        });
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, bind, &[]);
        let (x, y) = self.grid(lanes);
        pass.dispatch_workgroups(x, y, 1);
        self.counters.dispatch();
    }

    /// Copies `bytes` of `from` into `readback` (with the timestamps after
    /// them, where `stamps`), submits `enc` and asks for the copy to be mapped.
    fn submit_readback(
        &self,
        mut enc: wgpu::CommandEncoder,
        from: &wgpu::Buffer,
        readback: &wgpu::Buffer,
        bytes: u64,
        stamps: Option<&Stamps>,
    ) -> Pending {
        enc.copy_buffer_to_buffer(from, 0, readback, 0, bytes);
        let mut mapped = bytes;
        let mut stamps_at = None;
        if let Some(s) = stamps {
            let at = bytes.next_multiple_of(8);
            enc.resolve_query_set(&s.set, 0..2, &s.resolve, 0);
            enc.copy_buffer_to_buffer(&s.resolve, 0, readback, at, 16);
            mapped = at + 16;
            stamps_at = Some(at);
        }
        let index = self.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        readback.map_async(wgpu::MapMode::Read, ..mapped, move |r| {
            let _ = tx.send(r);
        });
        Pending { index, readback: readback.clone(), bytes: mapped, stamps_at, rx }
    }

    /// Waits for a submitted dispatch and returns its `n` records. The
    /// caller is the engine's own thread, never a rayon worker (see
    /// `indices::analyze_runs`).
    fn collect<T: bytemuck::Pod>(&self, p: Pending, n: usize, what: &str) -> Result<Vec<T>, GpuError> {
        self.device.poll(wgpu::PollType::Wait { submission_index: Some(p.index), timeout: None }).map_err(|e| self.runtime(what, e))?;
        self.check(what)?;
        match p.rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(self.runtime(what, format!("reading results back: {e}"))),
            Err(_) => return Err(self.runtime(what, "reading results back: the map callback never ran")),
        }
        let bytes = n * std::mem::size_of::<T>();
        debug_assert!(bytes as u64 <= p.bytes);
        self.counters.read_back(p.bytes);
        let out = {
            let view = p.readback.get_mapped_range(..p.bytes).map_err(|e| self.runtime(what, e))?;
            if let (Some(at), Some(period)) = (p.stamps_at, self.timestamp_period_ns) {
                let tick = |k: usize| u64::from_le_bytes(view[at as usize + 8 * k..at as usize + 8 * k + 8].try_into().expect("8 bytes"));
                self.counters.device_time((tick(1).saturating_sub(tick(0)) as f64 * period) as u64);
            }
            // The output may sit at any offset of the mapped bytes: copied out whole, not cast in place.
            bytemuck::pod_collect_to_vec::<u8, T>(&view[..bytes])
        };
        p.readback.unmap();
        Ok(out)
    }

    /// A free set of buffers (waiting for the first where all are in use).
    fn lock_pool(&self) -> std::sync::MutexGuard<'_, Pool> {
        for p in &self.pools {
            match p.try_lock() {
                Ok(g) => return g,
                Err(std::sync::TryLockError::Poisoned(e)) => return e.into_inner(),
                Err(std::sync::TryLockError::WouldBlock) => {}
            }
        }
        self.pools[0].lock().unwrap_or_else(|p| p.into_inner())
    }

    /// What this context has moved and made so far.
    pub fn counts(&self) -> GpuCounts {
        self.counters.read()
    }
}

impl GpuContext {
    /// The `reduce_blocks` stage alone: one pairwise sum per span of
    /// `blocks`, as pass 2 runs it (for tests against the twin).
    pub fn reduce_blocks(&self, spans: &[ReduceSpan], blocks: &[BlockSums]) -> Result<Vec<BlockSums>, GpuError> {
        if spans.is_empty() {
            return Ok(Vec::new());
        }
        let mut pool = self.lock_pool();
        let set = &mut pool.waves[0];
        let params = self.buffer(&mut set.reduce_params, 16);
        self.upload(&params.1, &[DispatchParams { lane_count: spans.len() as u32, ..Default::default() }]);
        let span_buf = self.buffer(&mut set.spans, std::mem::size_of_val(spans) as u64);
        self.upload(&span_buf.1, spans);
        let block_buf = self.buffer(&mut set.blocks, std::mem::size_of_val(blocks) as u64);
        self.upload(&block_buf.1, blocks);
        let bytes = (spans.len() * std::mem::size_of::<BlockSums>()) as u64;
        let records = self.buffer(&mut set.records, bytes);
        let readback = self.buffer(&mut set.readback, self.readback_bytes(bytes));
        let stamps = self.stamps(&mut set.stamps);
        let bind = self.bind(&mut set.reduce_bind, &self.reduce_blocks, &[&params, &span_buf, &block_buf, &records]);
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("reduce_blocks") });
        self.dispatch(&mut enc, &self.reduce_blocks, &bind, spans.len(), stamps.as_ref().map(|s| (s, true, true)));
        let p = self.submit_readback(enc, &records.1, &readback.1, bytes, stamps.as_ref());
        self.collect::<BlockSums>(p, spans.len(), "reduce_blocks")
    }

    /// The spectral response stage: `power` (`rows × nodes`) times `weights`
    /// (`nodes × cols`), in dispatches of as many rows as the binding limits
    /// and the dispatch grid allow.
    pub fn spectral_response(&self, params: &SpectralParams, power: &[f32], weights: &[f32]) -> Result<Vec<f32>, GpuError> {
        let (rows, nodes, cols) = (params.rows as usize, params.nodes as usize, params.cols as usize);
        let too_big = || GpuError::Runtime {
            adapter: self.adapter.name.clone(),
            what: format!("the spectral weights ({nodes} nodes × {cols} columns) exceed one storage binding; use a smaller fleet"),
        };
        if (nodes * cols * 4) as u64 > self.binding_bytes() {
            return Err(too_big());
        }
        let b = self.binding_bytes() as usize / 4;
        let per_dispatch =
            (b / nodes.max(1)).min(b / cols.max(1)).min(self.max_dispatch_lanes() / cols.max(1)).min(u32::MAX as usize / cols.max(1));
        if per_dispatch == 0 {
            return Err(too_big());
        }
        let mut pool = self.lock_pool();
        let set = &mut pool.spectral;
        let weight_buf = self.buffer(&mut set.weights, std::mem::size_of_val(weights) as u64);
        self.upload(&weight_buf.1, weights);
        let mut out = Vec::with_capacity(rows * cols);
        let mut first = 0;
        while first < rows {
            let n = per_dispatch.min(rows - first);
            let power_buf = self.buffer(&mut set.power, (n * nodes * 4) as u64);
            self.upload(&power_buf.1, &power[first * nodes..(first + n) * nodes]);
            let params_buf = self.buffer(&mut set.params, 16);
            self.upload(&params_buf.1, &[SpectralParams { rows: n as u32, ..*params }]);
            let out_bytes = (n * cols * 4) as u64;
            let out_buf = self.buffer(&mut set.out, out_bytes);
            let readback = self.buffer(&mut set.readback, self.readback_bytes(out_bytes));
            let stamps = self.stamps(&mut set.stamps);
            let bind = self.bind(&mut set.bind, &self.spectral_response, &[&params_buf, &power_buf, &weight_buf, &out_buf]);
            let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("spectral_response") });
            self.dispatch(&mut enc, &self.spectral_response, &bind, n * cols, stamps.as_ref().map(|s| (s, true, true)));
            let pending = self.submit_readback(enc, &out_buf.1, &readback.1, out_bytes, stamps.as_ref());
            out.extend(self.collect::<f32>(pending, n * cols, "spectral response")?);
            first += n;
        }
        Ok(out)
    }
}
