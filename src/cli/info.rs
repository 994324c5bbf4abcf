//! `trri info`: what a profile file, an inventory or a result file holds,
//! or exactly what is wrong with it.

use std::path::Path;
use std::process::ExitCode;

use super::import::{file_head, read_profile_file};
use crate::io::{inventory, printable, UnitFlags};

pub(super) fn info(path: &Path, units: UnitFlags) -> anyhow::Result<ExitCode> {
    // A result directory: its current set, checked against its manifest, then each file.
    if path.is_dir() {
        let v = crate::io::results::verify::verify(path)?.expect("a directory's set has a manifest");
        outln!("{}: result set {}, every file matches its manifest (rows, bytes, CRC32, configuration)", path.display(), v.manifest.set_id,);
        for f in v.manifest.files.iter().filter(|f| f.name.ends_with(".parquet")) {
            let p = v.file(&f.name);
            let config = crate::io::results::describe::result_config(&p)?
                .ok_or_else(|| anyhow::anyhow!("{}: has no trri.config, though its manifest lists it: the set is damaged", p.display()))?;
            // Shown under the name the user reads it by, not the set's internal path.
            let text = crate::io::results::describe::describe_results(&p, &config)?;
            out!("{}", text.replace(&p.display().to_string(), &path.join(&f.name).display().to_string()));
        }
        return Ok(ExitCode::SUCCESS);
    }
    let head = file_head(path)?;
    if !head.starts_with(b"PAR1") {
        let run = read_profile_file(path, units)?;
        let p = run.to_profile(None).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        outln!(
            "{}: profile file, run '{}', {} samples at {} m ({:.1} m), paths: {}{}",
            path.display(),
            printable(&run.run_id),
            p.len(),
            p.dx,
            p.end_station_m() - p.start_station_m,
            if p.left.is_some() { "left " } else { "" },
            if p.right.is_some() { "right" } else { "" }
        );
        for (k, v) in &run.metadata {
            outln!("  {}: {}", printable(k), printable(v));
        }
        return Ok(ExitCode::SUCCESS);
    }
    // A file of a result set is checked against its manifest before anything in it is parsed:
    // a damaged byte is then named as damage, wherever it fell (data pages or footer).
    let verified = crate::io::results::verify::verify(path)?;
    if let Some(config) = crate::io::results::describe::result_config(path)? {
        match verified {
            Some(v) => outln!("verified against the manifest of result set {}", v.manifest.set_id),
            None => crate::diagln!(
                "note: {}: no manifest.json beside it, so it is not verified (a copied file, or one an older trri wrote)",
                path.display()
            ),
        }
        out!("{}", crate::io::results::describe::describe_results(path, &config)?);
        return Ok(ExitCode::SUCCESS);
    }
    out!("{}", inventory::describe(path)?);
    match inventory::InventoryReader::open(path, units.elev) {
        Ok(reader) => {
            for n in &reader.notes {
                crate::diagln!("note: {n}");
            }
            let layout = reader.layout;
            let (mut runs, mut bad, mut samples) = (0usize, 0usize, 0u64);
            let (mut dx_min, mut dx_max, mut km) = (f64::INFINITY, 0.0f64, 0.0);
            for item in reader {
                let item = item?;
                runs += 1;
                match item.run.as_ref().map_err(|e| e.clone()).and_then(|r| r.to_profile(None)) {
                    Ok(p) => {
                        samples += p.len() as u64;
                        dx_min = dx_min.min(p.dx);
                        dx_max = dx_max.max(p.dx);
                        km += (p.end_station_m() - p.start_station_m) / 1000.0;
                    }
                    Err(why) => {
                        bad += 1;
                        outln!("  run '{}': cannot be computed: {}", printable(&item.run_id), printable(&why));
                    }
                }
            }
            outln!("inventory ({layout:?} layout): {runs} runs ({bad} unusable), {km:.1} km, {samples} samples per path, dx {dx_min}–{dx_max} m");
        }
        // Neither results nor a usable inventory: say why, and fail.
        Err(e) => return Err(anyhow::anyhow!(e).context("not a result file of trri run, nor an inventory")),
    }
    Ok(ExitCode::SUCCESS)
}
