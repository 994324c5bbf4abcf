//! GPU backend tests: the WGSL layouts against the Rust side (naga, no
//! adapter needed), and GPU-vs-CPU parity on the test corpus, on long and
//! many runs, and through the whole `trri run` command.
//!
//! A custom harness (libtest-mimic) so that, on a machine with no wgpu
//! adapter at all, every test that needs one is reported *ignored* by name
//! instead of passing. `TRRI_ADAPTER` picks the adapter (CI: llvmpipe).
//! Parity contract (SPEC §7): every metric within 1e-5 relative, 1e-7
//! absolute near zero.
// Tests report what they measured and skipped on stdout/stderr.
#![allow(clippy::print_stdout, clippy::print_stderr)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Arc, OnceLock};

use libtest_mimic::{Arguments, Failed, Trial};
use trri::engine::gpu::{GpuContext, ACCUMULATE_WGSL, REDUCE_BLOCKS_WGSL, SETTLE_WGSL, SPECTRAL_RESPONSE_WGSL};
use trri::engine::Backend;
use trri::indices::intervals::fixed;
use trri::indices::RunInput;
use trri::indices::{analyze_runs, FleetMethod, RunResult, Settings};
use trri::interrupt::Cancel;
use trri::kernel::isa::isa;
use trri::kernel::layout::{self, LaneCoeffs, LaneState, SettleLane};
use trri::model::FleetEntry;
use trri::model::Vehicle;
use trri::profile::RunProfile;

const REL_TOL: f64 = 1e-5;
const ABS_TOL: f64 = 1e-7;

/// A lightly damped vehicle (sprung-mass damping ratio c/(2·sqrt(k2)) below
/// 0.05; of the presets, only `todd_truck` at 0.019) amplifies f32 rounding:
/// two CPU builds of the same twin (FMA or not) already differ by 1.2e-5 on
/// its RMS acceleration at 100 km/h, and both are 4e-5 from the f64
/// reference. No f32 backend can be closer to another than that, so its rows
/// are held to the f32-vs-reference contract (1e-4) instead.
const LIGHTLY_DAMPED_TOL: f64 = 1e-4;

fn tolerance(v: &Vehicle) -> f64 {
    if v.c / (2.0 * v.k2.sqrt()) < 0.05 {
        LIGHTLY_DAMPED_TOL
    } else {
        REL_TOL
    }
}

fn main() {
    let args = Arguments::from_args();
    let has_adapter = !trri::engine::gpu::adapters().is_empty();
    let gpu = |name: &'static str, f: fn() -> Result<(), Failed>| Trial::test(name, f).with_ignored_flag(!has_adapter);
    let mut trials = vec![
        Trial::test("gpu_layout_structs_match_the_rust_side", layout_structs),
        Trial::test("gpu_layout_bindings_match_the_host", layout_bindings),
        gpu("gpu_parity_corpus_fleet_8_vehicles_3_speeds", parity_corpus),
        gpu("gpu_parity_corpus_gpu_blocks_of_256_steps", parity_corpus_long_blocks),
        gpu("gpu_parity_one_200_km_run", parity_long_run),
        gpu("gpu_parity_lanes_past_llvmpipes_65535_loop_iterations", parity_past_loop_limit),
        gpu("gpu_parity_many_small_waves", parity_small_waves),
        gpu("gpu_parity_10000_short_runs", parity_many_runs),
        gpu("gpu_settle_grid_past_65535_workgroups", settle_grid),
        gpu("gpu_parity_whole_trri_run_output", parity_cli),
        gpu("gpu_bench_command_runs_both_backends_and_they_agree", bench_both),
        gpu("gpu_parity_spectral_method_corpus_fleet_8_vehicles_3_speeds", parity_spectral_corpus),
        gpu("gpu_spectral_response_stage_matches_its_twin_across_dispatches", spectral_stage),
        gpu("gpu_reduce_blocks_stage_matches_its_twin_bit_for_bit", reduce_stage),
        gpu("gpu_bench_parity_command_compares_both_result_files_and_holds", bench_parity),
        gpu("gpu_parity_continuous_iri_and_truck_hot_spots", parity_continuous),
        gpu("gpu_job_buffers_do_not_grow_with_its_groups_and_readback_is_one_record_per_lane_and_slot", buffers_per_job),
    ];
    if !has_adapter {
        eprintln!(
            "no wgpu adapter on this machine: the GPU parity tests are reported as ignored (install mesa-vulkan-drivers for llvmpipe)"
        );
    }
    trials.sort_by(|a, b| a.name().cmp(b.name()));
    libtest_mimic::run(&args, trials).exit();
}

fn ensure(ok: bool, msg: impl FnOnce() -> String) -> Result<(), Failed> {
    if ok {
        Ok(())
    } else {
        Err(msg().into())
    }
}

// ---------------------------------------------------------------- layouts

fn parse(src: &str) -> naga::Module {
    naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{}", e.emit_to_string(src)))
}

/// Size and (name, offset) of every member of WGSL struct `name`.
fn wgsl_struct(m: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(m.to_ctx()).unwrap();
    let (h, ty) = m.types.iter().find(|(_, t)| t.name.as_deref() == Some(name)).unwrap_or_else(|| panic!("no struct {name}"));
    let naga::TypeInner::Struct { members, .. } = &ty.inner else { panic!("{name} is not a struct") };
    (layouter[h].size, members.iter().map(|mb| (mb.name.clone().unwrap_or_default(), mb.offset)).collect())
}

macro_rules! rust_layout {
    ($t:ty, $($f:ident),+) => {
        (std::mem::size_of::<$t>() as u32, vec![$((stringify!($f).to_string(), std::mem::offset_of!($t, $f) as u32)),+])
    };
}

fn layout_structs() -> Result<(), Failed> {
    let settle = parse(SETTLE_WGSL);
    let acc = parse(ACCUMULATE_WGSL);
    let spectral = parse(SPECTRAL_RESPONSE_WGSL);
    let reduce = parse(REDUCE_BLOCKS_WGSL);
    // (shader module, struct name, (size, [(field, offset)])) of the Rust side.
    type Check<'a> = (&'a naga::Module, &'a str, (u32, Vec<(String, u32)>));
    let checks: Vec<Check<'_>> = vec![
        (&settle, "LaneCoeffs", rust_layout!(LaneCoeffs, st_minus_i, pr, v, v_mu, inv_static_load, _pad)),
        (&settle, "DispatchParams", rust_layout!(layout::DispatchParams, lane_count, block_len, _pad0, _pad1)),
        (&acc, "DispatchParams", rust_layout!(layout::DispatchParams, lane_count, block_len, _pad0, _pad1)),
        (&settle, "SettleLane", rust_layout!(SettleLane, input_start, steps, coeff, _pad)),
        (&settle, "LaneState", rust_layout!(LaneState, z)),
        (&acc, "LaneCoeffs", rust_layout!(LaneCoeffs, st_minus_i, pr, v, v_mu, inv_static_load, _pad)),
        (
            &acc,
            "AccumulateLane",
            rust_layout!(layout::AccumulateLane, z0, input_start, steps, coeff, first_segment, segment_count, first_block, _pad0, _pad1),
        ),
        (&acc, "LaneSegment", rust_layout!(layout::LaneSegment, len, keep)),
        (&acc, "BlockSums", rust_layout!(layout::BlockSums, r, r2, a2, f, f2, q4, a_max, lift, q_max)),
        (&spectral, "SpectralParams", rust_layout!(layout::SpectralParams, rows, nodes, cols, _pad)),
        (&reduce, "ReduceSpan", rust_layout!(layout::ReduceSpan, first_block, blocks)),
        (&reduce, "BlockSums", rust_layout!(layout::BlockSums, r, r2, a2, f, f2, q4, a_max, lift, q_max)),
        (&reduce, "DispatchParams", rust_layout!(layout::DispatchParams, lane_count, block_len, _pad0, _pad1)),
    ];
    for (m, name, rust) in checks {
        let wgsl = wgsl_struct(m, name);
        ensure(wgsl == rust, || format!("{name}: WGSL (size, fields) {wgsl:?} != Rust {rust:?}"))?;
        eprintln!("{name}: {} bytes, {} fields at the same offsets", rust.0, rust.1.len());
    }
    // Constants mirrored by hand.
    for (m, file) in [(&settle, "settle"), (&acc, "accumulate"), (&spectral, "spectral_response"), (&reduce, "reduce_blocks")] {
        {
            let (name, want) = ("WORKGROUP_SIZE", layout::WORKGROUP_SIZE);
            let c = m.constants.iter().find(|(_, c)| c.name.as_deref() == Some(name)).map(|(_, c)| c.init);
            let Some(init) = c else { return Err(format!("{file}: no const {name}").into()) };
            let got = match m.global_expressions[init] {
                naga::Expression::Literal(naga::Literal::U32(v)) => v,
                ref e => return Err(format!("{file}: const {name} is {e:?}").into()),
            };
            ensure(got == want, || format!("{file}: WGSL {name} = {got}, Rust {want}"))?;
        }
        let ep = &m.entry_points[0];
        ensure(ep.workgroup_size == [layout::WORKGROUP_SIZE, 1, 1], || format!("{file}: @workgroup_size {:?}", ep.workgroup_size))?;
    }
    Ok(())
}

/// (binding, address space, element type name) of every global of a shader.
fn bindings(m: &naga::Module) -> Vec<(u32, String, String)> {
    let mut out: Vec<(u32, String, String)> = m
        .global_variables
        .iter()
        .filter_map(|(_, g)| {
            let b = g.binding.as_ref()?;
            assert_eq!(b.group, 0);
            let space = match g.space {
                naga::AddressSpace::Uniform => "uniform".to_string(),
                naga::AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE) => "storage_rw".into(),
                naga::AddressSpace::Storage { .. } => "storage_r".into(),
                other => format!("{other:?}"),
            };
            let ty = &m.types[g.ty];
            let elem = match &ty.inner {
                naga::TypeInner::Array { base, .. } => m.types[*base].name.clone().unwrap_or_else(|| format!("{:?}", m.types[*base].inner)),
                _ => ty.name.clone().unwrap_or_default(),
            };
            Some((b.binding, space, elem))
        })
        .collect();
    out.sort();
    out
}

fn layout_bindings() -> Result<(), Failed> {
    // What the host binds (engine::gpu: params, then inputs, then the output).
    let scalar_f32 = format!("{:?}", naga::TypeInner::Scalar(naga::Scalar::F32));
    let want_settle = vec![
        (0, "uniform".to_string(), "DispatchParams".to_string()),
        (1, "storage_r".into(), scalar_f32.clone()),
        (2, "storage_r".into(), "LaneCoeffs".into()),
        (3, "storage_r".into(), "SettleLane".into()),
        (4, "storage_rw".into(), "LaneState".into()),
    ];
    let want_acc = vec![
        (0, "uniform".to_string(), "DispatchParams".to_string()),
        (1, "storage_r".into(), scalar_f32.clone()),
        (2, "storage_r".into(), "LaneCoeffs".into()),
        (3, "storage_r".into(), "AccumulateLane".into()),
        (4, "storage_r".into(), "LaneSegment".into()),
        (5, "storage_rw".into(), "BlockSums".into()),
    ];
    let want_spectral = vec![
        (0, "uniform".to_string(), "SpectralParams".to_string()),
        (1, "storage_r".into(), scalar_f32.clone()),
        (2, "storage_r".into(), scalar_f32.clone()),
        (3, "storage_rw".into(), scalar_f32.clone()),
    ];
    let want_reduce = vec![
        (0, "uniform".to_string(), "DispatchParams".to_string()),
        (1, "storage_r".into(), "ReduceSpan".into()),
        (2, "storage_rw".into(), "BlockSums".into()),
        (3, "storage_rw".into(), "BlockSums".into()),
    ];
    for (src, want, name) in [
        (REDUCE_BLOCKS_WGSL, want_reduce, "reduce_blocks"),
        (SETTLE_WGSL, want_settle, "settle"),
        (ACCUMULATE_WGSL, want_acc, "accumulate"),
        (SPECTRAL_RESPONSE_WGSL, want_spectral, "spectral_response"),
    ] {
        let got = bindings(&parse(src));
        ensure(got == want, || format!("{name}: bindings {got:?}, host binds {want:?}"))?;
    }
    Ok(())
}

// ---------------------------------------------------------------- parity

fn open_gpu() -> GpuContext {
    let wanted = std::env::var("TRRI_ADAPTER").ok();
    GpuContext::open(wanted.as_deref()).expect("open the GPU adapter")
}

fn announce(ctx: GpuContext) -> Arc<GpuContext> {
    eprintln!("GPU adapter: {}, {}-step blocks", ctx.describe(), ctx.block_len());
    Arc::new(ctx)
}

/// The adapter with its own block length (a CPU adapter: the CPU backend's).
fn gpu_backend() -> Backend {
    static CTX: OnceLock<Arc<GpuContext>> = OnceLock::new();
    Backend::Gpu(CTX.get_or_init(|| announce(open_gpu())).clone())
}

/// The adapter with a hardware GPU's block length, whatever it is.
fn gpu_backend_long_blocks() -> Backend {
    static CTX: OnceLock<Arc<GpuContext>> = OnceLock::new();
    Backend::Gpu(CTX.get_or_init(|| announce(open_gpu().with_block_len(layout::GPU_BLOCK))).clone())
}

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// 8 vehicles (the six presets and two explicit ones) × 3 speeds.
fn fleet_8x3() -> Vec<FleetEntry> {
    let mut vehicles: Vec<Vehicle> = ["golden_car", "hsri_car", "bpr_car", "quarter_truck", "trri_truck", "todd_truck"]
        .iter()
        .map(|p| Vehicle::preset(p).unwrap())
        .collect();
    vehicles.push(Vehicle::new("soft_truck", 180.0, 90.0, 3.5, 0.12, 9000.0).unwrap());
    vehicles.push(Vehicle::new("stiff_van", 900.0, 160.0, 8.0, 0.2, 1800.0).unwrap());
    vehicles.iter().flat_map(|v| [40.0, 70.0, 100.0].map(|s| FleetEntry { vehicle: v.clone(), speed_kmh: s })).collect()
}

/// Worst relative difference of two optional values (abs floor near zero); None on a null mismatch.
fn diff(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (None, None) => Some(0.0),
        (Some(x), Some(y)) => {
            if (x - y).abs() <= ABS_TOL {
                Some(0.0)
            } else {
                Some((x - y).abs() / x.abs().max(y.abs()))
            }
        }
        _ => None,
    }
}

/// Compares two runs' results field by field; returns the worst difference and where.
/// The worst difference (and where) among rows held to 1e-5, and among the lightly damped ones.
#[derive(Default)]
struct Worst {
    strict: (f64, String),
    lightly_damped: (f64, String),
}

fn compare_results(what: &str, cpu: &[RunResult], gpu: &[RunResult], fleet: &[FleetEntry]) -> Result<Worst, Failed> {
    let mut worst = Worst::default();
    let mut note = |d: Option<f64>, tol: f64, at: &dyn Fn() -> String| -> Result<(), Failed> {
        let d = d.ok_or_else(|| format!("{what}: {}: null on one backend only", at()))?;
        let w = if tol > REL_TOL { &mut worst.lightly_damped } else { &mut worst.strict };
        if d > w.0 {
            *w = (d, at());
        }
        ensure(d <= tol, || format!("{what}: {}: relative difference {d:.2e} > {tol:.0e}", at()))
    };
    ensure(cpu.len() == gpu.len(), || format!("{what}: {} vs {} runs", cpu.len(), gpu.len()))?;
    for (r, (c, g)) in cpu.iter().zip(gpu).enumerate() {
        ensure(c.intervals.len() == g.intervals.len() && c.responses.len() == g.responses.len(), || {
            format!("{what}: run {r}: row counts")
        })?;
        for (i, (a, b)) in c.intervals.iter().zip(&g.intervals).enumerate() {
            ensure(a.status == b.status && a.flags == b.flags, || {
                format!("{what}: run {r} interval {i}: status {} vs {}", a.status, b.status)
            })?;
            for (name, x, y) in [
                ("iri_left", a.iri_left, b.iri_left),
                ("iri_right", a.iri_right, b.iri_right),
                ("mri", a.mri, b.mri),
                ("hri", a.hri, b.hri),
                ("trri", a.trri, b.trri),
                ("trri_td", a.trri_td, b.trri_td),
                ("iso_gd_n0", a.iso_gd_n0, b.iso_gd_n0),
            ] {
                note(diff(x, y), REL_TOL, &|| format!("run {r} interval {i} {name}"))?;
            }
        }
        for (k, (a, b)) in c.responses.iter().zip(&g.responses).enumerate() {
            ensure((a.interval, a.fleet, a.path, a.status, a.flags) == (b.interval, b.fleet, b.path, b.status, b.flags), || {
                format!("{what}: run {r} response {k}: order, status or flags")
            })?;
            for (name, x, y) in [
                ("ars", a.ars_m_per_km, b.ars_m_per_km),
                ("arv", a.arv_m_s, b.arv_m_s),
                ("stroke_rate_rms", a.stroke_rate_rms_m_s, b.stroke_rate_rms_m_s),
                ("accel_rms", a.accel_rms, b.accel_rms),
                ("accel_wk_rms", a.accel_wk_rms, b.accel_wk_rms),
                ("accel_peak", a.accel_peak, b.accel_peak),
                ("dlc", a.dlc, b.dlc),
                ("dyn_load_rms_kn", a.dyn_load_rms_kn, b.dyn_load_rms_kn),
                ("road_stress_factor", a.road_stress_factor, b.road_stress_factor),
            ] {
                let e = &fleet[a.fleet];
                note(diff(x, y), tolerance(&e.vehicle), &|| {
                    format!("run {r} response {k} ({} at {} km/h, {}) {name}", e.vehicle.name, e.speed_kmh, a.path.as_str())
                })?;
            }
        }
    }
    Ok(worst)
}

fn run_both(what: &str, profiles: &[(RunProfile, f64)], fleet: &[FleetEntry]) -> Result<(), Failed> {
    run_pair(what, profiles, fleet, &gpu_backend(), &Settings::default())
}

fn run_pair(
    what: &str,
    profiles: &[(RunProfile, f64)],
    fleet: &[FleetEntry],
    gpu_backend: &Backend,
    settings: &Settings,
) -> Result<(), Failed> {
    let intervals: Vec<_> = profiles.iter().map(|(p, len)| fixed(p.start_station_m, p.end_station_m(), *len, 1 << 20).unwrap()).collect();
    let inputs: Vec<RunInput> =
        profiles.iter().zip(&intervals).map(|((p, _), iv)| RunInput { profile: p.clone(), intervals: iv.clone() }).collect();
    let t = std::time::Instant::now();
    let cpu = analyze_runs(&Backend::cpu(), inputs.clone(), fleet, settings, &Cancel::new()).map_err(|e| e.to_string())?;
    let t_cpu = t.elapsed();
    let t = std::time::Instant::now();
    let gpu = analyze_runs(gpu_backend, inputs, fleet, settings, &Cancel::new()).map_err(|e| e.to_string())?;
    let t_gpu = t.elapsed();
    let rows: usize = cpu.iter().map(|r| r.intervals.len() + r.responses.len()).sum();
    let computed = cpu.iter().flat_map(|r| &r.responses).filter(|r| r.accel_rms.is_some()).count();
    ensure(computed > 0, || format!("{what}: no response was computed"))?;
    let w = compare_results(what, &cpu, &gpu, fleet)?;
    eprintln!(
        "{what}: {rows} rows, worst GPU-CPU relative difference {:.2e} ({}){}; cpu {:.2} s ({:?}), gpu {:.2} s",
        w.strict.0,
        w.strict.1,
        if w.lightly_damped.1.is_empty() {
            String::new()
        } else {
            format!(", lightly damped vehicles {:.2e} ({})", w.lightly_damped.0, w.lightly_damped.1)
        },
        t_cpu.as_secs_f64(),
        isa(),
        t_gpu.as_secs_f64()
    );
    Ok(())
}

fn profile(dx: f64, left: Vec<f64>, right: Vec<f64>) -> RunProfile {
    RunProfile { dx, start_station_m: 0.0, left: Some(left), right: Some(right) }
}

fn parity_corpus() -> Result<(), Failed> {
    run_both("corpus (5 sinusoids, classes A-E, 3 real profiles)", &corpus()?, &fleet_8x3())
}

/// The same corpus with the GPU summing 256-step blocks (a hardware GPU's),
/// the CPU 64-step ones: only the f32 rounding of the block sums differs.
fn parity_spectral_corpus() -> Result<(), Failed> {
    // Ride comfort (ISO 2631-1 Wk) too: one more column of the same product.
    let indices = trri::indices::selection::IndexSet::parse("all,comfort").map_err(Failed::from)?;
    let spectral = Settings { method: FleetMethod::Spectral, indices, ..Settings::default() };
    run_pair("spectral method with ride comfort, corpus", &corpus()?, &fleet_8x3(), &gpu_backend(), &spectral)
}

/// The stage alone on random matrices, in dispatches of a few rows (a small binding limit), against the CPU twin.
fn spectral_stage() -> Result<(), Failed> {
    use trri::kernel::spectral_response::spectral_response;
    let (rows, nodes, cols) = (1000usize, 67usize, 4 * 40usize);
    let mut x = 12345u64;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 40) as f32 / (1u64 << 24) as f32
    };
    let power: Vec<f32> = (0..rows * nodes).map(|_| 1e-5 * next()).collect();
    let weights: Vec<f32> = (0..nodes * cols).map(|_| 1e3 * next()).collect();
    let params = layout::SpectralParams { rows: rows as u32, nodes: nodes as u32, cols: cols as u32, _pad: 0 };
    let cpu = spectral_response(&params, &power, &weights);
    // 64 KiB per binding: 136 rows of outputs per dispatch, so 8 dispatches.
    let ctx = open_gpu().with_binding_limit(64 << 10);
    let gpu = ctx.spectral_response(&params, &power, &weights).map_err(|e| e.to_string())?;
    ensure(gpu.len() == cpu.len(), || format!("{} vs {} values", gpu.len(), cpu.len()))?;
    let worst = cpu.iter().zip(&gpu).map(|(a, b)| ((a - b).abs() / a.abs().max(b.abs()).max(1e-30)) as f64).fold(0.0, f64::max);
    eprintln!("spectral_response: {rows}×{nodes} · {nodes}×{cols}, worst GPU-CPU relative difference {worst:.2e}");
    ensure(worst <= REL_TOL, || format!("worst relative difference {worst:.2e} > {REL_TOL:.0e}"))
}

/// The stage alone on random blocks (spans of 0 to 4096 blocks, signed and
/// positive sums, maxima), against the CPU twin: the same bits.
fn reduce_stage() -> Result<(), Failed> {
    use trri::kernel::layout::{BlockSums, ReduceSpan};
    use trri::kernel::reduce_blocks::reduce_blocks;
    let mut x = 987654321u64;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 40) as f32 / (1u64 << 24) as f32
    };
    let lens: Vec<u32> =
        [0u32, 1, 2, 3, 5, 7, 8, 9, 26, 31, 33, 64, 100, 255, 256, 257, 1000, 4096].into_iter().cycle().take(300).collect();
    let mut spans = Vec::new();
    let mut first = 0u32;
    for &n in &lens {
        spans.push(ReduceSpan { first_block: first, blocks: n });
        first += n;
    }
    let blocks: Vec<BlockSums> = (0..first)
        .map(|_| BlockSums {
            r: next(),
            r2: next() * 1e-3,
            a2: next() * 1e2,
            f: next() - 0.5,
            f2: next() * 10.0,
            q4: 1.0 + next(),
            a_max: next() * 3.0,
            lift: (next() - 0.9).max(0.0),
            q_max: 1.0 + next(),
        })
        .collect();
    let mut cpu_blocks = blocks.clone();
    let mut cpu = vec![BlockSums::default(); spans.len()];
    reduce_blocks(&spans, &mut cpu_blocks, &mut cpu);
    let gpu = open_gpu().reduce_blocks(&spans, &blocks).map_err(|e| e.to_string())?;
    ensure(gpu.len() == cpu.len(), || format!("{} vs {} records", gpu.len(), cpu.len()))?;
    for (k, (a, b)) in cpu.iter().zip(&gpu).enumerate() {
        let (a, b): (&[f32; 9], &[f32; 9]) = (bytemuck::cast_ref(a), bytemuck::cast_ref(b));
        ensure(a.map(f32::to_bits) == b.map(f32::to_bits), || format!("span {k} ({} blocks): CPU {a:?}, GPU {b:?}", spans[k].blocks))?;
    }
    eprintln!("reduce_blocks: {} spans, {} blocks: GPU and CPU twin agree bit for bit", spans.len(), first);
    Ok(())
}

/// `trri bench --parity`: both backends' `trri run` compared file by file, in the binary alone.
fn bench_parity() -> Result<(), Failed> {
    let o = Command::new(env!("CARGO_BIN_EXE_trri"))
        .args(["bench", "--parity", repo("datasets/demo-network.parquet").to_str().unwrap()])
        .args(["--fleet", repo("datasets/fleets/sixteen-entries.toml").to_str().unwrap()])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    eprintln!("{out}");
    ensure(o.status.success(), || format!("trri bench --parity failed:\n{out}{}", String::from_utf8_lossy(&o.stderr)))?;
    for file in ["intervals.parquet: 124 rows", "responses.parquet: 5952 rows", "parity holds"] {
        ensure(out.contains(file), || format!("no '{file}' in:\n{out}"))?;
    }
    Ok(())
}

/// `--continuous 25ft --hotspots` on both backends: the cells are output slots
/// like intervals, so `continuous.parquet` and `localized.parquet` agree
/// within the parity contract, row for row.
fn parity_continuous() -> Result<(), Failed> {
    let work = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("trri-gpu-continuous-{}", std::process::id()));
    let files = trri::dev::parity::check_with(
        Path::new(env!("CARGO_BIN_EXE_trri")),
        &repo("datasets/demo-network.parquet"),
        None,
        &["--continuous", "25ft", "--hotspots"],
        &work,
    )
    .map_err(|e| e.to_string())?;
    let _ = std::fs::remove_dir_all(&work);
    ensure(files.len() == 4, || format!("{} files compared (intervals, responses, continuous, localized)", files.len()))?;
    for f in &files {
        eprintln!("{}: {} rows, worst relative difference {:.2e} ({})", f.file, f.rows, f.worst.0, f.worst.1);
        ensure(f.failures.is_empty() && f.rows > 0, || format!("{}: {:?}", f.file, f.failures))?;
    }
    Ok(())
}

/// One job's GPU counters from its trri.config (`_config.json`).
fn gpu_counters_of(outdir: &Path) -> Result<serde_json::Value, Failed> {
    let text = std::fs::read_to_string(outdir.join("_config.json")).map_err(|e| e.to_string())?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    Ok(v["gpu_counters"].clone())
}

/// The same runs in one group and in many (a small --memory-gb): the
/// buffers and bind groups a job makes do not grow with its groups, and it
/// reads back one 36-byte record per (lane, slot), not per block.
fn buffers_per_job() -> Result<(), Failed> {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("trri-gpu-buffers-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = |memory_gb: &str| -> Result<(serde_json::Value, String), Failed> {
        let out = dir.join(format!("m{memory_gb}"));
        let _ = std::fs::remove_dir_all(&out);
        let o = Command::new(env!("CARGO_BIN_EXE_trri"))
            .args(["run", repo("datasets/demo-network.parquet").to_str().unwrap(), "--backend", "gpu", "--memory-gb", memory_gb])
            .args(["-o", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        ensure(o.status.success(), || format!("trri run --memory-gb {memory_gb}: {err}"))?;
        Ok((gpu_counters_of(&out)?, err))
    };
    let (one, _) = run("4")?;
    let (many, err) = run("0.02")?;
    // Groups are pipelined on a GPU (the next prepared while the device computes
    // the last): the results are the same, bit for bit, in the same order.
    for file in ["intervals.parquet", "responses.parquet"] {
        let (a, b) = (read_parquet(&dir.join("m4").join(file))?, read_parquet(&dir.join("m0.02").join(file))?);
        let a = arrow_select::concat::concat_batches(&a[0].schema(), &a).unwrap();
        let b = arrow_select::concat::concat_batches(&b[0].schema(), &b).unwrap();
        ensure(a == b, || format!("{file}: one group and many groups differ"))?;
    }
    let n = |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap_or(u64::MAX);
    eprintln!(
        "one group: {one}
many groups: {many}"
    );
    // A small budget cuts the 8 runs into groups of one run: each group is a plan with its own dispatches.
    ensure(n(&many, "dispatches") > n(&one, "dispatches"), || {
        format!(
            "--memory-gb 0.02 should make more groups:
{err}"
        )
    })?;
    ensure(n(&many, "lane_steps") == n(&one, "lane_steps"), || "the same lane-steps either way".into())?;
    // Two plans may be on the device at once, each with its own set of buffers: at most two sets, however many groups.
    let sets = trri::engine::gpu::PLANS_IN_FLIGHT as u64;
    for k in ["buffers_created", "bind_groups_created"] {
        ensure(n(&many, k) <= sets * n(&one, k), || format!("{k}: {} with many groups, {} with one", n(&many, k), n(&one, k)))?;
        ensure(n(&one, k) <= 40, || format!("{k}: {} for one job (a fixed set of pooled buffers is ~20)", n(&one, k)))?;
    }
    eprintln!("many groups: at most {} plans on the device at once", n(&many, "max_plans_in_flight"));
    // Blocks read back would be 32 B per 64 steps (0.5 B per lane-step); one
    // record per (lane, slot) is below 0.05 even with TRRI's 6-in series,
    // whose 0.1-mi intervals are 1056 steps long.
    let per_step = n(&one, "bytes_read_back") as f64 / n(&one, "lane_steps") as f64;
    ensure(per_step <= 0.05, || format!("{per_step:.4} B read back per lane-step (blocks would be 0.5)"))?;
    let _ = std::fs::remove_dir_all(&dir);
    // The fleet workload at 0.1-mi intervals and 25 mm (issue 20's measure): at most 0.01 B.
    let o = Command::new(env!("CARGO_BIN_EXE_trri"))
        .args([
            "bench",
            "--backend",
            "gpu",
            "--lane-km",
            "10",
            "--dx",
            "0.025",
            "--vehicles",
            "8",
            "--speeds",
            "40,70,100",
            "--repeat",
            "1",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    ensure(o.status.success(), || format!("trri bench: {}", String::from_utf8_lossy(&o.stderr)))?;
    let read_back: f64 = text
        .split(" B read back")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| format!("no 'B read back' figure in:\n{text}"))?;
    eprintln!("fleet workload (8 vehicles × 3 speeds, 10 lane-km at 25 mm): {read_back} B read back per lane-step");
    ensure(read_back <= 0.01, || format!("{read_back} B read back per lane-step at 0.1-mi intervals and 25 mm (> 0.01):\n{text}"))
}

fn parity_corpus_long_blocks() -> Result<(), Failed> {
    run_pair(
        "corpus, GPU blocks of 256 steps vs CPU blocks of 64",
        &corpus()?,
        &fleet_8x3(),
        &gpu_backend_long_blocks(),
        &Settings::default(),
    )
}

fn corpus() -> Result<Vec<(RunProfile, f64)>, Failed> {
    let mut runs = Vec::new();
    // Sinusoids, 2 to 50 m wavelength.
    for (k, lambda) in [2.0, 5.0, 10.0, 20.0, 50.0].into_iter().enumerate() {
        let dx = 0.1;
        let y: Vec<f64> = (0..6000).map(|i| 0.005 * (2.0 * std::f64::consts::PI * i as f64 * dx / lambda + k as f64).sin()).collect();
        let r: Vec<f64> = y.iter().map(|v| 0.8 * v).collect();
        runs.push((profile(dx, y, r), 100.0));
    }
    // Synthetic ISO 8608 classes A–E.
    let mut rng = trri::synth::Rng::new(17);
    for gd in [16e-6, 64e-6, 256e-6, 1024e-6, 4096e-6] {
        let (l, r) = trri::synth::two_paths(8000, 0.05, gd, &mut rng);
        runs.push((profile(0.05, l.iter().map(|&v| v as f64).collect(), r.iter().map(|&v| v as f64).collect()), 100.0));
    }
    // Real profiles (datasets/real, see PROVENANCE.md there).
    let units = trri::io::UnitFlags { elev: Some(trri::profile::LengthUnit::M), station: Some(trri::profile::LengthUnit::M) };
    for f in ["profile_1.txt", "profile_2.txt"] {
        let run = trri::io::profiles::text::read_text(&repo(&format!("datasets/real/{f}")), units).map_err(|e| e.to_string())?;
        runs.push((run.to_profile(None)?, 20.0));
    }
    let erd =
        trri::io::profiles::erd::read_erd(&repo("datasets/real/basic.erd"), trri::io::UnitFlags::default()).map_err(|e| e.to_string())?;
    runs.push((erd.to_profile(None)?, 160.9344));
    Ok(runs)
}

fn parity_long_run() -> Result<(), Failed> {
    let dx = 0.25;
    let n = (200_000.0 / dx) as usize + 1;
    let mut rng = trri::synth::Rng::new(5);
    let (l, r) = trri::synth::two_paths(n, dx, 256e-6, &mut rng);
    let p = profile(dx, l.iter().map(|&v| v as f64).collect(), r.iter().map(|&v| v as f64).collect());
    run_both("one 200 km run (0.25 m, class C)", &[(p, 160.9344)], &trri::fleet::default_fleet())
}

/// Regression: llvmpipe ends a shader loop after 65 535 iterations, so a lane
/// of more steps lost its last ones (zero sums, silently). A fleet of 128
/// entries on one 8 km run at 25 mm made lanes of 160 000 steps; the GPU
/// backend now cuts lanes at `LLVMPIPE_MAX_LANE_STEPS` on a CPU adapter.
fn parity_past_loop_limit() -> Result<(), Failed> {
    let dx = 0.025;
    let n = (8000.0 / dx) as usize + 1;
    let mut rng = trri::synth::Rng::new(12);
    let (l, r) = trri::synth::two_paths(n, dx, 256e-6, &mut rng);
    let p = profile(dx, l.iter().map(|&v| v as f64).collect(), r.iter().map(|&v| v as f64).collect());
    let vehicles: Vec<Vehicle> =
        fleet_8x3().into_iter().filter(|e| e.speed_kmh == 40.0 && tolerance(&e.vehicle) == REL_TOL).map(|e| e.vehicle).collect();
    let fleet: Vec<FleetEntry> =
        vehicles.iter().flat_map(|v| (0..16).map(move |k| FleetEntry { vehicle: v.clone(), speed_kmh: 40.0 + 4.0 * k as f64 })).collect();
    ensure(fleet.len() * (n - 1) / 2 > 65_535 * 8, || "the lanes would not pass the loop limit".into())?;
    run_both(
        &format!("one 8 km run at 25 mm, {} fleet entries (lanes past 65 535 steps before the cut)", fleet.len()),
        &[(p, 160.9344)],
        &fleet,
    )
}

/// Buffers of at most 256 KiB per binding: pass 1 and pass 2 both run in
/// many waves, each with its own rebased slice of input.
fn parity_small_waves() -> Result<(), Failed> {
    let dx = 0.1;
    let mut rng = trri::synth::Rng::new(21);
    let runs: Vec<(RunProfile, f64)> = (0..6)
        .map(|k| {
            let (l, r) = trri::synth::two_paths(60_000 + 7919 * k, dx, 512e-6, &mut rng);
            (profile(dx, l.iter().map(|&v| v as f64).collect(), r.iter().map(|&v| v as f64).collect()), 160.9344)
        })
        .collect();
    let small = Backend::Gpu(announce(open_gpu().with_binding_limit(256 << 10)));
    let fleet: Vec<FleetEntry> = fleet_8x3().into_iter().filter(|e| tolerance(&e.vehicle) == REL_TOL).collect();
    run_pair("6 runs of 6-9 km in waves of at most 64 k slopes (256 KiB bindings)", &runs, &fleet, &small, &Settings::default())
}

fn parity_many_runs() -> Result<(), Failed> {
    let mut rng = trri::synth::Rng::new(9);
    let runs: Vec<(RunProfile, f64)> = (0..10_000)
        .map(|k| {
            let dx = 0.25;
            let n = 80 + k % 97;
            let (l, r) = trri::synth::two_paths(n, dx, 1024e-6, &mut rng);
            (profile(dx, l.iter().map(|&v| v as f64).collect(), r.iter().map(|&v| v as f64).collect()), 10.0)
        })
        .collect();
    run_both("10000 short runs (20-44 m)", &runs, &trri::fleet::default_fleet())
}

/// More lanes than one dimension of workgroups holds: the 2-D grid must
/// reach every lane, each with its own end state.
fn settle_grid() -> Result<(), Failed> {
    let Backend::Gpu(ctx) = gpu_backend() else { unreachable!() };
    let lanes_n = 65_535 * layout::WORKGROUP_SIZE as usize + 3 * layout::WORKGROUP_SIZE as usize + 5;
    let car = Vehicle::golden_car();
    let coeffs = [LaneCoeffs::new(&trri::model::Discrete::new(&car, 22.0, 0.25), &car)];
    let input: Vec<f32> = (0..lanes_n + 2).map(|i| ((i * 7919) % 1000) as f32 * 1e-5).collect();
    let lanes: Vec<SettleLane> = (0..lanes_n as u32).map(|i| SettleLane { input_start: i, steps: 3, coeff: 0, _pad: 0 }).collect();
    let t = std::time::Instant::now();
    let gpu = ctx.session(&input, &coeffs).settle(&input, &lanes).map_err(|e| e.to_string())?;
    let cpu = trri::engine::cpu::settle(isa(), &input, &coeffs, &lanes);
    ensure(gpu.len() == lanes_n, || format!("{} end states for {lanes_n} lanes", gpu.len()))?;
    let mut worst = 0.0f64;
    for (i, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
        for k in 0..4 {
            let d = diff(Some(g.z[k] as f64), Some(c.z[k] as f64)).unwrap_or(f64::INFINITY);
            worst = worst.max(d);
            ensure(d <= REL_TOL, || format!("lane {i} z{k}: gpu {} vs cpu {}", g.z[k], c.z[k]))?;
        }
    }
    ensure(gpu.last().is_some_and(|s| s.z[0] != 0.0), || "the last lane was not run".into())?;
    eprintln!(
        "{lanes_n} settle lanes (grid of {} workgroups) in {:.2} s: worst relative difference {worst:.1e}",
        lanes_n.div_ceil(64),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

// ---------------------------------------------------------------- CLI

fn read_parquet(path: &Path) -> Result<Vec<arrow_array::RecordBatch>, Failed> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .map_err(|e| e.to_string())?
        .build()
        .map_err(|e| e.to_string())?;
    reader.map(|b| b.map_err(|e| e.to_string().into())).collect()
}

fn parity_cli() -> Result<(), Failed> {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("trri-gpu-parity-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut fleet = String::new();
    for e in fleet_8x3().iter().step_by(3) {
        let v = &e.vehicle;
        fleet += &format!(
            "[[vehicle]]\nname = \"{}\"\nk1 = {}\nk2 = {}\nc = {}\nmu = {}\nms_kg = {}\nspeeds_kmh = [40, 70, 100]\n\n",
            v.name, v.k1, v.k2, v.c, v.mu, v.ms_kg
        );
    }
    let fleet_path = dir.join("fleet.toml");
    std::fs::write(&fleet_path, fleet).unwrap();
    let run = |backend: &str| -> Result<PathBuf, Failed> {
        let out = dir.join(backend);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_trri"));
        cmd.args([
            "run",
            repo("datasets/demo-network.parquet").to_str().unwrap(),
            "--fleet",
            fleet_path.to_str().unwrap(),
            "--interval",
            "100",
        ]);
        cmd.args(["--backend", backend, "-o", out.to_str().unwrap()]);
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        ensure(o.status.success(), || format!("trri run --backend {backend}: {err}"))?;
        ensure(err.contains(&format!("backend: {backend}")), || format!("--backend {backend} should say what ran:\n{err}"))?;
        Ok(out)
    };
    let (cpu, gpu) = (run("cpu")?, run("gpu")?);
    let mut worst = Worst::default();
    let tol_of: std::collections::HashMap<String, f64> =
        fleet_8x3().iter().map(|e| (e.vehicle.name.clone(), tolerance(&e.vehicle))).collect();
    for file in ["intervals.parquet", "responses.parquet"] {
        let (a, b) = (read_parquet(&cpu.join(file))?, read_parquet(&gpu.join(file))?);
        let a = arrow_select::concat::concat_batches(&a[0].schema(), &a).unwrap();
        let b = arrow_select::concat::concat_batches(&b[0].schema(), &b).unwrap();
        ensure(a.schema().fields() == b.schema().fields(), || format!("{file}: schemas differ"))?;
        ensure(a.num_rows() == b.num_rows() && a.num_rows() > 0, || format!("{file}: {} vs {} rows", a.num_rows(), b.num_rows()))?;
        // Per row: the tolerance of its vehicle (intervals: always 1e-5).
        let row_tol: Vec<f64> = match a.schema().index_of("vehicle") {
            Ok(k) => {
                let names = a.column(k).as_any().downcast_ref::<arrow_array::StringArray>().expect("vehicle is a utf8 column");
                (0..a.num_rows()).map(|r| tol_of.get(names.value(r)).copied().unwrap_or(REL_TOL)).collect()
            }
            Err(_) => vec![REL_TOL; a.num_rows()],
        };
        for (k, field) in a.schema().fields().iter().enumerate() {
            let (x, y) = (a.column(k), b.column(k));
            let floats = |c: &arrow_array::ArrayRef| -> Option<Vec<Option<f64>>> {
                let c = arrow_cast_f64(c)?;
                Some(c)
            };
            match (floats(x), floats(y)) {
                (Some(x), Some(y)) => {
                    for (row, (p, q)) in x.iter().zip(&y).enumerate() {
                        let d = diff(*p, *q).ok_or_else(|| format!("{file} {} row {row}: null on one backend only", field.name()))?;
                        let tol = row_tol[row];
                        ensure(d <= tol, || format!("{file} {} row {row}: {p:?} vs {q:?} (rel {d:.2e} > {tol:.0e})", field.name()))?;
                        let w = if tol > REL_TOL { &mut worst.lightly_damped } else { &mut worst.strict };
                        if d > w.0 {
                            *w = (d, format!("{file} {} row {row}", field.name()));
                        }
                    }
                }
                _ => ensure(x.to_data() == y.to_data(), || format!("{file}: column {} differs", field.name()))?,
            }
        }
        eprintln!("{file}: {} rows × {} columns compared", a.num_rows(), a.num_columns());
    }
    eprintln!(
        "trri run --backend cpu vs gpu (8 vehicles × 3 speeds, demo network): worst relative difference {:.2e} ({}); lightly damped (todd_truck) {:.2e} ({})",
        worst.strict.0, worst.strict.1, worst.lightly_damped.0, worst.lightly_damped.1
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// A float column's values as f64 (None for other types).
fn arrow_cast_f64(c: &arrow_array::ArrayRef) -> Option<Vec<Option<f64>>> {
    use arrow_array::Array;
    if let Some(a) = c.as_any().downcast_ref::<arrow_array::Float64Array>() {
        return Some((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))).collect());
    }
    if let Some(a) = c.as_any().downcast_ref::<arrow_array::Float32Array>() {
        return Some((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i) as f64)).collect());
    }
    None
}

/// `trri bench --backend both`: a figure for each backend, and their agreement.
fn bench_both() -> Result<(), Failed> {
    let o = Command::new(env!("CARGO_BIN_EXE_trri"))
        .args(["bench", "--backend", "both", "--lane-km", "3", "--vehicles", "8", "--repeat", "1"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    ensure(o.status.success(), || format!("{}{out}", String::from_utf8_lossy(&o.stderr)))?;
    ensure(out.lines().any(|l| l.starts_with("cpu (")) && out.lines().any(|l| l.starts_with("gpu (")), || {
        format!("both backends:\n{out}")
    })?;
    let agreement = out.lines().find(|l| l.contains("agreement with")).ok_or_else(|| format!("no agreement line:\n{out}"))?;
    let worst: f64 = agreement.rsplit(' ').next().and_then(|v| v.parse().ok()).ok_or_else(|| format!("unparsable: {agreement}"))?;
    ensure(worst <= REL_TOL, || format!("bench backends disagree: {agreement}"))?;
    // Issue 20: the GPU's counters, per repetition.
    ensure(out.contains("counters of one repetition:") && out.contains("B read back"), || format!("no GPU counters:\n{out}"))?;
    eprintln!("{}", out.trim_end());
    Ok(())
}
