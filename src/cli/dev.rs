//! Developer commands: `trri synth` (a deterministic synthetic network) and
//! `trri bench` (the backends timed on a generated fleet workload).

use std::path::Path;
use std::process::ExitCode;

use anyhow::bail;
use clap::ValueEnum;

use crate::engine::BackendChoice;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(crate) enum BenchBackend {
    Auto,
    Cpu,
    Gpu,
    Both,
}

/// `trri bench`'s flags (see the command's help).
pub(super) struct BenchArgs {
    pub backend: BenchBackend,
    pub adapter: Option<String>,
    pub lane_km: f64,
    pub dx: f64,
    pub vehicles: usize,
    pub speeds: Vec<f64>,
    pub repeat: usize,
    pub list: bool,
}

pub(super) fn synth(output: &Path, truth: Option<&Path>, cfg: crate::synth::SynthConfig, overwrite: bool) -> anyhow::Result<ExitCode> {
    for path in std::iter::once(output).chain(truth) {
        if path.exists() && !overwrite {
            bail!("{}: exists; pass --overwrite to replace it (nothing was written)", path.display());
        }
    }
    let s = crate::synth::write_network(output, &cfg, truth).map_err(anyhow::Error::msg)?;
    crate::diagln!(
        "trri synth: {} runs, {:.1} lane-km, {} samples per wheel path at {} m → {}",
        s.runs,
        cfg.lane_km,
        s.samples_per_path,
        cfg.dx_m,
        output.display()
    );
    if let Some(t) = truth {
        crate::diagln!("trri synth: {} pavement sections, defects and deteriorations → {}", s.truth_rows, t.display());
    }
    Ok(ExitCode::SUCCESS)
}

pub(super) fn bench(a: BenchArgs) -> anyhow::Result<ExitCode> {
    let BenchArgs { backend, adapter, lane_km, dx, vehicles, speeds, repeat, list } = a;
    if list {
        let all = crate::engine::gpu::adapters();
        if all.is_empty() {
            outln!("no wgpu adapter (Vulkan) found");
        }
        for a in all {
            outln!("{a}{}", if a.is_hardware() { "" } else { "  [CPU adapter: not used by --backend auto]" });
        }
        return Ok(ExitCode::SUCCESS);
    }
    if !(lane_km > 0.0 && lane_km <= 1e5) || !(0.001..=1.0).contains(&dx) || vehicles == 0 || speeds.is_empty() {
        bail!("trri bench: --lane-km must be in (0, 100000], --dx in [0.001, 1] m, --vehicles and --speeds at least one");
    }
    if let Some(bad) = speeds.iter().find(|s| !(**s > 0.0 && s.is_finite())) {
        bail!("trri bench: speed {bad} km/h: speeds must be > 0");
    }
    let mut backends = Vec::new();
    let gpu_too = match backend {
        BenchBackend::Auto => !crate::engine::gpu::adapters().is_empty() || adapter.is_some(),
        BenchBackend::Gpu | BenchBackend::Both => true,
        BenchBackend::Cpu => false,
    };
    if !matches!(backend, BenchBackend::Gpu) {
        backends.push(crate::engine::Backend::cpu());
    }
    if gpu_too {
        let opening = std::time::Instant::now();
        let (gpu, _) = crate::engine::select(&BackendChoice::Gpu { adapter }, 0)?;
        // The start-up that `--backend auto` weighs (engine::GPU_STARTUP_S).
        outln!("{} opened in {:.3} s (device and pipelines)", gpu.describe(), opening.elapsed().as_secs_f64());
        backends.push(gpu);
    }
    let cfg = crate::dev::bench::BenchConfig { lane_km, dx_m: dx, vehicles, speeds_kmh: speeds, repeat, backends };
    crate::dev::bench::run(&cfg, &mut |line| {
        outln!("{line}");
        Ok(())
    })?;
    Ok(ExitCode::SUCCESS)
}

/// `trri bench --parity INVENTORY [--fleet FILE]`.
pub(super) fn parity(inventory: &Path, fleet: Option<&Path>) -> anyhow::Result<ExitCode> {
    let bin = std::env::current_exe().map_err(|e| anyhow::anyhow!("cannot find this binary to run it: {e}"))?;
    let work = std::env::temp_dir().join(format!("trri-parity-{}", std::process::id()));
    let result = crate::dev::parity::check(&bin, inventory, fleet, &work);
    let _ = std::fs::remove_dir_all(&work);
    let mut ok = true;
    for f in result? {
        outln!(
            "{}: {} rows × {} columns; worst relative difference {:.2e} ({}); lightly damped vehicles {:.2e} ({})",
            f.file,
            f.rows,
            f.columns,
            f.worst.0,
            if f.worst.1.is_empty() { "-" } else { &f.worst.1 },
            f.worst_lightly_damped.0,
            if f.worst_lightly_damped.1.is_empty() { "-" } else { &f.worst_lightly_damped.1 }
        );
        for fail in &f.failures {
            outln!("  OUTSIDE THE CONTRACT: {fail}");
            ok = false;
        }
    }
    outln!("parity {} (cpu vs gpu on {})", if ok { "holds" } else { "FAILS" }, inventory.display());
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
