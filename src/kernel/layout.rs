//! The memory layout shared by the CPU twins and the WGSL shaders: plain
//! `#[repr(C)]` structs of scalars (and arrays of scalars), no wgpu here.
//! Every struct has its size asserted below, and the integration test
//! `gpu_layout` parses each shader with naga and checks sizes, field offsets
//! and bindings against these definitions.

use bytemuck::{Pod, Zeroable};

/// Steps summed in plain f32 before a block's sums are written out (the CPU
/// backend's block length, and a CPU adapter's). A block also ends where a
/// segment ends; blocks start on multiples of the block length from the
/// lane's first step, so lanes of one chunk length stay in step. The length
/// is a dispatch constant (`DispatchParams::block_len`). On a GPU the blocks
/// stay on the device (the `reduce_blocks` stage sums each lane's blocks per
/// output slot); a hardware GPU uses longer blocks to write less of them.
pub const CPU_BLOCK: u32 = 64;

/// Block length on a hardware GPU: 36 B of device memory per 256 lane-steps.
pub const GPU_BLOCK: u32 = 256;

/// Invocations per workgroup of both shaders (`@workgroup_size`).
pub const WORKGROUP_SIZE: u32 = 64;

/// One vehicle variant's coefficients in f32 (cast from the f64 discretisation).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct LaneCoeffs {
    /// ST − I, row-major.
    pub st_minus_i: [[f32; 4]; 4],
    pub pr: [f32; 4],
    /// Speed [m/s].
    pub v: f32,
    /// v·mu [m/s].
    pub v_mu: f32,
    /// 1/((1 + mu)·g) [s²/m].
    pub inv_static_load: f32,
    pub _pad: f32,
}

/// A pass-1 lane: integrate `steps` slopes from `input_start` from a zero
/// state with coefficients `coeff`; the output is the end state.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct SettleLane {
    pub input_start: u32,
    pub steps: u32,
    pub coeff: u32,
    pub _pad: u32,
}

/// A lane's state `z1..z4` (the pass-1 output).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct LaneState {
    pub z: [f32; 4],
}

/// A pass-2 lane: integrate `steps` slopes from `input_start` from state
/// `z0`, accumulating into the lane's `segment_count` segments (from
/// `first_segment`), whose kept blocks are written from `first_block` on.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct AccumulateLane {
    pub z0: [f32; 4],
    pub input_start: u32,
    pub steps: u32,
    pub coeff: u32,
    pub first_segment: u32,
    pub segment_count: u32,
    pub first_block: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// `len` consecutive steps of a lane; `keep` = 1 writes their blocks, 0
/// integrates only (lead-in before the first interval).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct LaneSegment {
    pub len: u32,
    pub keep: u32,
}

/// Plain f32 sums of the response signals over one block of steps.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct BlockSums {
    /// Σ r, rectified slope |z3 − z1|.
    pub r: f32,
    /// Σ r² (the RMS suspension stroke rate is v·sqrt(Σ r²/n)).
    pub r2: f32,
    /// Σ a_s².
    pub a2: f32,
    /// Σ f, dynamic tyre load per unit sprung mass.
    pub f: f32,
    /// Σ f².
    pub f2: f32,
    /// Σ (1 + f/((1+mu)g))⁴.
    pub q4: f32,
    /// max |a_s|.
    pub a_max: f32,
    /// max(0, max −q), q = 1 + f/((1+mu)g) the tyre force per static load:
    /// above 0 where the tyre left the road in the block (its force would
    /// be negative; the linear model no longer holds there). Starts at 0 as
    /// every other sum, so that a zeroed block is an empty one.
    pub lift: f32,
    /// max(0, max q): the highest tyre force per static load in the block
    /// (the peak tyre force of a truck hot spot).
    pub q_max: f32,
}

/// One kept segment of one pass-2 lane (one lane, one output slot): where
/// its blocks start in the wave's block buffer and how many there are. The
/// `reduce_blocks` stage sums them into one record, the record read back.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct ReduceSpan {
    pub first_block: u32,
    pub blocks: u32,
}

/// Per-dispatch constants (uniform buffer).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct DispatchParams {
    /// Lanes in this dispatch; invocations past it return at once.
    pub lane_count: u32,
    /// Steps per block (pass 2).
    pub block_len: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

/// Per-dispatch constants of the spectral response stage (uniform buffer).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Pod, Zeroable)]
pub struct SpectralParams {
    /// Interval-path rows (their node powers).
    pub rows: u32,
    /// Frequency nodes.
    pub nodes: u32,
    /// Fleet entries × quantities.
    pub cols: u32,
    pub _pad: u32,
}

const _: () = assert!(std::mem::size_of::<LaneCoeffs>() == 96);
const _: () = assert!(std::mem::size_of::<SettleLane>() == 16);
const _: () = assert!(std::mem::size_of::<LaneState>() == 16);
const _: () = assert!(std::mem::size_of::<AccumulateLane>() == 48);
const _: () = assert!(std::mem::size_of::<LaneSegment>() == 8);
const _: () = assert!(std::mem::size_of::<BlockSums>() == 36);
const _: () = assert!(std::mem::size_of::<ReduceSpan>() == 8);
const _: () = assert!(std::mem::size_of::<DispatchParams>() == 16);
const _: () = assert!(std::mem::size_of::<SpectralParams>() == 16);

impl LaneCoeffs {
    pub fn new(d: &crate::model::Discrete, vehicle: &crate::model::Vehicle) -> Self {
        let mut st = [[0.0f32; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                st[i][j] = (d.st[i][j] - if i == j { 1.0 } else { 0.0 }) as f32;
            }
        }
        LaneCoeffs {
            st_minus_i: st,
            pr: d.pr.map(|p| p as f32),
            v: d.v as f32,
            v_mu: (d.v * vehicle.mu) as f32,
            inv_static_load: (1.0 / vehicle.static_load()) as f32,
            _pad: 0.0,
        }
    }
}

/// Blocks that `len` steps starting at lane step `t0` are cut into: a block
/// ends at every multiple of `block` and at the segment's end.
///
/// ```
/// use trri::kernel::layout::blocks_in;
/// assert_eq!(blocks_in(0, 64, 64), 1);
/// assert_eq!(blocks_in(62, 4, 64), 2); // steps 62–63, then 64–65
/// assert_eq!(blocks_in(5, 0, 64), 0);
/// ```
pub fn blocks_in(t0: u32, len: u32, block: u32) -> u32 {
    if len == 0 {
        0
    } else {
        (t0 + len - 1) / block - t0 / block + 1
    }
}
