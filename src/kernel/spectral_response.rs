//! Twin of `shaders/spectral_response.wgsl`: the spectral fleet method's
//! response variances, `variances[row][col] = Σ_b power[row][b]·weights[b][col]`,
//! summed in f32 in node order from zero (the shader's arithmetic order per
//! element). Rows run in parallel, four at a time within a task; the node
//! loop is outermost, so the inner loop is a contiguous multiply-add over
//! columns the compiler vectorises, each row of weights loaded once for four
//! rows. The shader's one invocation per element sums the same terms in the
//! same order.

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
        let first = task * ROWS_PER_TASK;
        let rows_here = chunk.len() / cols;
        accumulate_rows(chunk, &power[first * nodes..(first + rows_here) * nodes], weights, nodes, cols);
    });
    out
}

crate::kernel::isa::vectorised_fn! {
/// `acc` (rows × cols) += `power` (rows × nodes) · `weights` (nodes × cols),
/// four rows at a time, so that each row of weights is loaded once for
/// four: every element still sums its nodes in order from zero.
fn accumulate_rows(acc: &mut [f32], power: &[f32], weights: &[f32], nodes: usize, cols: usize) {
    let mut quads = acc.chunks_exact_mut(4 * cols);
    let mut row = 0;
    for quad in quads.by_ref() {
        let (a0, rest) = quad.split_at_mut(cols);
        let (a1, rest) = rest.split_at_mut(cols);
        let (a2, a3) = rest.split_at_mut(cols);
        let p = &power[row * nodes..(row + 4) * nodes];
        for b in 0..nodes {
            let (p0, p1, p2, p3) = (p[b], p[nodes + b], p[2 * nodes + b], p[3 * nodes + b]);
            let w = &weights[b * cols..(b + 1) * cols];
            for c in 0..cols {
                let wc = w[c];
                a0[c] += p0 * wc;
                a1[c] += p1 * wc;
                a2[c] += p2 * wc;
                a3[c] += p3 * wc;
            }
        }
        row += 4;
    }
    for a in quads.into_remainder().chunks_mut(cols) {
        for b in 0..nodes {
            let p = power[row * nodes + b];
            let w = &weights[b * cols..(b + 1) * cols];
            for (x, &wc) in a.iter_mut().zip(w) {
                *x += p * wc;
            }
        }
        row += 1;
    }
}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_rows_at_a_time_sum_each_element_as_one_row_at_a_time() {
        let mut rng = crate::synth::Rng::new(5);
        // Rows across tasks and quads, with a remainder in both.
        for (rows, nodes, cols) in [(1, 3, 5), (7, 5, 9), (37, 11, 8), (16, 87, 1024)] {
            let power: Vec<f32> = (0..rows * nodes).map(|_| rng.normal().abs() as f32).collect();
            let weights: Vec<f32> = (0..nodes * cols).map(|_| rng.normal().abs() as f32).collect();
            let got =
                spectral_response(&SpectralParams { rows: rows as u32, nodes: nodes as u32, cols: cols as u32, _pad: 0 }, &power, &weights);
            for r in 0..rows {
                for c in 0..cols {
                    let mut want = 0.0f32;
                    for b in 0..nodes {
                        want += power[r * nodes + b] * weights[b * cols + c];
                    }
                    assert_eq!(got[r * cols + c].to_bits(), want.to_bits(), "rows {rows}: element ({r}, {c})");
                }
            }
        }
    }
}
