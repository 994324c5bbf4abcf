//! Exact discretisation of the slope-form model: `ST = expm(A·dt)`,
//! `PR = A⁻¹(ST − I)·B`, in f64.
//!
//! PR is taken from the exponential of the augmented matrix `[[A, B], [0, 0]]·dt`
//! (its top-right column is `∫₀^dt e^{Aτ} dτ · B`), which equals `A⁻¹(ST − I)B`
//! without inverting A.

use super::Vehicle;

/// Discrete-time model for one vehicle, speed and sample interval.
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete {
    /// State transition `expm(A·dt)`.
    pub st: [[f64; 4]; 4],
    /// Input response to a constant slope over one step.
    pub pr: [f64; 4],
    /// Speed [m/s].
    pub v: f64,
    /// Sample interval [m].
    pub dx: f64,
}

impl Discrete {
    /// Discretises `vehicle` at speed `v` [m/s] and sample interval `dx` [m].
    ///
    /// ```
    /// use trri::model::{Discrete, Vehicle};
    /// let d = Discrete::new(&Vehicle::golden_car(), 80.0 / 3.6, 0.25);
    /// assert!((d.st[0][0] - 0.9966071).abs() < 1e-6);
    /// ```
    pub fn new(vehicle: &Vehicle, v: f64, dx: f64) -> Self {
        let dt = dx / v;
        let (a, b) = vehicle.state_space();
        let mut m = [[0.0; 5]; 5];
        for i in 0..4 {
            for j in 0..4 {
                m[i][j] = a[i][j] * dt;
            }
            m[i][4] = b[i] * dt;
        }
        let e = expm(&m);
        let mut st = [[0.0; 4]; 4];
        let mut pr = [0.0; 4];
        for i in 0..4 {
            st[i].copy_from_slice(&e[i][..4]);
            pr[i] = e[i][4];
        }
        Discrete { st, pr, v, dx }
    }

    /// [`Discrete::new`], remembered per thread for the last few thousand
    /// (vehicle, speed, sample interval): a season of many short runs
    /// discretises the same fleet at the same spacing for every run, which
    /// was a tenth of the time of 100 000 runs of 1 m (issue 26). The same
    /// values as `new`, bit for bit.
    pub fn cached(vehicle: &Vehicle, v: f64, dx: f64) -> Self {
        use std::cell::RefCell;
        use std::collections::HashMap;
        type Key = [u64; 7];
        thread_local! {
            static CACHE: RefCell<HashMap<Key, Discrete>> = RefCell::new(HashMap::new());
        }
        let key: Key = [vehicle.k1, vehicle.k2, vehicle.c, vehicle.mu, vehicle.ms_kg, v, dx].map(f64::to_bits);
        CACHE.with(|c| {
            let mut c = c.borrow_mut();
            if let Some(d) = c.get(&key) {
                return d.clone();
            }
            if c.len() >= 4096 {
                c.clear();
            }
            let d = Discrete::new(vehicle, v, dx);
            c.insert(key, d.clone());
            d
        })
    }

    /// [`Discrete::settle_steps`], remembered for the process by the
    /// transition matrix (the same answer; a fleet's variants are found once,
    /// not once per thread and group).
    pub fn settle_steps_cached(&self, tol: f64, cap: usize) -> usize {
        use std::collections::HashMap;
        use std::sync::{Mutex, OnceLock};
        type Key = ([u64; 16], u64, usize);
        static CACHE: OnceLock<Mutex<HashMap<Key, usize>>> = OnceLock::new();
        let mut bits = [0u64; 16];
        for (k, x) in self.st.iter().flatten().enumerate() {
            bits[k] = x.to_bits();
        }
        let key = (bits, tol.to_bits(), cap);
        let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
        if let Some(&n) = cache.lock().unwrap_or_else(|p| p.into_inner()).get(&key) {
            return n;
        }
        let n = self.settle_steps(tol, cap);
        let mut c = cache.lock().unwrap_or_else(|p| p.into_inner());
        if c.len() >= 1 << 16 {
            c.clear();
        }
        c.insert(key, n);
        n
    }

    /// The pass-1 window of chunked integration: the fewest steps n with
    /// ‖STⁿ‖∞ < `tol`, capped at `cap`. A chunk's end state integrated from
    /// zero over its last n steps differs from the true one by exactly STⁿ
    /// applied to the state n steps before the end, so this n is what `tol`
    /// asks for, and no more. Doubling finds a bound; a step-by-step scan
    /// below it finds the fewest. The cap is the longest window of use (the
    /// longest chunk: a chunk no longer than its window is integrated whole).
    pub fn settle_steps(&self, tol: f64, cap: usize) -> usize {
        let mut n = 1usize;
        let mut p = self.st;
        while n < cap && norm_inf(&p) >= tol {
            p = mat_mul(&p, &p);
            n *= 2;
        }
        if n >= cap {
            return cap;
        }
        let mut q = self.st;
        for m in 1..n {
            if norm_inf(&q) < tol {
                return m;
            }
            q = mat_mul(&q, &self.st);
        }
        n
    }
}

pub(crate) fn norm_inf<const N: usize>(m: &[[f64; N]; N]) -> f64 {
    m.iter().map(|r| r.iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max)
}

pub(crate) fn mat_mul<const N: usize>(a: &[[f64; N]; N], b: &[[f64; N]; N]) -> [[f64; N]; N] {
    let mut c = [[0.0; N]; N];
    for i in 0..N {
        for k in 0..N {
            for j in 0..N {
                c[i][j] += a[i][k] * b[k][j];
            }
        }
    }
    c
}

pub(crate) fn mat_pow<const N: usize>(m: &[[f64; N]; N], mut n: usize) -> [[f64; N]; N] {
    let mut result = identity::<N>();
    let mut base = *m;
    while n > 0 {
        if n & 1 == 1 {
            result = mat_mul(&result, &base);
        }
        base = mat_mul(&base, &base);
        n >>= 1;
    }
    result
}

fn identity<const N: usize>() -> [[f64; N]; N] {
    let mut m = [[0.0; N]; N];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m
}

/// Matrix exponential by scaling and squaring with a diagonal [8/8] Padé
/// approximant. The matrix is scaled so that its 1-norm is ≤ 0.5, where the
/// [8/8] approximant's truncation error is far below f64 rounding.
pub fn expm<const N: usize>(a: &[[f64; N]; N]) -> [[f64; N]; N] {
    const P: usize = 8;
    let norm1 = (0..N).map(|j| (0..N).map(|i| a[i][j].abs()).sum::<f64>()).fold(0.0, f64::max);
    let s = if norm1 > 0.5 { (norm1 / 0.5).log2().ceil() as i32 } else { 0 };
    let scale = 0.5f64.powi(s);
    let mut x = *a;
    x.iter_mut().flatten().for_each(|v| *v *= scale);
    // Padé coefficients c_k = (2p−k)! p! / ((2p)! k! (p−k)!).
    let mut coeff = [0.0; P + 1];
    coeff[0] = 1.0;
    for k in 1..=P {
        coeff[k] = coeff[k - 1] * (P + 1 - k) as f64 / (k * (2 * P + 1 - k)) as f64;
    }
    let mut num = identity::<N>();
    let mut den = identity::<N>();
    let mut power = identity::<N>();
    for (k, &ck) in coeff.iter().enumerate().skip(1) {
        power = mat_mul(&power, &x);
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        for i in 0..N {
            for j in 0..N {
                num[i][j] += ck * power[i][j];
                den[i][j] += sign * ck * power[i][j];
            }
        }
    }
    let mut r = solve(den, num);
    for _ in 0..s {
        r = mat_mul(&r, &r);
    }
    r
}

/// Solves `A·X = B` by Gaussian elimination with partial pivoting.
fn solve<const N: usize>(mut a: [[f64; N]; N], mut b: [[f64; N]; N]) -> [[f64; N]; N] {
    for col in 0..N {
        let pivot = (col..N).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs())).unwrap_or(col);
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..N {
            let f = a[row][col] / a[col][col];
            for k in col..N {
                a[row][k] -= f * a[col][k];
            }
            for k in 0..N {
                b[row][k] -= f * b[col][k];
            }
        }
    }
    for col in (0..N).rev() {
        for k in 0..N {
            let mut v = b[col][k];
            for j in col + 1..N {
                v -= a[col][j] * b[j][k];
            }
            b[col][k] = v / a[col][col];
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression (fuzzing, `fuzz/regressions/fleet_table/`): a k1 of 4e91
    /// passed the checks and gave NaN coefficients. Every corner of the
    /// vehicle limits, at the extreme sample intervals and speeds, is finite.
    #[test]
    fn every_corner_of_the_vehicle_limits_gives_a_finite_model() {
        use crate::model::vehicle::LIMITS;
        let l = LIMITS;
        for k1 in [1e-6, l.stiffness.1] {
            for k2 in [1e-6, l.stiffness.1] {
                for c in [l.damping.0, l.damping.1] {
                    for mu in [l.mass_ratio.0, l.mass_ratio.1] {
                        for kmh in [l.speed_kmh.0, l.speed_kmh.1] {
                            for dx in [1e-4, 10.0] {
                                let v = Vehicle::new("corner", k1, k2, c, mu, 1000.0).unwrap();
                                let d = Discrete::new(&v, kmh / 3.6, dx);
                                let finite = d.st.iter().flatten().chain(&d.pr).all(|x| x.is_finite());
                                assert!(finite, "k1 {k1} k2 {k2} c {c} mu {mu} {kmh} km/h dx {dx}: {d:?}");
                            }
                        }
                    }
                }
            }
        }
        assert!(Vehicle::new("t", 4.1e91, 63.3, 6.0, 0.15, 250.0).unwrap_err().to_string().contains("k1 = 4.1e91 is impossible"));
    }

    #[test]
    fn expm_of_rotation_generator_is_rotation() {
        let t = 2.7;
        let e = expm(&[[0.0, -t], [t, 0.0]]);
        assert!((e[0][0] - t.cos()).abs() < 1e-14);
        assert!((e[1][0] - t.sin()).abs() < 1e-14);
    }

    #[test]
    fn expm_of_diagonal_is_elementwise_exp() {
        let e = expm(&[[-40.0, 0.0], [0.0, 3.0]]);
        assert!((e[0][0] / (-40.0f64).exp() - 1.0).abs() < 1e-12);
        assert!((e[1][1] / 3.0f64.exp() - 1.0).abs() < 1e-13);
    }
}
