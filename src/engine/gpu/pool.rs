//! The buffers and bind groups a GPU context keeps from one dispatch, wave
//! and group to the next.

use crate::engine::counters::GpuCounters;

/// A device buffer kept for reuse: made again only when a dispatch needs
/// more than it holds, then to the next power of two (within the binding
/// limit), so a job makes a handful however many groups and waves it has.
pub(super) struct Pooled {
    pub(super) usage: wgpu::BufferUsages,
    pub(super) buf: Option<(u64, wgpu::Buffer)>,
}

/// The smallest pooled storage or readback buffer (1 MiB: the ~20 of them hold 20 MiB).
const MIN_POOLED_BYTES: u64 = 1 << 20;

/// Gives every buffer an identity for the bind-group cache.
static NEXT_BUFFER_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl Pooled {
    /// Written by the host, bound as storage, copied from.
    pub(super) fn storage() -> Self {
        Pooled { usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC, buf: None }
    }
    pub(super) fn uniform() -> Self {
        Pooled { usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST, buf: None }
    }
    /// Mapped for reading (wgpu allows only COPY_DST beside MAP_READ).
    pub(super) fn readback() -> Self {
        Pooled { usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, buf: None }
    }

    pub(super) fn at_least(&mut self, device: &wgpu::Device, counters: &GpuCounters, bytes: u64, limit: u64) -> (u64, wgpu::Buffer) {
        // A binding may not be empty: at least one 16-byte element.
        let need = bytes.max(16);
        if let Some(b) = self.buf.as_ref().filter(|(_, b)| b.size() >= need) {
            return b.clone();
        }
        // Drop the old one first: its memory is free for the new one.
        self.buf = None;
        // Small groups never make a buffer grow: at least MIN_POOLED_BYTES (uniforms: their 16 bytes).
        let floor = if self.usage.contains(wgpu::BufferUsages::UNIFORM) { 16 } else { MIN_POOLED_BYTES };
        let size = need.max(floor).next_power_of_two().min(limit & !15).max(need);
        let buf = device.create_buffer(&wgpu::BufferDescriptor { label: None, size, usage: self.usage, mapped_at_creation: false });
        counters.buffer_created();
        let id = NEXT_BUFFER_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.buf = Some((id, buf.clone()));
        (id, buf)
    }
}

/// Two timestamp queries (start of a submission's first pass, end of its
/// last) and the buffer they resolve into, for one buffer set.
#[derive(Clone)]
pub(super) struct Stamps {
    pub(super) set: wgpu::QuerySet,
    pub(super) resolve: wgpu::Buffer,
}

/// A bind group and the buffers it was made over.
pub(super) struct CachedBind {
    pub(super) key: Vec<u64>,
    pub(super) group: wgpu::BindGroup,
}

/// Pass 1's buffers.
pub(super) struct SettleSet {
    pub(super) params: Pooled,
    pub(super) lanes: Pooled,
    pub(super) states: Pooled,
    pub(super) readback: Pooled,
    pub(super) bind: Option<CachedBind>,
    pub(super) stamps: Option<Stamps>,
}

/// One in-flight pass-2 wave's buffers (two sets alternate).
pub(super) struct WaveSet {
    pub(super) accumulate_params: Pooled,
    pub(super) reduce_params: Pooled,
    /// The wave's input span, where the plan's slopes do not fit one binding.
    pub(super) input: Pooled,
    pub(super) lanes: Pooled,
    pub(super) segments: Pooled,
    pub(super) spans: Pooled,
    /// Block sums: written by `accumulate`, summed in place by `reduce_blocks`; never read back.
    pub(super) blocks: Pooled,
    pub(super) records: Pooled,
    pub(super) readback: Pooled,
    pub(super) accumulate_bind: Option<CachedBind>,
    pub(super) reduce_bind: Option<CachedBind>,
    pub(super) stamps: Option<Stamps>,
}

/// The spectral response stage's buffers.
pub(super) struct SpectralSet {
    pub(super) params: Pooled,
    pub(super) power: Pooled,
    pub(super) weights: Pooled,
    pub(super) out: Pooled,
    pub(super) readback: Pooled,
    pub(super) bind: Option<CachedBind>,
    pub(super) stamps: Option<Stamps>,
}

/// Everything a context keeps between dispatches.
pub(super) struct Pool {
    pub(super) coeffs: Pooled,
    /// The plan's slopes (or a settle wave's span of them).
    pub(super) input: Pooled,
    pub(super) settle: SettleSet,
    pub(super) waves: [WaveSet; 2],
    pub(super) spectral: SpectralSet,
}

impl Default for Pool {
    fn default() -> Self {
        let wave = || WaveSet {
            accumulate_params: Pooled::uniform(),
            reduce_params: Pooled::uniform(),
            input: Pooled::storage(),
            lanes: Pooled::storage(),
            segments: Pooled::storage(),
            spans: Pooled::storage(),
            blocks: Pooled::storage(),
            records: Pooled::storage(),
            readback: Pooled::readback(),
            accumulate_bind: None,
            reduce_bind: None,
            stamps: None,
        };
        Pool {
            coeffs: Pooled::storage(),
            input: Pooled::storage(),
            settle: SettleSet {
                params: Pooled::uniform(),
                lanes: Pooled::storage(),
                states: Pooled::storage(),
                readback: Pooled::readback(),
                bind: None,
                stamps: None,
            },
            waves: [wave(), wave()],
            spectral: SpectralSet {
                params: Pooled::uniform(),
                power: Pooled::storage(),
                weights: Pooled::storage(),
                out: Pooled::storage(),
                readback: Pooled::readback(),
                bind: None,
                stamps: None,
            },
        }
    }
}

/// A submitted dispatch awaiting readback.
pub(super) struct Pending {
    pub(super) index: wgpu::SubmissionIndex,
    pub(super) readback: wgpu::Buffer,
    pub(super) bytes: u64,
    /// The two timestamps follow the output in the readback buffer, at this offset.
    pub(super) stamps_at: Option<u64>,
    pub(super) rx: std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
}
