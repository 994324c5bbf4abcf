//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// Path of a file in the repository.
pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs one series through the engine on the CPU backend with a fixed chunk length:
/// per variant, the sums of each slot.
pub fn integrate_series(
    series: &[f32],
    vars: &[trri::engine::Variant],
    segs: &[trri::engine::Segment],
    n_slots: usize,
    chunk: usize,
) -> Vec<Vec<trri::engine::Sums>> {
    let mut plan = trri::engine::LanePlan::new();
    plan.add(series, vars.to_vec(), segs.to_vec(), n_slots, chunk);
    trri::engine::execute(&trri::engine::Backend::cpu(), &plan).unwrap().remove(0)
}

/// Relative difference, with an absolute floor for values near zero.
pub fn rel_diff(a: f64, b: f64, abs_floor: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(abs_floor)
}

/// Deterministic xorshift-based normal samples for synthetic profiles.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}
