//! The f64 scalar reference: the same model and signals as the lane kernel,
//! one step at a time, no chunking, no SIMD. Used by tests and audits.

use super::{Segment, Sums, NO_SLOT};
use crate::model::{Discrete, Vehicle};

/// Simulates `slopes` from state `z0` and returns the sums of each segment
/// (segments cover the steps in order; `NO_SLOT` segments are skipped) and the
/// end state.
pub fn simulate(vehicle: &Vehicle, d: &Discrete, slopes: &[f64], z0: [f64; 4], segments: &[Segment]) -> (Vec<(u32, Sums)>, [f64; 4]) {
    let w = vehicle.static_load();
    let mut z = z0;
    let mut out = Vec::new();
    let mut t = 0;
    for seg in segments {
        let mut s = Sums::default();
        for &x in &slopes[t..t + seg.len as usize] {
            let mut n = [0.0; 4];
            for (i, ni) in n.iter_mut().enumerate() {
                *ni = d.pr[i] * x + (0..4).map(|j| d.st[i][j] * z[j]).sum::<f64>();
            }
            z = n;
            let r = (z[2] - z[0]).abs();
            let a = d.v * z[1];
            let f = d.v * (z[1] + vehicle.mu * z[3]);
            s.n += 1;
            s.r += r;
            s.r2 += r * r;
            s.a2 += a * a;
            s.a_max = s.a_max.max(a.abs());
            s.f += f;
            s.f2 += f * f;
            s.q4 += (1.0 + f / w).powi(4);
            s.lift = s.lift.max(-(1.0 + f / w));
            s.q_max = s.q_max.max(1.0 + f / w);
        }
        t += seg.len as usize;
        if seg.slot != NO_SLOT {
            out.push((seg.slot, s));
        }
    }
    (out, z)
}
