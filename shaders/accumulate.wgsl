// Pass 2, twin of src/kernel/accumulate.rs: each lane integrates its slopes
// from its true start state and writes plain f32 sums per block (a block
// ends every params.block_len steps from the lane's start and where a
// segment ends).
// reduce_blocks.wgsl then sums them per lane and slot on the device.
// (lane_step.wgsl is prepended.)

struct AccumulateLane {
    z0: array<f32, 4>,
    input_start: u32,
    steps: u32,
    coeff: u32,
    first_segment: u32,
    segment_count: u32,
    first_block: u32,
    _pad0: u32,
    _pad1: u32,
}

struct LaneSegment {
    len: u32,
    keep: u32,
}

@group(0) @binding(0) var<uniform> params: DispatchParams;
@group(0) @binding(1) var<storage, read> input: array<f32>;
@group(0) @binding(2) var<storage, read> coeffs: array<LaneCoeffs>;
@group(0) @binding(3) var<storage, read> lanes: array<AccumulateLane>;
@group(0) @binding(4) var<storage, read> segments: array<LaneSegment>;
@group(0) @binding(5) var<storage, read_write> blocks: array<BlockSums>;

@compute @workgroup_size(64)
fn accumulate(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let i = lane_index(wg, groups, local);
    if (i >= params.lane_count) {
        return;
    }
    let lane = lanes[i];
    let c = coeffs[lane.coeff];
    var z = lane.z0;
    var acc = zero_block();
    var block = lane.first_block;
    var t = 0u;
    // Steps to the next multiple of the block length (a countdown, not an
    // integer modulo per step: a GPU emulates u32 division in ~20 instructions).
    var to_block = params.block_len;
    for (var k = 0u; k < lane.segment_count; k = k + 1u) {
        let seg = segments[lane.first_segment + k];
        for (var j = 0u; j < seg.len; j = j + 1u) {
            z = advance(c, z, input[lane.input_start + t]);
            acc = accumulate_signals(c, z, acc);
            t = t + 1u;
            to_block = to_block - 1u;
            if (to_block == 0u || j + 1u == seg.len) {
                if (seg.keep != 0u) {
                    blocks[block] = acc;
                    block = block + 1u;
                }
                acc = zero_block();
                if (to_block == 0u) {
                    to_block = params.block_len;
                }
            }
        }
    }
}
