//! Kernel throughput: `cargo bench --bench kernel`.
//!
//! Fixed-seed synthetic slopes (ISO 8608 class C random walk). Counters:
//! `items` = input samples (or lane-steps for the batch and fleet cases).
//! `TRRI_ISA=portable|avx2|avx512` forces a kernel build for comparison.
//! The series cases run the whole engine (both passes, the f64 scan and the
//! block reduction) on the CPU backend, chunked as a job would chunk them.
// Tests report what they measured and skipped on stdout/stderr.
#![allow(clippy::print_stdout, clippy::print_stderr)]

use divan::counter::ItemsCount;
use divan::Bencher;
use trri::engine::{execute, Backend, LanePlan, Segment, Variant, DEFAULT_CHUNK};
use trri::interrupt::Cancel;
use trri::kernel::accumulate::accumulate;
use trri::kernel::isa::{isa, lanes_per_batch};
use trri::kernel::layout::{blocks_in, AccumulateLane, BlockSums, LaneCoeffs, LaneSegment, CPU_BLOCK};
use trri::model::{Discrete, Vehicle};

fn main() {
    // A forced build that names none, or one this CPU cannot run, stops the benchmark.
    if let Err(e) = trri::kernel::isa::requested() {
        eprintln!("{e}");
        std::process::exit(2);
    }
    eprintln!("kernel ISA: {:?}, {} lanes per batch, {} rayon threads", isa(), lanes_per_batch(), rayon::current_num_threads());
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

fn plan(series: &[f32], variants: Vec<Variant>) -> LanePlan {
    let (segs, n_slots) = segments(series.len(), 1609);
    let mut plan = LanePlan::new();
    plan.add(series, variants, segs, n_slots, DEFAULT_CHUNK);
    plan.fit_chunks(Backend::cpu().target_lanes());
    plan
}

const N: usize = 1 << 24;

/// One golden-car pass (both passes of the chunked integration, engine's chunking) over 16 M samples at 0.1 m.
#[divan::bench(sample_count = 10)]
fn golden_car_series(b: Bencher<'_, '_>) {
    let series = slopes(N, 1);
    let car = Vehicle::golden_car();
    let plan = plan(&series, vec![Variant::new(&car, &Discrete::new(&car, 80.0 / 3.6, 0.1), [0.0; 4])]);
    let backend = Backend::cpu();
    b.counter(ItemsCount::new(N)).bench(|| execute(&backend, &plan, &Cancel::new()).unwrap());
}

/// A 16-variant fleet over 1 M samples: counter is lane-steps (16 × samples).
#[divan::bench(sample_count = 10)]
fn fleet_16_variants(b: Bencher<'_, '_>) {
    let n = 1 << 20;
    let series = slopes(n, 2);
    let vars: Vec<Variant> = (0..16)
        .map(|k| {
            let v = Vehicle::new("v", 150.0 + 40.0 * k as f64, 118.0, 4.7, 0.146, 4536.0).unwrap();
            Variant::new(&v, &Discrete::new(&v, (40.0 + 5.0 * k as f64) / 3.6, 0.1), [0.0; 4])
        })
        .collect();
    let plan = plan(&series, vars);
    let backend = Backend::cpu();
    b.counter(ItemsCount::new(16 * n)).bench(|| execute(&backend, &plan, &Cancel::new()).unwrap());
}

/// One batch of lanes through the pass-2 twin on one core: counter is
/// lane-steps. Each lane has 0.1-mi intervals (1609 steps) starting at its own
/// offset, as the chunks of a real run do.
#[divan::bench(sample_count = 20)]
fn batch_one_core(b: Bencher<'_, '_>) {
    let lanes_n = lanes_per_batch();
    let steps = 65_536u32;
    let input = slopes(steps as usize * lanes_n, 3);
    let car = Vehicle::golden_car();
    let coeffs = [LaneCoeffs::new(&Discrete::new(&car, 80.0 / 3.6, 0.1), &car)];
    let mut segs: Vec<LaneSegment> = Vec::new();
    let mut lanes: Vec<AccumulateLane> = Vec::new();
    let mut next = 0u32;
    for l in 0..lanes_n as u32 {
        let first_segment = segs.len() as u32;
        let first_block = next;
        let (mut t, mut len) = (0u32, l * 101 + 7);
        while t < steps {
            let n = len.min(steps - t);
            segs.push(LaneSegment { len: n, keep: 1 });
            next += blocks_in(t, n, CPU_BLOCK);
            t += n;
            len = 1609;
        }
        let segment_count = segs.len() as u32 - first_segment;
        lanes.push(AccumulateLane { input_start: l * steps, steps, first_segment, segment_count, first_block, ..Default::default() });
    }
    let mut out = vec![BlockSums::default(); next as usize];
    b.counter(ItemsCount::new(steps as usize * lanes_n))
        .bench_local(|| accumulate(isa(), &input, &coeffs, &lanes, &segs, CPU_BLOCK, &mut out, 0));
}
