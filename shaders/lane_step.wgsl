// One step of one lane: the vehicle recursion and the response signals.
// Twin of src/kernel/lane_step.rs, line by line; struct layouts mirror
// src/kernel/layout.rs (checked by the `gpu_layout` test). Prepended to
// settle.wgsl, accumulate.wgsl and reduce_blocks.wgsl when the pipelines
// are built.

// Invocations per workgroup (layout::WORKGROUP_SIZE).
const WORKGROUP_SIZE: u32 = 64u;

struct LaneCoeffs {
    st_minus_i: array<array<f32, 4>, 4>,
    pr: array<f32, 4>,
    v: f32,
    v_mu: f32,
    inv_static_load: f32,
    _pad: f32,
}

struct DispatchParams {
    lane_count: u32,
    block_len: u32,
    _pad0: u32,
    _pad1: u32,
}

struct BlockSums {
    r: f32,
    r2: f32,
    a2: f32,
    f: f32,
    f2: f32,
    q4: f32,
    a_max: f32,
    lift: f32,
    q_max: f32,
}

// Lane index of this invocation in a 2-D grid of workgroups (at most 65 535
// per dimension).
fn lane_index(wg: vec3<u32>, groups: vec3<u32>, local: u32) -> u32 {
    return (wg.y * groups.x + wg.x) * WORKGROUP_SIZE + local;
}

// One row of the recursion: two short chains.
fn row(st: array<f32, 4>, pr: f32, z: array<f32, 4>, s: f32, zi: f32) -> f32 {
    let a = fma(st[1], z[1], st[0] * z[0]);
    let b = fma(st[3], z[3], fma(st[2], z[2], pr * s));
    return zi + (a + b);
}

// The state after one step with slope s.
fn advance(c: LaneCoeffs, z: array<f32, 4>, s: f32) -> array<f32, 4> {
    return array<f32, 4>(
        row(c.st_minus_i[0], c.pr[0], z, s, z[0]),
        row(c.st_minus_i[1], c.pr[1], z, s, z[1]),
        row(c.st_minus_i[2], c.pr[2], z, s, z[2]),
        row(c.st_minus_i[3], c.pr[3], z, s, z[3]),
    );
}

fn zero_block() -> BlockSums {
    return BlockSums(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
}

// Adds the signals of state z to a block's sums.
fn accumulate_signals(c: LaneCoeffs, z: array<f32, 4>, acc_in: BlockSums) -> BlockSums {
    var acc = acc_in;
    let r = abs(z[2] - z[0]);
    let a = c.v * z[1];
    let f = fma(c.v_mu, z[3], a);
    let q = fma(f, c.inv_static_load, 1.0);
    let q2 = q * q;
    acc.r = acc.r + r;
    acc.r2 = fma(r, r, acc.r2);
    acc.a2 = fma(a, a, acc.a2);
    acc.f = acc.f + f;
    acc.f2 = fma(f, f, acc.f2);
    acc.q4 = acc.q4 + q2 * q2;
    acc.a_max = max(acc.a_max, abs(a));
    acc.lift = max(acc.lift, -q);
    acc.q_max = max(acc.q_max, q);
    return acc;
}
