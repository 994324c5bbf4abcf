//! `trri bench`: the backends on a fleet workload that the binary generates
//! itself (a synthetic class-C network and a sweep of truck variants), so it
//! runs from the release binary alone on a machine with no toolchain and no
//! network. Reports pass-2 lane-steps per second per backend, and checks that
//! the backends agree.

use std::time::{Duration, Instant};

use crate::engine::{execute, Backend, LanePlan, Segment, Sums, Variant, DEFAULT_CHUNK};
use crate::indices::intervals::{fixed, Locator, DEFAULT_INTERVAL_M};
use crate::model::{Discrete, Vehicle};

/// The workload and what to run it on.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub lane_km: f64,
    pub dx_m: f64,
    /// Vehicle variants (a sweep of stiffness and damping around `trri_truck`).
    pub vehicles: usize,
    pub speeds_kmh: Vec<f64>,
    /// Timed repetitions per backend (the best and the median are reported).
    pub repeat: usize,
    pub backends: Vec<Backend>,
}

/// One backend's figures.
#[derive(Debug, Clone)]
pub struct BenchResult {
    pub backend: String,
    pub best: Duration,
    pub median: Duration,
    /// Pass-2 lane-steps per second at the best time.
    pub lane_steps_per_s: f64,
}

/// Runs of about 5 km, like a profiler's runs.
const RUN_M: f64 = 5000.0;

/// `vehicles` variants: k1 150–750 s⁻², k2 80–280 s⁻², c 2–8 s⁻¹ on a grid.
pub fn sweep(vehicles: usize) -> Vec<Vehicle> {
    (0..vehicles)
        .map(|i| {
            let f = |k: usize, n: usize| (k % n) as f64 / (n - 1).max(1) as f64;
            let k1 = 150.0 + 600.0 * f(i, 8);
            let k2 = 80.0 + 200.0 * f(i / 8, 4);
            let c = 2.0 + 6.0 * f(i / 32, 4);
            Vehicle::new(&format!("v{i:03}"), k1, k2, c, 0.146, 4536.0).expect("the sweep is in range")
        })
        .collect()
}

/// The synthetic network's slope series (grade removed) and their segments.
fn network(cfg: &BenchConfig) -> Vec<(Vec<f32>, Vec<Segment>, usize)> {
    let mut rng = crate::synth::Rng::new(2026);
    let total = (cfg.lane_km * 1000.0 / cfg.dx_m).round() as usize;
    let per_run = (RUN_M / cfg.dx_m).round() as usize;
    let mut out = Vec::new();
    let mut done = 0;
    while done < total {
        let n = per_run.min(total - done).max(2);
        let (y, _) = crate::synth::two_paths(n, cfg.dx_m, 256e-6, &mut rng);
        let grade = (y[n - 1] - y[0]) as f64 / ((n - 1) as f64 * cfg.dx_m);
        let slopes: Vec<f32> = y.windows(2).map(|w| ((w[1] - w[0]) as f64 / cfg.dx_m - grade) as f32).collect();
        let end = (n - 1) as f64 * cfg.dx_m;
        let iv = fixed(0.0, end, DEFAULT_INTERVAL_M, u64::MAX).expect("a synthetic run of plausible length");
        let segs = Locator::new(&iv).segments(slopes.len(), cfg.dx_m, cfg.dx_m);
        out.push((slopes, segs, iv.len()));
        done += n;
    }
    out
}

fn plan(series: &[(Vec<f32>, Vec<Segment>, usize)], variants: &[Variant], backend: &Backend) -> LanePlan {
    let mut plan = LanePlan::new();
    for (s, segs, n_slots) in series {
        plan.add(s, variants.to_vec(), segs.clone(), *n_slots, DEFAULT_CHUNK);
    }
    backend.fit_chunks(&mut plan);
    plan
}

/// Runs the workload on every backend; `report` gets each line as it is ready.
pub fn run(cfg: &BenchConfig, report: &mut dyn FnMut(&str) -> anyhow::Result<()>) -> anyhow::Result<Vec<BenchResult>> {
    let vehicles = sweep(cfg.vehicles);
    let variants: Vec<Variant> = vehicles
        .iter()
        .flat_map(|v| cfg.speeds_kmh.iter().map(move |&s| Variant::new(v, &Discrete::new(v, s / 3.6, cfg.dx_m), [0.0; 4])))
        .collect();
    let series = network(cfg);
    let samples: usize = series.iter().map(|s| s.0.len()).sum();
    let lane_steps = (samples * variants.len()) as f64;
    report(&format!(
        "trri bench: {} lane-km at {} m ({} runs, {:.2} M samples), {} vehicles × {} speeds = {} variants: {:.3} G lane-steps per pass",
        cfg.lane_km,
        cfg.dx_m,
        series.len(),
        samples as f64 / 1e6,
        vehicles.len(),
        cfg.speeds_kmh.len(),
        variants.len(),
        lane_steps / 1e9
    ))?;
    let mut results = Vec::new();
    let mut reference: Option<(String, Vec<Vec<Vec<Sums>>>)> = None;
    for backend in &cfg.backends {
        let plan = plan(&series, &variants, backend);
        let mut times = Vec::new();
        let mut sums = Vec::new();
        let mut counts = None;
        for _ in 0..cfg.repeat.max(1) {
            let before = backend.gpu_counts();
            let t = Instant::now();
            sums = execute(backend, &plan, &crate::interrupt::Cancel::following_signals())?;
            times.push(t.elapsed());
            counts = backend.gpu_counts().zip(before).map(|(a, b)| a.since(&b));
        }
        times.sort();
        let best = times[0];
        let median = times[times.len() / 2];
        let rate = lane_steps / best.as_secs_f64();
        report(&format!(
            "{}: best {:.3} s, median {:.3} s of {} → {:.2} G lane-steps/s (input upload and result readback included)",
            backend.describe(),
            best.as_secs_f64(),
            median.as_secs_f64(),
            times.len(),
            rate / 1e9
        ))?;
        if let Some(c) = &counts {
            report(&format!("  counters of one repetition: {}", c.describe()))?;
        }
        match &reference {
            None => reference = Some((backend.describe(), sums)),
            Some((name, base)) => {
                let worst = worst_difference(base, &sums);
                report(&format!("  agreement with {name}: worst relative difference of the per-interval sums {worst:.2e}"))?;
            }
        }
        results.push(BenchResult { backend: backend.describe(), best, median, lane_steps_per_s: rate });
    }
    if let [a, b, ..] = &results[..] {
        report(&format!("  ratio {} / {}: {:.1}×", b.backend, a.backend, b.lane_steps_per_s / a.lane_steps_per_s))?;
    }
    Ok(results)
}

/// Worst relative difference of RMS acceleration and mean rectified slope per slot.
fn worst_difference(a: &[Vec<Vec<Sums>>], b: &[Vec<Vec<Sums>>]) -> f64 {
    let rel = |x: f64, y: f64| if (x - y).abs() <= 1e-12 { 0.0 } else { (x - y).abs() / x.abs().max(y.abs()) };
    let mut worst = 0.0f64;
    for (sa, sb) in a.iter().zip(b) {
        for (va, vb) in sa.iter().zip(sb) {
            for (x, y) in va.iter().zip(vb) {
                if x.n > 0 {
                    worst = worst.max(rel(x.accel_rms(), y.accel_rms())).max(rel(x.mean_r(), y.mean_r()));
                }
            }
        }
    }
    worst
}
