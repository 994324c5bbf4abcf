//! The job's first stage: every inventory opened and checked before anything
//! is written, their passthrough columns made the job's, and a shard's own
//! runs selected.

use std::path::PathBuf;

use arrow_schema::FieldRef;

use super::{JobConfig, JobError};
use crate::io::inventory::{InventoryReader, Layout};
use crate::io::results::writer::START_MP;
use crate::shard::ShardKey;

/// The opened inventories of a job.
pub(super) struct Inputs {
    pub readers: Vec<InventoryReader>,
    /// The passthrough columns of the job: every inventory's, in order of
    /// first appearance; a run from an inventory without one of them gets null there.
    pub passthrough: Vec<FieldRef>,
    /// Per inventory: where each job passthrough column comes from (`None`: null).
    pub columns_of: Vec<Vec<Option<usize>>>,
    /// The job column holding a shard's partition key (`--partition-by`).
    pub key_column: Option<usize>,
    /// The job column `start_mp` and its unit (`mi`, `km`), where the inventories have it.
    pub milepost: Option<(usize, String)>,
    /// Rows of the wide-layout inventories (runs), the progress' scale.
    pub input_rows: u64,
    /// Elevation values of the inventories over all paths (the backend's choice under `auto`).
    pub path_samples: u64,
    pub notes: Vec<String>,
}

/// Opens and checks every inventory of `cfg`.
pub(super) fn open(cfg: &JobConfig) -> Result<Inputs, JobError> {
    if cfg.inputs.is_empty() {
        return Err(JobError::Invalid("no inventory given".into()));
    }
    if cfg.settings.method == crate::indices::FleetMethod::Spectral {
        // An undamped suspension has an unbounded resonance: no finite spectral gain.
        if let Some(e) = cfg.fleet.iter().find(|e| e.vehicle.c == 0.0) {
            return Err(JobError::Invalid(format!(
                "--method spectral: vehicle '{}' has no damping (c = 0), whose resonance a spectrum cannot weigh; use --method time, or give it c > 0",
                crate::io::printable(&e.vehicle.name)
            )));
        }
    }
    let mut readers = Vec::new();
    for p in &cfg.inputs {
        readers.push(InventoryReader::open(p, cfg.elev_unit)?);
    }
    let mut passthrough: Vec<FieldRef> = Vec::new();
    let mut origin: Vec<&PathBuf> = Vec::new();
    for (p, r) in cfg.inputs.iter().zip(&readers) {
        for f in crate::io::results::passthrough_fields(p, r.passthrough_fields())? {
            let unit = |f: &FieldRef| f.metadata().get("unit").cloned();
            match passthrough.iter().position(|g| g.name() == f.name()) {
                Some(k) if f.name() == START_MP && unit(&passthrough[k]) != unit(&f) => {
                    return Err(JobError::Invalid(format!(
                        "{}: start_mp is in {}, but in {} in {}; one job's mileposts have one unit (convert one inventory)",
                        p.display(),
                        unit(&f).unwrap_or_default(),
                        unit(&passthrough[k]).unwrap_or_default(),
                        origin[k].display()
                    )))
                }
                Some(k) if passthrough[k].data_type() != f.data_type() => {
                    return Err(JobError::Invalid(format!(
                        "{}: passthrough column '{}' is {}, but {} in {}; one column of a job has one type (cast it in one inventory)",
                        p.display(),
                        f.name(),
                        f.data_type(),
                        passthrough[k].data_type(),
                        origin[k].display()
                    )))
                }
                Some(_) => {}
                None => {
                    passthrough.push(f);
                    origin.push(p);
                }
            }
        }
    }
    // The partition column of a shard key is a passthrough column of the job.
    let key_column = match cfg.shard.as_ref().map(|s| &s.key) {
        Some(ShardKey::Column(c)) => match passthrough.iter().position(|f| f.name() == c) {
            Some(k) if !crate::shard::is_key_type(passthrough[k].data_type()) => {
                return Err(JobError::Invalid(format!(
                    "--partition-by {c}: the column is {} in {}; a partition column must hold strings or integers (cast it, or shard by run_id)",
                    passthrough[k].data_type(),
                    origin[k].display()
                )))
            }
            Some(k) => Some(k),
            None => {
                return Err(JobError::Invalid(format!(
                    "--partition-by {c}: no passthrough column of that name in the inventories (they have: {})",
                    passthrough.iter().map(|f| f.name().as_str()).collect::<Vec<_>>().join(", ")
                )))
            }
        },
        _ => None,
    };
    // A shard decodes the samples of its own runs only (wide layout): the
    // others are read as ids and passthrough values, and dropped later.
    if let Some(shard) = &cfg.shard {
        for r in &mut readers {
            // `None`: keyed by run id; `Some(None)`: this inventory lacks the
            // column, so its runs' key is null, i.e. "" (as in the reader's filter).
            let file_key = match &shard.key {
                ShardKey::RunId => None,
                ShardKey::Column(c) => Some(r.passthrough_fields().iter().position(|f| f.name() == c)),
            };
            r.select_runs(&|run_id, passthrough| match file_key {
                None => shard.holds(run_id),
                Some(None) => shard.holds(""),
                Some(Some(k)) => crate::shard::key_of(&passthrough[k]).map_or(true, |key| shard.holds(&key)),
            })?;
        }
    }
    let columns_of = readers
        .iter()
        .map(|r| passthrough.iter().map(|f| r.passthrough_fields().iter().position(|g| g.name() == f.name())).collect())
        .collect();
    let milepost =
        passthrough.iter().position(|f| f.name() == START_MP).and_then(|k| passthrough[k].metadata().get("unit").map(|u| (k, u.clone())));
    Ok(Inputs {
        milepost,
        input_rows: readers.iter().filter(|r| r.layout == Layout::Wide).map(|r| r.rows).sum(),
        path_samples: readers.iter().map(|r| r.path_samples).sum(),
        notes: readers.iter().flat_map(|r| r.notes.iter().cloned()).collect(),
        readers,
        passthrough,
        columns_of,
        key_column,
    })
}
