// Pass 2's second stage, twin of src/kernel/reduce_blocks.rs: each
// invocation sums the blocks of one kept segment of one lane (one lane, one
// output slot) by a pairwise tree, in place and in a fixed order (stride 1,
// 2, 4, …: block j takes block j + stride), and writes the root. The host
// reads back one record per (lane, slot) and combines a slot's lanes in f64.
// (lane_step.wgsl is prepended.)

struct ReduceSpan {
    first_block: u32,
    blocks: u32,
}

@group(0) @binding(0) var<uniform> params: DispatchParams;
@group(0) @binding(1) var<storage, read> spans: array<ReduceSpan>;
@group(0) @binding(2) var<storage, read_write> blocks: array<BlockSums>;
@group(0) @binding(3) var<storage, read_write> sums: array<BlockSums>;

// Two blocks' sums as one: sums add, maxima take the larger.
fn combine(a: BlockSums, b: BlockSums) -> BlockSums {
    return BlockSums(
        a.r + b.r,
        a.r2 + b.r2,
        a.a2 + b.a2,
        a.f + b.f,
        a.f2 + b.f2,
        a.q4 + b.q4,
        max(a.a_max, b.a_max),
        max(a.lift, b.lift),
        max(a.q_max, b.q_max),
    );
}

@compute @workgroup_size(64)
fn reduce_blocks(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let i = lane_index(wg, groups, local);
    if (i >= params.lane_count) {
        return;
    }
    let span = spans[i];
    let base = span.first_block;
    let n = span.blocks;
    if (n == 0u) {
        sums[i] = zero_block();
        return;
    }
    for (var stride = 1u; stride < n; stride = stride * 2u) {
        for (var j = 0u; j + stride < n; j = j + 2u * stride) {
            blocks[base + j] = combine(blocks[base + j], blocks[base + j + stride]);
        }
    }
    sums[i] = blocks[base];
}
