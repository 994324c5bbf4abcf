//! The discrete recursion's steady gains: by elimination at one frequency
//! ([`discrete_state_gain`]), or as a sum over its four modes at many. With
//! `ST = V·Λ·V⁻¹`, the steady response to a unit slope sinusoid,
//! `(I − e·ST)⁻¹·PR` at `e = e^{−jθ}`, is `Σ_k v_k·c_k / (1 − e·λ_k)` with
//! `c = V⁻¹·PR`: per frequency four complex reciprocals and no elimination,
//! no pivoting, so that a vehicle's frequencies go through vector lanes side
//! by side. By elimination, a 256-entry fleet's weights were 10 % of the CPU
//! time of its fleet-only spectral job (issue 24).
//!
//! The modes are those of `ST − I` (its eigenvalues `λ − 1`, small at fine
//! sampling, keep their digits), and `1 − e·λ` is formed as
//! `(1 − e) − e·(λ − 1)` from `1 − e = 2·sin²(θ/2) + j·sin θ`: no
//! difference of two numbers near 1 is taken. Where the modes do not give
//! the elimination's gains to [`MODAL_TOLERANCE`] (a nearly defective `ST`,
//! two modes almost equal, as at critical damping), the caller keeps the
//! elimination: [`Modes::new`] checks at some of the frequencies it is for.

use rustfft::num_complex::Complex;

use crate::model::Discrete;

type C = Complex<f64>;

/// Largest relative difference of a squared gain from the elimination's
/// at which the modal sum is used: below the weights' f32 rounding (6e-8).
/// Both are f64 evaluations of one rational function; they differ most,
/// by up to 2e-9 over the presets at 10–200 km/h and dx 1 mm – 5 m, where
/// a gain is a difference of nearly equal terms (the suspension slope near
/// Nyquist).
pub const MODAL_TOLERANCE: f64 = 1e-8;

/// Solves the 4×4 complex system held augmented in `m` (`m[i][4]` the
/// right-hand side) by Gaussian elimination with partial pivoting,
/// dividing by each pivot once: by its reciprocal, which the back
/// substitution reuses (10 complex divisions were most of the cost of an
/// elimination per frequency).
pub(super) fn solve4(mut m: [[C; 5]; 4]) -> [C; 4] {
    let mut inv = [C::new(0.0, 0.0); 4];
    for col in 0..4 {
        let p = (col..4).max_by(|&a, &b| m[a][col].norm_sqr().total_cmp(&m[b][col].norm_sqr())).expect("rows left");
        m.swap(col, p);
        let pivot = m[col][col];
        let r = 1.0 / pivot.norm_sqr();
        inv[col] = C::new(pivot.re * r, -pivot.im * r);
        for row in col + 1..4 {
            let f = m[row][col] * inv[col];
            // Column `col` of the rows below is not read again.
            for k in col + 1..5 {
                let v = m[col][k];
                m[row][k] -= f * v;
            }
        }
    }
    let mut z = [C::new(0.0, 0.0); 4];
    for i in (0..4).rev() {
        let mut acc = m[i][4];
        for k in i + 1..4 {
            acc -= m[i][k] * z[k];
        }
        z[i] = acc * inv[i];
    }
    z
}

/// The phasors of a list of frequencies [rad/sample]: `e = e^{−jθ}` and
/// `1 − e`, in separate arrays of real and imaginary parts (vector lanes).
#[derive(Debug, Clone, Default)]
pub struct Phasors {
    e_re: Vec<f64>,
    e_im: Vec<f64>,
    d_re: Vec<f64>,
    d_im: Vec<f64>,
}

impl Phasors {
    pub fn new(thetas: impl Iterator<Item = f64>) -> Self {
        let mut p = Phasors::default();
        for theta in thetas {
            let (s, c) = theta.sin_cos();
            let h = (0.5 * theta).sin();
            p.e_re.push(c);
            p.e_im.push(-s);
            p.d_re.push(2.0 * h * h);
            p.d_im.push(s);
        }
        p
    }

    pub fn len(&self) -> usize {
        self.e_re.len()
    }

    pub fn is_empty(&self) -> bool {
        self.e_re.is_empty()
    }

    /// The phasor `e^{−jθ}` of frequency `k`.
    pub fn e(&self, k: usize) -> C {
        C::new(self.e_re[k], self.e_im[k])
    }
}

/// The response quantities of [`Modes`], in order: the sprung-mass
/// acceleration `v·z2`, the tyre load per unit sprung mass `v·(z2 + mu·z4)`,
/// the suspension slope `z3 − z1`.
pub const MODAL_QUANTITIES: usize = 3;

/// One vehicle's recursion as four modes.
#[derive(Debug, Clone)]
pub struct Modes {
    /// `λ_k − 1` per mode.
    mu: [C; 4],
    /// Per quantity, per mode: the residue (the quantity's row of `V`, times `c_k`).
    residue: [[C; 4]; MODAL_QUANTITIES],
}

impl Modes {
    /// The modes of `d` with tyre-to-body mass ratio `mass_ratio`, where
    /// they give the elimination's squared gains within [`MODAL_TOLERANCE`]
    /// at the frequencies `check` of `phasors`; `None` elsewhere (the
    /// caller eliminates).
    pub fn new(d: &Discrete, mass_ratio: f64, phasors: &Phasors, check: impl Iterator<Item = usize>) -> Option<Self> {
        let modes = Self::decompose(d, mass_ratio)?;
        for k in check {
            let e = phasors.e(k);
            let d_e = C::new(phasors.d_re[k], phasors.d_im[k]);
            let want = elimination_gains(d, mass_ratio, e);
            let got = modes.gains_at(e, d_e);
            for (g, w) in got.iter().zip(want) {
                if !((g - w).abs() <= MODAL_TOLERANCE * w.abs()) {
                    return None;
                }
            }
        }
        Some(modes)
    }

    fn decompose(d: &Discrete, mass_ratio: f64) -> Option<Self> {
        let mut m = d.st;
        for (i, row) in m.iter_mut().enumerate() {
            row[i] -= 1.0;
        }
        let guesses = quartic_roots(characteristic_polynomial(&m))?;
        let mut mu = [C::new(0.0, 0.0); 4];
        let mut vectors = [[C::new(0.0, 0.0); 4]; 4];
        for (k, guess) in guesses.into_iter().enumerate() {
            (mu[k], vectors[k]) = refine_eigenpair(&m, guess)?;
        }
        // Two modes that merged into one: V is singular, no modal form.
        let scale = mu.iter().map(|x| x.norm()).fold(0.0, f64::max);
        for i in 0..4 {
            for j in i + 1..4 {
                if (mu[i] - mu[j]).norm() <= 1e-9 * scale {
                    return None;
                }
            }
        }
        // c = V⁻¹·PR, V's columns the eigenvectors.
        let mut aug = [[C::new(0.0, 0.0); 5]; 4];
        for (i, row) in aug.iter_mut().enumerate() {
            for k in 0..4 {
                row[k] = vectors[k][i];
            }
            row[4] = C::new(d.pr[i], 0.0);
        }
        let c = solve4(aug);
        let mut residue = [[C::new(0.0, 0.0); 4]; MODAL_QUANTITIES];
        for k in 0..4 {
            let v = &vectors[k];
            residue[0][k] = v[1] * c[k] * d.v;
            residue[1][k] = (v[1] + v[3] * mass_ratio) * c[k] * d.v;
            residue[2][k] = (v[2] - v[0]) * c[k];
        }
        let finite = mu.iter().chain(residue.iter().flatten()).all(|x| x.re.is_finite() && x.im.is_finite());
        finite.then_some(Modes { mu, residue })
    }

    /// The squared gains at one phasor `e`, given `1 − e`.
    fn gains_at(&self, e: C, one_minus_e: C) -> [f64; MODAL_QUANTITIES] {
        modal_point(self, e.re, e.im, one_minus_e.re, one_minus_e.im)
    }

    /// The squared gains at every frequency of `phasors` into `out` (one
    /// array per quantity, each as long as `phasors`).
    pub fn squared_gains(&self, phasors: &Phasors, out: &mut [Vec<f64>; MODAL_QUANTITIES]) {
        for o in out.iter_mut() {
            o.clear();
            o.resize(phasors.len(), 0.0);
        }
        let [a, l, s] = out;
        modal_sums(self, phasors, a, l, s);
    }
}

crate::kernel::isa::vectorised_fn! {
/// [`Modes::squared_gains`]' loop: frequencies side by side in vector lanes.
fn modal_sums(modes: &Modes, p: &Phasors, a: &mut [f64], l: &mut [f64], s: &mut [f64]) {
    let n = p.len();
    let (e_re, e_im, d_re, d_im) = (&p.e_re[..n], &p.e_im[..n], &p.d_re[..n], &p.d_im[..n]);
    let (a, l, s) = (&mut a[..n], &mut l[..n], &mut s[..n]);
    for i in 0..n {
        [a[i], l[i], s[i]] = modal_point(modes, e_re[i], e_im[i], d_re[i], d_im[i]);
    }
}
}

/// The squared gains at the phasor `e = er + j·ei`, given `1 − e = dr + j·di`:
/// one frequency of [`modal_sums`], in scalar arithmetic that the compiler
/// packs across frequencies (the same bits either way: no reordering, no FMA).
#[inline(always)]
fn modal_point(modes: &Modes, er: f64, ei: f64, dr: f64, di: f64) -> [f64; MODAL_QUANTITIES] {
    let mu = &modes.mu;
    let [ra, rl, rs] = &modes.residue;
    let (mut ar, mut ai, mut lr, mut li, mut sr, mut si) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for k in 0..4 {
        // q = 1/((1 − e) − e·μ_k)
        let den_r = dr - (er * mu[k].re - ei * mu[k].im);
        let den_i = di - (er * mu[k].im + ei * mu[k].re);
        let inv = 1.0 / (den_r * den_r + den_i * den_i);
        let (qr, qi) = (den_r * inv, -den_i * inv);
        ar += ra[k].re * qr - ra[k].im * qi;
        ai += ra[k].re * qi + ra[k].im * qr;
        lr += rl[k].re * qr - rl[k].im * qi;
        li += rl[k].re * qi + rl[k].im * qr;
        sr += rs[k].re * qr - rs[k].im * qi;
        si += rs[k].re * qi + rs[k].im * qr;
    }
    [ar * ar + ai * ai, lr * lr + li * li, sr * sr + si * si]
}

/// Steady-state response of the discrete recursion to a unit slope
/// sinusoid `s_n = e^{jθn}`: `Z = (I − ST·e^{−jθ})⁻¹·PR`, given `e = e^{−jθ}`.
pub(super) fn discrete_state_gain(d: &Discrete, e: C) -> [C; 4] {
    let mut m = [[Complex::new(0.0, 0.0); 5]; 4];
    for i in 0..4 {
        for j in 0..4 {
            m[i][j] = Complex::new(if i == j { 1.0 } else { 0.0 }, 0.0) - e * d.st[i][j];
        }
        m[i][4] = Complex::new(d.pr[i], 0.0);
    }
    solve4(m)
}

/// The elimination's squared gains of [`Modes`]' quantities at phasor `e`.
pub(super) fn elimination_gains(d: &Discrete, mass_ratio: f64, e: C) -> [f64; MODAL_QUANTITIES] {
    let z = discrete_state_gain(d, e);
    [(z[1] * d.v).norm_sqr(), ((z[1] + z[3] * mass_ratio) * d.v).norm_sqr(), (z[2] - z[0]).norm_sqr()]
}

/// Coefficients `[c0, c1, c2, c3]` of `det(xI − m) = x⁴ + c3·x³ + c2·x² + c1·x + c0`
/// (Faddeev–LeVerrier).
fn characteristic_polynomial(m: &[[f64; 4]; 4]) -> [f64; 4] {
    let trace = |a: &[[f64; 4]; 4]| (0..4).map(|i| a[i][i]).sum::<f64>();
    let mut c = [0.0; 4];
    let mut mk = *m;
    c[3] = -trace(&mk);
    for (k, slot) in [(2usize, 2usize), (3, 1), (4, 0)] {
        let mut shifted = mk;
        for (i, row) in shifted.iter_mut().enumerate() {
            row[i] += c[slot + 1];
        }
        mk = crate::model::discrete::mat_mul(m, &shifted);
        c[slot] = -trace(&mk) / k as f64;
    }
    c
}

/// The four roots of the monic quartic with coefficients `[c0, c1, c2, c3]`
/// (Durand–Kerner), to start [`refine_eigenpair`] from.
fn quartic_roots(c: [f64; 4]) -> Option<[C; 4]> {
    let p = |x: C| (((x + c[3]) * x + c[2]) * x + c[1]) * x + c[0];
    // Every root lies within the Cauchy bound.
    let bound = 1.0 + c.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let start = C::new(0.4, 0.9);
    let mut z = [C::new(0.0, 0.0); 4];
    let mut w = C::new(bound.min(1.0), 0.0);
    for zk in z.iter_mut() {
        w *= start;
        *zk = w;
    }
    for _ in 0..500 {
        let mut moved: f64 = 0.0;
        for k in 0..4 {
            let mut den = C::new(1.0, 0.0);
            for j in 0..4 {
                if j != k {
                    den *= z[k] - z[j];
                }
            }
            let step = p(z[k]) / den;
            z[k] -= step;
            moved = moved.max(step.norm() / z[k].norm().max(f64::MIN_POSITIVE));
        }
        if moved < 1e-13 {
            break;
        }
    }
    z.iter().all(|x| x.re.is_finite() && x.im.is_finite()).then_some(z)
}

/// An eigenvalue of `m` near `guess` and its unit eigenvector, by inverse
/// iteration with the eigenvalue re-estimated at each step (the shift kept
/// 1e-7 off it, so that the system stays solvable).
fn refine_eigenpair(m: &[[f64; 4]; 4], guess: C) -> Option<(C, [C; 4])> {
    let mut lambda = guess;
    let mut v = [C::new(1.0, 0.0), C::new(0.7, 0.3), C::new(-0.4, 0.1), C::new(0.2, -0.6)];
    for _ in 0..4 {
        let shift = lambda + C::new(0.0, 1e-7 * lambda.norm().max(f64::MIN_POSITIVE));
        let mut aug = [[C::new(0.0, 0.0); 5]; 4];
        for i in 0..4 {
            for j in 0..4 {
                aug[i][j] = C::new(m[i][j], 0.0) - if i == j { shift } else { C::new(0.0, 0.0) };
            }
            aug[i][4] = v[i];
        }
        let x = solve4(aug);
        // (m − shift)·x = v with x ≈ v/(λ − shift): λ − shift by least squares.
        let (mut xv, mut xx) = (C::new(0.0, 0.0), 0.0);
        for i in 0..4 {
            xv += x[i].conj() * v[i];
            xx += x[i].norm_sqr();
        }
        if !(xx.is_finite() && xx > 0.0) {
            return None;
        }
        lambda = shift + xv / xx;
        let norm = xx.sqrt();
        v = x.map(|xi| xi / norm);
    }
    Some((lambda, v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Vehicle;

    /// `points` frequencies spread over (0, π) rad/sample.
    fn every_frequency(points: usize) -> Phasors {
        Phasors::new((0..points).map(|i| std::f64::consts::PI * (i as f64 + 0.5) / points as f64))
    }

    #[test]
    #[allow(clippy::print_stderr)] // says how close the two forms came, and which were left to the elimination
    fn modal_gains_match_the_elimination_for_every_preset_speed_and_interval() {
        let mut worst: f64 = 0.0;
        let (mut modal, mut eliminated) = (0, Vec::new());
        for preset in ["golden_car", "hsri_car", "bpr_car", "quarter_truck", "trri_truck", "todd_truck"] {
            let v = Vehicle::preset(preset).unwrap();
            for kmh in [10.0, 50.0, 80.0, 110.0, 200.0] {
                for dx in [0.001, 0.025, 0.25, 1.0, 5.0] {
                    let d = Discrete::new(&v, kmh / 3.6, dx);
                    let phasors = every_frequency(997);
                    let Some(modes) = Modes::new(&d, v.mu, &phasors, 0..phasors.len()) else {
                        eliminated.push(format!("{preset} {kmh} km/h dx {dx}"));
                        continue;
                    };
                    modal += 1;
                    let mut out: [Vec<f64>; 3] = Default::default();
                    modes.squared_gains(&phasors, &mut out);
                    for k in 0..phasors.len() {
                        let want = elimination_gains(&d, v.mu, phasors.e(k));
                        for q in 0..3 {
                            let rel = (out[q][k] - want[q]).abs() / want[q];
                            worst = worst.max(rel);
                            assert!(
                                rel <= MODAL_TOLERANCE,
                                "{preset} {kmh} km/h dx {dx} point {k} quantity {q}: {} vs {}",
                                out[q][k],
                                want[q]
                            );
                        }
                    }
                }
            }
        }
        // Road speeds at profiler intervals are all modal; only a
        // recursion whose modes have decayed to nothing in a step is not.
        assert!(eliminated.iter().all(|c| c.ends_with("10 km/h dx 5")), "eliminated: {eliminated:?}");
        eprintln!("{modal} modal, {} eliminated: {eliminated:?}", eliminated.len());
        eprintln!("worst relative difference of the modal gains from the elimination: {worst:.1e}");
    }

    #[test]
    fn the_vector_loop_gives_what_one_frequency_at_a_time_gives() {
        let v = Vehicle::preset("quarter_truck").unwrap();
        let d = Discrete::new(&v, 22.0, 0.025);
        let phasors = every_frequency(101);
        let modes = Modes::new(&d, v.mu, &phasors, 0..0).unwrap();
        let mut out: [Vec<f64>; 3] = Default::default();
        modes.squared_gains(&phasors, &mut out);
        for k in 0..phasors.len() {
            let one = modes.gains_at(phasors.e(k), C::new(phasors.d_re[k], phasors.d_im[k]));
            for q in 0..3 {
                assert_eq!(out[q][k].to_bits(), one[q].to_bits(), "point {k} quantity {q}");
            }
        }
    }

    #[test]
    fn a_vehicle_at_critical_damping_is_left_to_the_elimination() {
        // Two equal wheel modes: c chosen so that the wheel mode is critically
        // damped on its own, which pushes the modes together; whatever the
        // decomposition gives, it is used only where it matches.
        let phasors = every_frequency(64);
        let mut refused = 0;
        for c in [1.0, 4.7, 20.0, 60.0, 200.0, 2000.0] {
            let v = Vehicle { c, ..Vehicle::preset("quarter_truck").unwrap() };
            let d = Discrete::new(&v, 20.0, 0.25);
            match Modes::new(&d, v.mu, &phasors, 0..phasors.len()) {
                Some(m) => {
                    let mut out: [Vec<f64>; 3] = Default::default();
                    m.squared_gains(&phasors, &mut out);
                    for k in 0..phasors.len() {
                        let want = elimination_gains(&d, v.mu, phasors.e(k));
                        for q in 0..3 {
                            assert!((out[q][k] - want[q]).abs() <= MODAL_TOLERANCE * want[q], "c {c} point {k}");
                        }
                    }
                }
                None => refused += 1,
            }
        }
        assert!(refused < 6, "the modal form serves ordinary damping");
    }

    #[test]
    fn eigenvalues_of_a_diagonal_matrix_are_its_diagonal() {
        let m = [[-0.1, 0.0, 0.0, 0.0], [0.0, -0.02, 0.0, 0.0], [0.0, 0.0, -0.3, 0.0], [0.0, 0.0, 0.0, -0.005]];
        let roots = quartic_roots(characteristic_polynomial(&m)).unwrap();
        let mut got: Vec<f64> = roots.iter().map(|r| refine_eigenpair(&m, *r).unwrap().0.re).collect();
        got.sort_by(f64::total_cmp);
        for (g, w) in got.iter().zip([-0.3, -0.1, -0.02, -0.005]) {
            assert!((g - w).abs() < 1e-14, "{g} vs {w}");
        }
    }
}
