//! Lane kernel vs the f64 reference; chunk-size and thread-count invariance.

use trri::engine::reference;
use trri::engine::{Segment, Sums, Variant};
use trri::kernel::accumulate::accumulate;
use trri::kernel::isa::Isa;
use trri::kernel::layout::{blocks_in, AccumulateLane, BlockSums, LaneCoeffs, LaneSegment, CPU_BLOCK};
use trri::model::{Discrete, Vehicle};

use crate::common::{integrate_series, rel_diff, Rng};

/// Random-walk profile slopes of ISO 8608 class C (white slope spectrum).
fn class_c_slopes(n: usize, dx: f64, seed: u64) -> Vec<f64> {
    let gd0 = 256e-6; // m³, class C geometric mean
    let gs = (2.0 * std::f64::consts::PI * 0.1f64).powi(2) * gd0;
    let sigma = (gs / (2.0 * dx)).sqrt();
    let mut rng = Rng::new(seed);
    (0..n).map(|_| sigma * rng.normal()).collect()
}

fn fixed_segments(n: usize, len: usize) -> (Vec<Segment>, usize) {
    let mut segs = Vec::new();
    let mut t = 0;
    let mut slot = 0;
    while t < n {
        let l = len.min(n - t);
        segs.push(Segment { len: l as u32, slot });
        slot += 1;
        t += l;
    }
    (segs, slot as usize)
}

/// Asserts every sum agrees within `tol` (relative) and returns the worst deviation.
fn assert_sums_close(what: &str, a: &Sums, b: &Sums, tol: f64) -> f64 {
    assert_eq!(a.n, b.n, "{what}: step counts");
    let mut worst: f64 = 0.0;
    for (name, x, y) in
        [("r", a.r, b.r), ("r2", a.r2, b.r2), ("a2", a.a2, b.a2), ("a_max", a.a_max, b.a_max), ("f2", a.f2, b.f2), ("q4", a.q4, b.q4)]
    {
        let e = rel_diff(x, y, 1e-7 * a.n as f64);
        assert!(e < tol, "{what}: {name}: {x} vs {y} (rel {e:.2e} > {tol:.0e})");
        worst = worst.max(e);
    }
    // Σf is a sum of zero-mean terms: compare against the scale of Σ|f| ~ sqrt(n·Σf²).
    let scale = (a.f2 * a.n as f64).sqrt().max(1e-12);
    assert!((a.f - b.f).abs() / scale < tol, "{what}: f: {} vs {}", a.f, b.f);
    worst
}

fn variants(dx: f64, z0: f64) -> (Vec<Vehicle>, Vec<f64>, Vec<Variant>) {
    let vehicles = vec![Vehicle::golden_car(), Vehicle::trri_truck(), Vehicle::preset("quarter_truck").unwrap()];
    let speeds = vec![80.0 / 3.6, 60.0 / 3.6, 100.0 / 3.6];
    let vars = vehicles.iter().zip(&speeds).map(|(v, &s)| Variant::new(v, &Discrete::new(v, s, dx), [z0, 0.0, z0, 0.0])).collect();
    (vehicles, speeds, vars)
}

#[test]
fn f32_chunked_kernel_matches_f64_reference() {
    let dx = 0.25;
    let slopes = class_c_slopes(100_003, dx, 7);
    let series: Vec<f32> = slopes.iter().map(|&s| s as f32).collect();
    let (segs, n_slots) = fixed_segments(slopes.len(), 640);
    let (vehicles, speeds, vars) = variants(dx, 0.002);
    let got = integrate_series(&series, &vars, &segs, n_slots, 8192);
    for (v, vehicle) in vehicles.iter().enumerate() {
        // The reference sees the same f32-rounded input: this measures the kernel.
        let input: Vec<f64> = series.iter().map(|&s| s as f64).collect();
        let (want, _) = reference::simulate(vehicle, &Discrete::new(vehicle, speeds[v], dx), &input, vars[v].z0, &segs);
        let mut worst: f64 = 0.0;
        for (slot, w) in want {
            worst = worst.max(assert_sums_close(&format!("{} slot {slot}", vehicle.name), &got[v][slot as usize], &w, 1e-4));
        }
        eprintln!("f32 kernel vs f64 reference, {}: worst relative deviation {worst:.1e}", vehicle.name);
    }
}

/// Block sums of every kept block of five unequal lanes, built for `isa`.
fn isa_blocks(isa: Isa) -> Vec<BlockSums> {
    let dx = 0.1;
    let slopes = class_c_slopes(5000, dx, 3);
    let series: Vec<f32> = slopes.iter().map(|&s| s as f32).collect();
    let car = Vehicle::golden_car();
    let coeffs = [LaneCoeffs::new(&Discrete::new(&car, 22.0, dx), &car)];
    // Five lanes of unequal length, with segments that end off the block grid
    // and a lead-in that is integrated but not kept.
    let mut segments = Vec::new();
    let mut lanes = Vec::new();
    let mut blocks = 0u32;
    for k in 0..5u32 {
        let steps = 4950 - 37 * k;
        let parts = [(13 + k, 0), (2000, 1), (steps - 2013 - k, 1)];
        let first_segment = segments.len() as u32;
        let first_block = blocks;
        let mut t = 0;
        for (len, keep) in parts {
            segments.push(LaneSegment { len, keep });
            if keep == 1 {
                blocks += blocks_in(t, len, CPU_BLOCK);
            }
            t += len;
        }
        lanes.push(AccumulateLane {
            input_start: k * 10,
            steps,
            coeff: 0,
            first_segment,
            segment_count: 3,
            first_block,
            ..Default::default()
        });
    }
    // The ISA itself, never a silent downgrade (`accumulate` would run the best the CPU has).
    assert_eq!(isa.supported(), isa, "this CPU lacks {isa:?}: the test of that build cannot run here");
    let mut out = vec![BlockSums::default(); blocks as usize];
    accumulate(isa, &series, &coeffs, &lanes, &segments, CPU_BLOCK, &mut out, 0);
    out
}

fn assert_agrees_with_portable(isa: Isa) {
    let base = isa_blocks(Isa::Portable);
    assert!(base.iter().all(|b| b.r > 0.0 && b.a2 > 0.0), "every kept block has sums");
    let mut worst: f64 = 0.0;
    for (k, (a, b)) in base.iter().zip(&isa_blocks(isa)).enumerate() {
        let fields = [
            ("r", a.r, b.r),
            ("r2", a.r2, b.r2),
            ("a2", a.a2, b.a2),
            ("q4", a.q4, b.q4),
            ("a_max", a.a_max, b.a_max),
            ("lift", a.lift, b.lift),
        ];
        for (name, x, y) in fields {
            let e = rel_diff(x as f64, y as f64, 1e-9);
            assert!(e < 1e-5, "{isa:?} block {k}: {name} {x} vs {y}");
            worst = worst.max(e);
        }
    }
    eprintln!("portable vs {isa:?} block sums: worst relative deviation {worst:.1e}");
}

/// The build the team's machines run (Zen 1 and Zen 3 both have AVX2).
#[test]
fn the_avx2_build_agrees_with_the_portable_one() {
    assert_agrees_with_portable(Isa::Avx2);
}

/// Ignored by name where it cannot run: `cargo test -- --ignored avx512` on an AVX-512 machine.
#[test]
#[ignore = "needs an AVX-512 CPU (none here); run it with --ignored on one"]
fn the_avx512_build_agrees_with_the_portable_one() {
    assert_agrees_with_portable(Isa::Avx512);
}

#[test]
fn chunk_size_and_thread_count_do_not_change_results() {
    let dx = 0.05;
    let slopes = class_c_slopes(150_000, dx, 11);
    let series: Vec<f32> = slopes.iter().map(|&s| s as f32).collect();
    let (segs, n_slots) = fixed_segments(series.len(), 3218);
    let (_, _, vars) = variants(dx, -0.01);
    let run = |chunk: usize, threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| integrate_series(&series, &vars, &segs, n_slots, chunk))
    };
    let base = run(8192, 2);
    let mut worst: f64 = 0.0;
    for (chunk, threads) in [(64, 2), (1000, 1), (8192, 1), (65536, 2), (200_000, 1)] {
        let got = run(chunk, threads);
        for v in 0..vars.len() {
            for s in 0..n_slots {
                worst = worst.max(assert_sums_close(
                    &format!("chunk {chunk}, {threads} threads, variant {v}, slot {s}"),
                    &got[v][s],
                    &base[v][s],
                    1e-6,
                ));
            }
        }
    }
    eprintln!("chunk sizes 64…200000, 1 and 2 threads: worst relative deviation {worst:.1e}");
}

/// The device's pairwise reduction (`reduce_blocks`, twin) on the longest
/// slot one lane can hold (a chunk of 2²⁰ steps in 64-step blocks: 16 384
/// blocks), against the exact sum in f64: within the documented bound
/// γ_d·Σ|bᵢ| for every additive field, and maxima exact. Also shows the tree
/// is much closer than a plain f32 running sum, whose bound is m·u.
#[test]
fn pairwise_block_reduction_within_its_error_bound_on_the_longest_slot() {
    use trri::engine::plan::MAX_CHUNK;
    use trri::kernel::reduce_blocks::{reduce_span, tree_error_bound};
    let m = MAX_CHUNK / CPU_BLOCK as usize;
    assert_eq!(m, 16_384);
    let mut rng = Rng::new(20);
    // Block sums of 64 steps of a class-C profile's response: positive sums of
    // squares spread over four decades, signed load sums, and small maxima.
    let blocks: Vec<BlockSums> = (0..m)
        .map(|_| {
            let scale = 10f64.powf(4.0 * rng.uniform()) as f32;
            BlockSums {
                r: scale * 1e-3,
                r2: scale * scale * 1e-8,
                a2: scale * 0.3,
                f: (rng.normal() * 50.0) as f32,
                f2: scale * 40.0,
                q4: 64.0 + scale,
                a_max: scale,
                lift: 0.0,
                q_max: 1.0 + 0.1 * scale,
            }
        })
        .collect();
    let fields = |b: &BlockSums| [b.r, b.r2, b.a2, b.f, b.f2, b.q4];
    let bound = tree_error_bound(m);
    let mut tree_blocks = blocks.clone();
    let tree = reduce_span(&mut tree_blocks);
    for k in 0..6 {
        let exact: f64 = blocks.iter().map(|b| fields(b)[k] as f64).sum();
        let abs_sum: f64 = blocks.iter().map(|b| (fields(b)[k] as f64).abs()).sum();
        let err = (fields(&tree)[k] as f64 - exact).abs();
        assert!(err <= bound * abs_sum, "field {k}: error {err:.3e} over the bound {:.3e}", bound * abs_sum);
        eprintln!("field {k}: pairwise error {:.2e} of Σ|b| (bound {bound:.2e})", err / abs_sum);
    }
    let max = blocks.iter().map(|b| b.a_max).fold(0.0f32, f32::max);
    assert_eq!(tree.a_max, max, "maxima are exact");
}

/// The pass-1 window is the fewest steps whose transition power is below
/// f32's unit roundoff, found exactly (not a power of two), with the powers
/// multiplied out here step by step.
#[test]
fn settle_window_is_the_fewest_steps_below_f32_roundoff() {
    use trri::engine::plan::{MAX_CHUNK, SETTLE_TOL};
    let norm = |m: &[[f64; 4]; 4]| m.iter().map(|r| r.iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
    let mul = |a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]| {
        let mut c = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                c[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        c
    };
    assert_eq!(SETTLE_TOL, 2f64.powi(-24));
    for (v, speed, dx) in
        [(Vehicle::golden_car(), 80.0, 0.25), (Vehicle::trri_truck(), 64.0, 0.025), (Vehicle::trri_truck(), 100.0, 0.1524)]
    {
        let d = Discrete::new(&v, speed / 3.6, dx);
        let n = d.settle_steps(SETTLE_TOL, MAX_CHUNK);
        let mut p = d.st;
        for k in 1..n {
            assert!(norm(&p) >= SETTLE_TOL, "{} at {speed} km/h: ‖ST^{k}‖ below the tolerance before the window {n}", v.name);
            p = mul(&p, &d.st);
        }
        assert!(norm(&p) < SETTLE_TOL, "{}: ‖ST^{n}‖ = {:.2e}", v.name, norm(&p));
        eprintln!("{} at {speed} km/h, dx {dx} m: window {n} steps", v.name);
    }
}

/// On a hardware GPU (`windows_per_chunk` 4) a wide fleet's series get
/// chunks of at least four pass-1 windows, so pass 1 costs at most a quarter
/// of pass 2; a narrow fleet keeps its short chunks (lanes to fill the card).
#[test]
fn a_wide_fleet_gets_chunks_of_four_settle_windows_on_a_hardware_gpu() {
    use trri::engine::plan::{LanePlan, DEFAULT_CHUNK, MAX_CHUNK, WIDE_FLEET_VARIANTS};
    let dx = 0.025;
    let n = 400_000;
    let slopes = vec![0.0f32; n];
    let truck = |k1: f64| Vehicle::new("t", k1, 118.0, 4.7, 0.146, 4536.0).unwrap();
    let wide: Vec<Variant> = (0..WIDE_FLEET_VARIANTS)
        .map(|k| {
            let v = truck(300.0 + 10.0 * k as f64);
            Variant::new(&v, &Discrete::new(&v, 80.0 / 3.6, dx), [0.0; 4])
        })
        .collect();
    let narrow = wide[..4].to_vec();
    let window = wide.iter().map(|v| v.settle).max().unwrap();
    assert!(window > DEFAULT_CHUNK / 4, "the truck's window ({window} steps) is what makes short chunks costly");
    let mut plan = LanePlan::new();
    let seg = vec![Segment { len: n as u32, slot: 0 }];
    plan.add(&slopes, wide, seg.clone(), 1, DEFAULT_CHUNK);
    plan.add(&slopes, narrow, seg, 1, DEFAULT_CHUNK);
    let mut gpu = plan.clone();
    gpu.fit_chunks_within(1 << 19, MAX_CHUNK, 4);
    plan.fit_chunks_within(1 << 19, MAX_CHUNK, 0);
    assert_eq!(plan.series[0].chunk, DEFAULT_CHUNK);
    assert_eq!(gpu.series[0].chunk, 4 * window, "wide fleet: four windows");
    assert_eq!(gpu.series[1].chunk, DEFAULT_CHUNK, "narrow fleet: unchanged");
}
