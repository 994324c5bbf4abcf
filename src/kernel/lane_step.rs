//! One step of one lane: the vehicle recursion and the response signals, in
//! the arithmetic order that `shaders/lane_step.wgsl` mirrors line by line.
//!
//! ```text
//! z ← z + (ST − I)·z + PR·s   (4×4 affine recursion, increment form)
//! r = |z3 − z1|, a = v·z2, f = a + v·mu·z4, q = 1 + f/((1+mu)g)
//! ```
//!
//! The increment form keeps `ST − I` (computed in f64) as the coefficient:
//! ST's diagonal is within 1e-3 of 1 at fine sampling, and rounding ST itself
//! to f32 would move the model's poles by ~1e-4 relative.
//!
//! These functions are scalar, one lane, as a shader invocation computes it.
//! The CPU twins call them inside a loop over N lanes whose data are stored
//! lane-major ([`LanesN`]), which the compiler turns into vector instructions.

use super::layout::{BlockSums, LaneCoeffs};

/// Multiply-add: fused where the build has FMA (WGSL's `fma`), else two roundings.
pub trait MulAdd {
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}
pub struct Fused;
pub struct Separate;
impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}
impl MulAdd for Separate {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// One row of the recursion: two short chains instead of one long one, so
/// the loop-carried latency is mul + fma + add rather than four chained FMAs.
#[inline(always)]
fn row<M: MulAdd>(st: [f32; 4], pr: f32, z: [f32; 4], s: f32, zi: f32) -> f32 {
    let a = M::mul_add(st[1], z[1], st[0] * z[0]);
    let b = M::mul_add(st[3], z[3], M::mul_add(st[2], z[2], pr * s));
    zi + (a + b)
}

/// The state after one step with slope `s`.
#[inline(always)]
pub fn advance<M: MulAdd>(c: &LaneCoeffs, z: [f32; 4], s: f32) -> [f32; 4] {
    [
        row::<M>(c.st_minus_i[0], c.pr[0], z, s, z[0]),
        row::<M>(c.st_minus_i[1], c.pr[1], z, s, z[1]),
        row::<M>(c.st_minus_i[2], c.pr[2], z, s, z[2]),
        row::<M>(c.st_minus_i[3], c.pr[3], z, s, z[3]),
    ]
}

/// Adds the signals of state `z` to a block's sums.
#[inline(always)]
pub fn accumulate_signals<M: MulAdd>(c: &LaneCoeffs, z: [f32; 4], acc: &mut BlockSums) {
    let r = (z[2] - z[0]).abs();
    let a = c.v * z[1];
    let f = M::mul_add(c.v_mu, z[3], a);
    let q = M::mul_add(f, c.inv_static_load, 1.0);
    let q2 = q * q;
    acc.r += r;
    acc.r2 = M::mul_add(r, r, acc.r2);
    acc.a2 = M::mul_add(a, a, acc.a2);
    acc.f += f;
    acc.f2 = M::mul_add(f, f, acc.f2);
    acc.q4 += q2 * q2;
    acc.a_max = acc.a_max.max(a.abs());
    acc.lift = acc.lift.max(-q);
    acc.q_max = acc.q_max.max(q);
}

/// Fields of a block's sums ([`BlockSums`]).
pub const SIGNALS: usize = std::mem::size_of::<BlockSums>() / 4;

/// N lanes' coefficients, state and block sums, lane-major (`x[..][l]`).
pub struct LanesN<const N: usize> {
    pub st_minus_i: [[[f32; N]; 4]; 4],
    pub pr: [[f32; N]; 4],
    pub v: [f32; N],
    pub v_mu: [f32; N],
    pub inv_static_load: [f32; N],
    pub z: [[f32; N]; 4],
    /// Block sums: r, r2, a2, f, f2, q4, a_max, lift, q_max.
    pub acc: [[f32; N]; SIGNALS],
}

impl<const N: usize> LanesN<N> {
    /// Lane l takes `coeffs[l]` and state `z0[l]`; absent lanes are all zero
    /// (a zero state stays zero under zero coefficients).
    pub fn new(coeffs: &[&LaneCoeffs], z0: &[[f32; 4]]) -> Self {
        let get = |f: &dyn Fn(&LaneCoeffs) -> f32| -> [f32; N] { std::array::from_fn(|l| coeffs.get(l).map_or(0.0, |c| f(c))) };
        LanesN {
            st_minus_i: std::array::from_fn(|i| std::array::from_fn(|j| get(&|c| c.st_minus_i[i][j]))),
            pr: std::array::from_fn(|i| get(&|c| c.pr[i])),
            v: get(&|c| c.v),
            v_mu: get(&|c| c.v_mu),
            inv_static_load: get(&|c| c.inv_static_load),
            z: std::array::from_fn(|i| std::array::from_fn(|l| z0.get(l).map_or(0.0, |z| z[i]))),
            acc: [[0.0; N]; SIGNALS],
        }
    }

    /// Lane l's coefficients.
    #[inline(always)]
    pub fn coeffs(&self, l: usize) -> LaneCoeffs {
        LaneCoeffs {
            st_minus_i: std::array::from_fn(|i| std::array::from_fn(|j| self.st_minus_i[i][j][l])),
            pr: std::array::from_fn(|i| self.pr[i][l]),
            v: self.v[l],
            v_mu: self.v_mu[l],
            inv_static_load: self.inv_static_load[l],
            _pad: 0.0,
        }
    }

    #[inline(always)]
    pub fn state(&self, l: usize) -> [f32; 4] {
        [self.z[0][l], self.z[1][l], self.z[2][l], self.z[3][l]]
    }

    #[inline(always)]
    fn set_state(&mut self, l: usize, z: [f32; 4]) {
        for (i, zi) in z.into_iter().enumerate() {
            self.z[i][l] = zi;
        }
    }

    #[inline(always)]
    fn block(&self, l: usize) -> BlockSums {
        let a = &self.acc;
        Self::block_of(a, l)
    }

    #[inline(always)]
    fn set_block(&mut self, l: usize, b: BlockSums) {
        for (k, x) in [b.r, b.r2, b.a2, b.f, b.f2, b.q4, b.a_max, b.lift, b.q_max].into_iter().enumerate() {
            self.acc[k][l] = x;
        }
    }

    /// One step of every lane (`s[l]` is lane l's slope); `ACC` adds the signals to the block sums.
    #[inline(always)]
    pub fn step<M: MulAdd, const ACC: bool>(&mut self, s: &[f32; N]) {
        for (l, &sl) in s.iter().enumerate() {
            let c = self.coeffs(l);
            let z = advance::<M>(&c, self.state(l), sl);
            self.set_state(l, z);
            if ACC {
                let mut b = self.block(l);
                accumulate_signals::<M>(&c, z, &mut b);
                self.set_block(l, b);
            }
        }
    }

    /// Lane l's block sums.
    #[inline(always)]
    pub fn block_of(acc: &[[f32; N]; SIGNALS], l: usize) -> BlockSums {
        BlockSums {
            r: acc[0][l],
            r2: acc[1][l],
            a2: acc[2][l],
            f: acc[3][l],
            f2: acc[4][l],
            q4: acc[5][l],
            a_max: acc[6][l],
            lift: acc[7][l],
            q_max: acc[8][l],
        }
    }

    /// Resets the block sums of the lanes in `mask` (bit l = lane l) to zero.
    #[inline(always)]
    pub fn clear_blocks(&mut self, mask: u64) {
        if mask == (1u64 << N) - 1 {
            self.acc = [[0.0; N]; SIGNALS];
        } else {
            let mut m = mask;
            while m != 0 {
                self.set_block(m.trailing_zeros() as usize, BlockSums::default());
                m &= m - 1;
            }
        }
    }
}
