//! `trri bench --parity INVENTORY`: the whole `trri run` on the CPU and on
//! the GPU backend, and both result files compared column by column within
//! SPEC §7's parity contract (1e-5 relative, 1e-7 absolute near zero; 1e-4
//! for lightly damped vehicles, whose f32 rounding no backend can beat). Runs
//! from the release binary alone, so a GPU machine with no toolchain can check it.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context};
use arrow_array::{Array, ArrayRef, Float32Array, Float64Array, RecordBatch, StringArray};

use crate::model::{FleetEntry, Vehicle};

/// Relative tolerance of the parity contract.
pub const REL_TOL: f64 = 1e-5;
/// Absolute tolerance near zero.
pub const ABS_TOL: f64 = 1e-7;
/// Vehicles with a sprung damping ratio below 0.05 amplify f32 rounding.
pub const LIGHTLY_DAMPED_TOL: f64 = 1e-4;

/// The tolerance for a vehicle's rows.
pub fn tolerance(v: &Vehicle) -> f64 {
    if v.c / (2.0 * v.k2.sqrt()) < 0.05 {
        LIGHTLY_DAMPED_TOL
    } else {
        REL_TOL
    }
}

/// The relative difference of two values (0 within the absolute tolerance); `None` where one is null.
///
/// ```
/// use trri::dev::parity::difference;
/// assert_eq!(difference(Some(1.0), Some(1.0 + 1e-9)), Some(0.0));
/// assert!((difference(Some(2.0), Some(2.0002)).unwrap() - 1e-4).abs() < 1e-7); // 0.0002 / 2.0002
/// assert_eq!(difference(Some(1.0), None), None);
/// ```
pub fn difference(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (None, None) => Some(0.0),
        (Some(x), Some(y)) if x.is_nan() && y.is_nan() => Some(0.0),
        (Some(x), Some(y)) if (x - y).abs() <= ABS_TOL => Some(0.0),
        (Some(x), Some(y)) => Some((x - y).abs() / x.abs().max(y.abs())),
        _ => None,
    }
}

/// What one result file's comparison found.
#[derive(Debug, Clone)]
pub struct FileParity {
    pub file: &'static str,
    pub rows: usize,
    pub columns: usize,
    /// Worst relative difference and where (rows held to 1e-5).
    pub worst: (f64, String),
    /// The same for lightly damped vehicles' rows (held to 1e-4).
    pub worst_lightly_damped: (f64, String),
    /// Values outside their tolerance (the first 10).
    pub failures: Vec<String>,
}

/// Runs `bin run INVENTORY` on both backends into `work` and compares the result files.
pub fn check(bin: &Path, inventory: &Path, fleet_file: Option<&Path>, work: &Path) -> anyhow::Result<Vec<FileParity>> {
    check_with(bin, inventory, fleet_file, &[], work)
}

/// [`check`] with more `trri run` arguments (`--continuous 25ft --hotspots`):
/// the optional files the runs write are compared too.
pub fn check_with(bin: &Path, inventory: &Path, fleet_file: Option<&Path>, extra: &[&str], work: &Path) -> anyhow::Result<Vec<FileParity>> {
    let fleet: Vec<FleetEntry> = match fleet_file {
        Some(f) => crate::fleet::read(f)?,
        None => crate::fleet::default_fleet(),
    };
    let tol_of: HashMap<String, f64> = fleet.iter().map(|e| (e.vehicle.name.clone(), tolerance(&e.vehicle))).collect();
    let mut outs = Vec::new();
    for backend in ["cpu", "gpu"] {
        let out = work.join(backend);
        let mut cmd = Command::new(bin);
        cmd.arg("run").arg(inventory).arg("-o").arg(&out).args(["--backend", backend, "--overwrite"]).args(extra);
        if let Some(f) = fleet_file {
            cmd.arg("--fleet").arg(f);
        }
        let o = cmd.output().with_context(|| format!("cannot start {}", bin.display()))?;
        if !o.status.success() {
            bail!("trri run --backend {backend} failed:\n{}", String::from_utf8_lossy(&o.stderr));
        }
        outs.push(out);
    }
    let optional = crate::io::results::OPTIONAL_SET_FILES.into_iter().filter(|f| outs[0].join(f).exists());
    ["intervals.parquet", "responses.parquet"]
        .into_iter()
        .chain(optional)
        .map(|file| compare_file(file, &outs[0], &outs[1], &tol_of))
        .collect()
}

fn read(path: &Path) -> anyhow::Result<RecordBatch> {
    let f = std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)?.build()?;
    let batches: Vec<RecordBatch> = reader.collect::<Result<_, _>>()?;
    let Some(first) = batches.first() else { bail!("{}: no rows", path.display()) };
    Ok(arrow_select::concat::concat_batches(&first.schema(), &batches)?)
}

fn floats(c: &ArrayRef) -> Option<Vec<Option<f64>>> {
    if let Some(a) = c.as_any().downcast_ref::<Float64Array>() {
        return Some((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))).collect());
    }
    let a = c.as_any().downcast_ref::<Float32Array>()?;
    Some((0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i) as f64)).collect())
}

fn compare_file(file: &'static str, cpu: &Path, gpu: &Path, tol_of: &HashMap<String, f64>) -> anyhow::Result<FileParity> {
    let (a, b) = (read(&cpu.join(file))?, read(&gpu.join(file))?);
    if a.schema().fields() != b.schema().fields() {
        bail!("{file}: the backends' schemas differ");
    }
    if a.num_rows() != b.num_rows() {
        bail!("{file}: {} rows on the CPU, {} on the GPU", a.num_rows(), b.num_rows());
    }
    let row_tol: Vec<f64> =
        match a.schema().index_of("vehicle").ok().and_then(|k| a.column(k).as_any().downcast_ref::<StringArray>().cloned()) {
            Some(names) => (0..a.num_rows()).map(|r| tol_of.get(names.value(r)).copied().unwrap_or(REL_TOL)).collect(),
            None => vec![REL_TOL; a.num_rows()],
        };
    let mut p = FileParity {
        file,
        rows: a.num_rows(),
        columns: a.num_columns(),
        worst: (0.0, String::new()),
        worst_lightly_damped: (0.0, String::new()),
        failures: Vec::new(),
    };
    for (k, field) in a.schema().fields().iter().enumerate() {
        let (x, y) = (a.column(k), b.column(k));
        match (floats(x), floats(y)) {
            (Some(x), Some(y)) => {
                for (row, (u, v)) in x.iter().zip(&y).enumerate() {
                    let tol = row_tol[row];
                    let place = || format!("{} row {row}", field.name());
                    let Some(d) = difference(*u, *v) else {
                        p.failures.push(format!("{}: null on one backend only", place()));
                        continue;
                    };
                    if d > tol && p.failures.len() < 10 {
                        p.failures.push(format!("{}: cpu {u:?}, gpu {v:?} (relative {d:.2e} > {tol:.0e})", place()));
                    }
                    let worst = if tol > REL_TOL { &mut p.worst_lightly_damped } else { &mut p.worst };
                    if d > worst.0 {
                        *worst = (d, place());
                    }
                }
            }
            _ if x.to_data() != y.to_data() => p.failures.push(format!("column {} differs", field.name())),
            _ => {}
        }
    }
    Ok(p)
}
