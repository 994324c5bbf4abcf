// Twin of src/kernel/spectral_response.rs: the spectral fleet method's
// response variances, one invocation per (row, column):
//   variances[row·cols + col] = Σ_b power[row·nodes + b] · weights[b·cols + col],
// summed in f32 in node order from zero. A row is one interval and wheel
// path (its node powers); a column one fleet entry and quantity.

const WORKGROUP_SIZE: u32 = 64u;

struct SpectralParams {
    rows: u32,
    nodes: u32,
    cols: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> params: SpectralParams;
@group(0) @binding(1) var<storage, read> power: array<f32>;
@group(0) @binding(2) var<storage, read> weights: array<f32>;
@group(0) @binding(3) var<storage, read_write> variances: array<f32>;

@compute @workgroup_size(64)
fn spectral_response(@builtin(workgroup_id) wg: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>, @builtin(local_invocation_index) local: u32) {
    let i = (wg.y * groups.x + wg.x) * WORKGROUP_SIZE + local;
    if (i >= params.rows * params.cols) {
        return;
    }
    let row = i / params.cols;
    let col = i % params.cols;
    var acc = 0.0;
    for (var b = 0u; b < params.nodes; b = b + 1u) {
        acc = acc + power[row * params.nodes + b] * weights[b * params.cols + col];
    }
    variances[i] = acc;
}
