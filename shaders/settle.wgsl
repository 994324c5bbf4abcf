// Pass 1, twin of src/kernel/settle.rs: each lane integrates its slopes from
// a zero state and writes its end state. (lane_step.wgsl is prepended.)

struct SettleLane {
    input_start: u32,
    steps: u32,
    coeff: u32,
    _pad: u32,
}

struct LaneState {
    z: array<f32, 4>,
}

@group(0) @binding(0) var<uniform> params: DispatchParams;
@group(0) @binding(1) var<storage, read> input: array<f32>;
@group(0) @binding(2) var<storage, read> coeffs: array<LaneCoeffs>;
@group(0) @binding(3) var<storage, read> lanes: array<SettleLane>;
@group(0) @binding(4) var<storage, read_write> states: array<LaneState>;

@compute @workgroup_size(64)
fn settle(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let i = lane_index(wg, groups, local);
    if (i >= params.lane_count) {
        return;
    }
    let lane = lanes[i];
    let c = coeffs[lane.coeff];
    var z = array<f32, 4>(0.0, 0.0, 0.0, 0.0);
    for (var t = 0u; t < lane.steps; t = t + 1u) {
        z = advance(c, z, input[lane.input_start + t]);
    }
    states[i] = LaneState(z);
}
