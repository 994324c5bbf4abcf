//! The reading stage: on a thread of its own, the inventories are decoded
//! run by run into groups that fit the memory budget, each run numbered in
//! the job's input order, duplicates failed, and a shard's runs kept.

use std::collections::HashSet;
use std::sync::mpsc::SyncSender;

use arrow_array::ArrayRef;
use arrow_schema::FieldRef;

use super::estimate;
use super::inputs::Inputs;
use super::JobConfig;
use crate::io::inventory::RunItem;
use crate::io::InputError;
use crate::profile::{RawRun, RunFailure};

/// One run as the job computes it.
pub(super) struct JobRun {
    pub run_id: String,
    /// Position among all runs of the job's inventories, in input order.
    pub ordinal: u64,
    pub run: Result<RawRun, RunFailure>,
    /// Passthrough values in the job's columns, one length-1 array each.
    pub passthrough: Vec<ArrayRef>,
}

impl JobRun {
    /// The run's `start_mp` (its start on the route's measure) from the job's
    /// passthrough column `column`; `None` where it is null.
    pub fn start_mp(&self, column: usize) -> Option<f64> {
        let mp = crate::io::plumbing::arrays::to_f64(self.passthrough[column].as_ref())?.first().copied()?;
        mp.is_finite().then_some(mp)
    }
}

/// Peak working memory per profile point during analysis [bytes] (raw and
/// prepared f64 paths, mean path, slope series, f32 copies).
pub(super) const BYTES_PER_POINT: u64 = 160;

/// Largest group of profile points (a run's stations) computed at once on
/// the CPU: 1 M (100 km of runs at 0.1 m, 25 km at 25 mm). With up to
/// three groups in flight, the 2 000 lane-km season at 25 mm peaks at
/// 0.20 GB with it, 0.30–0.32 GB with 2 M and 0.46–0.49 GB with 4 M, at the
/// same speed or better within this machine's noise (issue 24,
/// docs/performance.md).
const MAX_GROUP_POINTS: u64 = 1 << 20;

/// The first group's profile points (6.5 km of runs at 25 mm);
/// each next group may hold twice as many, up to the budget. Nothing is
/// computed while the first group is read, so it is small: with 2 M-point
/// groups the fleet-only spectral job of 200 lane-km spent its first 15 %
/// reading alone (issue 24).
const FIRST_GROUP_POINTS: u64 = 1 << 18;

/// What a run costs beyond its points, while it is read, prepared, computed
/// and written [bytes]: its id and passthrough arrays, its plan's lanes
/// (each with its lead-in) and segments, its result rows and their share of
/// the writer's buffers. Measured at about 8 KB a run (100 000 runs of 1 m
/// peaked at 0.78 GB when groups were cut by points alone, issue 26); counted
/// twice, so that many tiny runs stay inside `--memory-gb`.
const RUN_OVERHEAD_BYTES: u64 = 16 << 10;

/// Response rows computed at once: a group (or a run) with more is computed
/// one run at a time, its fleet in slices, so that memory stays bounded for
/// any fleet size and interval length.
const MAX_GROUP_ROWS: u64 = 1 << 20;

/// Working memory per response row while it is computed and written [bytes]
/// (the lane sums it comes from, the row, its share of the writer's buffers).
const BYTES_PER_ROW: u64 = 320;

/// How much of the job is in memory at once.
#[derive(Debug, Clone, Copy)]
pub(super) struct Budget {
    /// Profile points of a group (the first groups get fewer: [`Budget::points_of_group`]).
    pub points: u64,
    /// Response rows computed at once.
    pub rows: u64,
}

impl Budget {
    /// The budget of a job; `fill_device`: its backend is a hardware GPU,
    /// which needs ~10⁵ lanes in flight and gets groups as large as the
    /// memory budget allows (after the first few, [`Budget::points_of_group`]).
    pub fn of(cfg: &JobConfig, fill_device: bool, pipelined: bool) -> Self {
        // One group is computed while the next is read and decoded on its own
        // thread, and a third may wait in the queue: each gets a third of the
        // budget; a quarter where a GPU computes one group while the next is
        // prepared (`pipelined`).
        // On the CPU, groups are also kept small (a million points), which
        // keeps the last computation, which overlaps no reading, short; the
        // first read is kept short by the first groups' smaller sizes.
        let most = if fill_device { u64::MAX } else { MAX_GROUP_POINTS };
        let shares = if pipelined { 4 } else { 3 };
        Budget {
            points: (cfg.memory_budget / BYTES_PER_POINT / shares).clamp(1, most),
            rows: (cfg.memory_budget / shares / BYTES_PER_ROW).clamp(4096, MAX_GROUP_ROWS),
        }
    }

    /// Profile points of the job's group number `k` (from 0): [`FIRST_GROUP_POINTS`]
    /// doubled `k` times, within the budget. A group holds at least one run whatever its size.
    pub fn points_of_group(&self, k: u32) -> u64 {
        // `checked_shl` only refuses shifts of 64 or more: bits shifted out below that are lost.
        let doubled = if k < FIRST_GROUP_POINTS.leading_zeros() { FIRST_GROUP_POINTS << k } else { u64::MAX };
        doubled.min(self.points)
    }
}

/// Reads every inventory of `inputs` and sends the job's runs to `tx` in
/// groups within `budget` (at least one run each); an inventory that cannot
/// be read is sent as the error that ends the job.
pub(super) fn read_groups(cfg: &JobConfig, inputs: Inputs, budget: Budget, tx: SyncSender<Result<Vec<JobRun>, InputError>>) {
    let Inputs { readers, passthrough, columns_of, key_column, .. } = inputs;
    let mut next_ordinal: u64 = 0;
    // Every run id of the job, before a shard drops any: a run id in
    // two inventories is the same duplicate on every shard as in the whole job.
    let mut ids_so_far: HashSet<String> = HashSet::new();
    // Groups sent so far, over every inventory of the job.
    let mut sent: u32 = 0;
    for (reader, columns) in readers.into_iter().zip(&columns_of) {
        let shard = cfg.shard.as_ref();
        let (ordinal, ids, job_fields) = (&mut next_ordinal, &mut ids_so_far, &passthrough);
        let mut runs = reader
            .map(move |r| r.map(|item| to_job(item, columns, job_fields)))
            .map(move |r| {
                r.map(|mut run| {
                    run.ordinal = *ordinal;
                    *ordinal += 1;
                    if !ids.insert(run.run_id.clone()) && run.run.is_ok() {
                        run.run = Err(RunFailure::DuplicateRunId { run_id: run.run_id.clone() });
                    }
                    run
                })
            })
            // Every run gets its position in the job's input order; a shard keeps its own runs.
            .filter(move |r| match (r, shard) {
                (Ok(run), Some(s)) => match key_column {
                    None => s.holds(&run.run_id),
                    Some(k) => match crate::shard::key_of(&run.passthrough[k]) {
                        Ok(key) => s.holds(&key),
                        // A key that cannot be read: every shard keeps the run, whose error says why.
                        Err(_) => true,
                    },
                },
                _ => true,
            })
            .peekable();
        loop {
            if cfg.cancel.check().is_err() {
                return; // the consumer reports it
            }
            let mut group: Vec<JobRun> = Vec::new();
            let (mut points, mut rows) = (0u64, 0u64);
            let most_points = budget.points_of_group(sent);
            while let Some(next) = runs.peek() {
                // A run's points, and its fixed cost in points' worth of memory.
                let size =
                    next.as_ref().map_or(0, |run| run.run.as_ref().map_or(0, |r| r.len() as u64)) + RUN_OVERHEAD_BYTES / BYTES_PER_POINT;
                let more_rows = next.as_ref().map_or(0, |run| estimated_rows(run, cfg));
                if !group.is_empty() && (points + size > most_points || rows + more_rows > budget.rows) {
                    break;
                }
                rows += more_rows;
                match runs.next().expect("peeked") {
                    Ok(run) => group.push(run),
                    Err(e) => {
                        let _ = tx.send(Err(e));
                        return;
                    }
                }
                points += size;
            }
            if group.is_empty() {
                break;
            }
            if tx.send(Ok(group)).is_err() {
                return; // the consumer stopped on an error
            }
            sent = sent.saturating_add(1);
        }
    }
}

/// An inventory's run with its passthrough values in the job's columns.
fn to_job(mut item: RunItem, columns: &[Option<usize>], job_fields: &[FieldRef]) -> JobRun {
    let mut own = std::mem::take(&mut item.passthrough);
    let passthrough = columns
        .iter()
        .zip(job_fields)
        .map(|(c, f)| match c {
            Some(k) => std::mem::replace(&mut own[*k], arrow_array::new_null_array(f.data_type(), 1)),
            None => arrow_array::new_null_array(f.data_type(), 1),
        })
        .collect();
    JobRun { run_id: item.run_id, ordinal: item.ordinal, run: item.run.map_err(RunFailure::Unreadable), passthrough }
}

fn estimated_rows(run: &JobRun, cfg: &JobConfig) -> u64 {
    match &run.run {
        Ok(raw) => estimate::rows_of_raw(&run.run_id, raw, cfg),
        Err(_) => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_groups_are_small_and_double_up_to_the_budget() {
        let b = Budget { points: MAX_GROUP_POINTS, rows: 4096 };
        let sizes: Vec<u64> = (0..5).map(|k| b.points_of_group(k)).collect();
        assert_eq!(sizes, [1 << 18, 1 << 19, 1 << 20, 1 << 20, 1 << 20]);
        // Regression: the doubling once wrapped to 0 for groups 46–63 (one run each).
        let unbounded = Budget { points: u64::MAX, rows: 4096 };
        for k in 0..200 {
            assert!(unbounded.points_of_group(k) >= FIRST_GROUP_POINTS, "group {k}");
            assert!(unbounded.points_of_group(k + 1) >= unbounded.points_of_group(k), "group {k}");
            assert_eq!(b.points_of_group(k), (FIRST_GROUP_POINTS << k.min(2)).min(MAX_GROUP_POINTS), "group {k}");
        }
        assert_eq!(b.points_of_group(u32::MAX), MAX_GROUP_POINTS, "no overflow however many groups");
        // A budget under the first group's size caps every group.
        let small = Budget { points: 1000, rows: 4096 };
        assert_eq!((small.points_of_group(0), small.points_of_group(7)), (1000, 1000));
    }
}
