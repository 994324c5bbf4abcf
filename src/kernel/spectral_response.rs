//! Twin of `shaders/spectral_response.wgsl`: the spectral fleet method's
//! response variances, `variances[row][col] = Σ_b power[row][b]·weights[b][col]`,
//! summed in f32 in node order from zero (the shader's arithmetic order per
//! element). Rows run in parallel; within a row the node loop is outermost,
//! so the inner loop is a contiguous multiply-add the compiler vectorises.

use rayon::prelude::*;

use super::layout::SpectralParams;

/// Rows per rayon task.
const ROWS_PER_TASK: usize = 16;

/// `power` is `rows × nodes`, `weights` `nodes × cols`, both row-major; returns `rows × cols`.
///
/// ```
/// use trri::kernel::{layout::SpectralParams, spectral_response::spectral_response};
/// let p = SpectralParams { rows: 1, nodes: 2, cols: 2, _pad: 0 };
/// let v = spectral_response(&p, &[1.0, 2.0], &[1.0, 10.0, 100.0, 1000.0]);
/// assert_eq!(v, vec![201.0, 2010.0]);
/// ```
pub fn spectral_response(params: &SpectralParams, power: &[f32], weights: &[f32]) -> Vec<f32> {
    let (rows, nodes, cols) = (params.rows as usize, params.nodes as usize, params.cols as usize);
    assert_eq!(power.len(), rows * nodes, "spectral_response: power is rows × nodes");
    assert_eq!(weights.len(), nodes * cols, "spectral_response: weights are nodes × cols");
    let mut out = vec![0.0f32; rows * cols];
    if cols == 0 {
        return out;
    }
    out.par_chunks_mut(cols * ROWS_PER_TASK).enumerate().for_each(|(task, chunk)| {
        for (i, acc) in chunk.chunks_mut(cols).enumerate() {
            let row = task * ROWS_PER_TASK + i;
            for b in 0..nodes {
                let p = power[row * nodes + b];
                let w = &weights[b * cols..(b + 1) * cols];
                for (a, &wc) in acc.iter_mut().zip(w) {
                    *a += p * wc;
                }
            }
        }
    });
    out
}
