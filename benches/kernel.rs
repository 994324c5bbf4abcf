//! Kernel throughput: `cargo bench --bench kernel`.
//!
//! Fixed-seed synthetic slopes (ISO 8608 class C random walk). Counters:
//! `items` = input samples (or lane-steps for the batch and fleet cases).
//! `TRRI_ISA=portable|avx2|avx512` forces a kernel build for comparison.

use divan::counter::ItemsCount;
use divan::Bencher;
use trri::kernel::chunked::auto_chunk;
use trri::kernel::lane::{integrate_batch, lanes_per_batch, Lane, LaneCoeffs};
use trri::kernel::{integrate_series, Segment, Variant};
use trri::model::{Discrete, Vehicle};

fn main() {
    eprintln!(
        "kernel ISA: {:?}, {} lanes per batch, {} rayon threads",
        trri::kernel::lane::isa(),
        lanes_per_batch(),
        rayon::current_num_threads()
    );
    divan::main();
}

fn slopes(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed | 1;
    let sigma = 0.0318f64; // class C at 0.1 m
    (0..n)
        .map(|_| {
            // xorshift + sum of uniforms: cheap approximately normal samples.
            let mut acc = 0.0;
            for _ in 0..4 {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                acc += (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            }
            (acc * sigma * 1.732) as f32
        })
        .collect()
}

fn segments(n: usize, len: usize) -> (Vec<Segment>, usize) {
    let mut out = Vec::new();
    let mut t = 0;
    while t < n {
        let l = len.min(n - t);
        out.push(Segment { len: l as u32, slot: out.len() as u32 });
        t += l;
    }
    let k = out.len();
    (out, k)
}

const N: usize = 1 << 24;

/// One golden-car pass (both passes of the chunked integration, engine's chunking) over 16 M samples at 0.1 m.
#[divan::bench(sample_count = 10)]
fn golden_car_series(b: Bencher) {
    let series = slopes(N, 1);
    let (segs, n_slots) = segments(N, 1609);
    let car = Vehicle::golden_car();
    let var = [Variant::new(&car, &Discrete::new(&car, 80.0 / 3.6, 0.1), [0.0; 4])];
    let chunk = auto_chunk(N, 1, 8192);
    b.counter(ItemsCount::new(N)).bench(|| integrate_series(&series, &var, &segs, n_slots, chunk));
}

/// A 16-variant fleet over 1 M samples: counter is lane-steps (16 × samples).
#[divan::bench(sample_count = 10)]
fn fleet_16_variants(b: Bencher) {
    let n = 1 << 20;
    let series = slopes(n, 2);
    let (segs, n_slots) = segments(n, 1609);
    let vars: Vec<Variant> = (0..16)
        .map(|k| {
            let v = Vehicle::new("v", 150.0 + 40.0 * k as f64, 118.0, 4.7, 0.146, 4536.0).unwrap();
            Variant::new(&v, &Discrete::new(&v, (40.0 + 5.0 * k as f64) / 3.6, 0.1), [0.0; 4])
        })
        .collect();
    let chunk = auto_chunk(n, 16, 8192);
    b.counter(ItemsCount::new(16 * n)).bench(|| integrate_series(&series, &vars, &segs, n_slots, chunk));
}

/// One batch of lanes on one core, accumulating: counter is lane-steps.
#[divan::bench(sample_count = 20)]
fn batch_one_core(b: Bencher) {
    let lanes_n = lanes_per_batch();
    let steps = 65_536;
    let series = slopes(steps * lanes_n, 3);
    let car = Vehicle::golden_car();
    let coeffs = LaneCoeffs::new(&Discrete::new(&car, 80.0 / 3.6, 0.1), &car);
    let segs: Vec<Segment> = (0..steps / 1024).map(|k| Segment { len: 1024, slot: k as u32 }).collect();
    let lanes: Vec<Lane> =
        (0..lanes_n).map(|l| Lane { input: &series[l * steps..(l + 1) * steps], coeffs: &coeffs, z0: [0.0; 4], segments: &segs }).collect();
    b.counter(ItemsCount::new(steps * lanes_n)).bench(|| integrate_batch(&lanes));
}
