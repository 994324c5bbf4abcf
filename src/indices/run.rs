//! Every index of a group of runs: plan, execute on a backend, finish.

use rayon::prelude::*;

use super::comfort::{run_comfort, RunComfort};
use super::finish::finish_run;
use super::fleet_spectra::{run_spectra, spectral_variances, RunSpectra};
use super::intervals::Interval;
use super::plan::{plan_run, PlannedRun};
use super::results::RunResult;
use super::settings::{FleetMethod, Settings};
use super::statistics::{profile_statistics, ProfileStatistics};
use crate::engine::device_queue::{DeviceQueue, PlanSums, Ticket};
use crate::engine::{self, Backend, EngineError, LanePlan};
use crate::interrupt::Cancel;
use crate::model::FleetEntry;
use crate::profile::RunProfile;
use crate::spectral::fleet::node_ratio;

/// One run to analyse: its profile and reporting intervals.
#[derive(Debug, Clone)]
pub struct RunInput {
    pub profile: RunProfile,
    pub intervals: Vec<Interval>,
}

/// Every index of a group of runs, with all their vehicle simulations in one
/// lane plan executed on `backend` (the profile statistics are computed on
/// the CPU meanwhile); `cancel` stops it between its stages and waves.
pub fn analyze_runs(
    backend: &Backend,
    runs: Vec<RunInput>,
    fleet: &[FleetEntry],
    settings: &Settings,
    cancel: &Cancel,
) -> Result<Vec<RunResult>, EngineError> {
    start_runs(backend, None, runs, fleet, settings, cancel).finish(backend, fleet, settings, cancel)
}

/// A group of runs whose simulations are under way (or done): see [`start_runs`].
pub struct StartedRuns {
    planned: Vec<PlannedRun>,
    stats: Vec<ProfileStatistics>,
    spectra: Option<Vec<RunSpectra>>,
    /// Ride comfort by the time method (`comfort` among the indices).
    comfort: Option<Vec<RunComfort>>,
    sums: PendingSums,
}

enum PendingSums {
    Done(Result<PlanSums, EngineError>),
    /// On the device queue's thread.
    Queued(Ticket),
}

/// Plans a group of runs and starts their simulations: on `device` (a GPU
/// backend's queue) the plan is queued and this returns once the CPU-side
/// statistics are done, so that the caller can prepare the next group while
/// the device works; otherwise the plan is executed here. [`StartedRuns::finish`] completes it.
pub fn start_runs(
    backend: &Backend,
    device: Option<&DeviceQueue>,
    runs: Vec<RunInput>,
    fleet: &[FleetEntry],
    settings: &Settings,
    cancel: &Cancel,
) -> StartedRuns {
    let fleet = settings.fleet_of(fleet);
    let mut planned: Vec<PlannedRun> = runs.into_par_iter().map(|r| plan_run(r.profile, r.intervals, fleet, settings)).collect();
    let mut plan = LanePlan::new();
    // Sized once: grown run by run, the group's input was copied again at each doubling.
    plan.input.reserve_exact(planned.iter().map(|r| r.plan.input.len()).sum());
    plan.coeffs.reserve_exact(planned.iter().map(|r| r.plan.coeffs.len()).sum());
    plan.series.reserve_exact(planned.iter().map(|r| r.plan.series.len()).sum());
    for run in &mut planned {
        let n = run.plan.series.len();
        let base = plan.append(std::mem::take(&mut run.plan));
        run.series = base..base + n;
    }
    backend.fit_chunks(&mut plan);
    let spectral = settings.method == FleetMethod::Spectral && !fleet.is_empty();
    let comfort = settings.method == FleetMethod::Time && !fleet.is_empty() && settings.indices.has(super::selection::IndexKind::Comfort);
    let ratio = node_ratio(fleet);
    let cpu_side = |planned: &[PlannedRun]| {
        let ((stats, spectra), comfort) = rayon::join(
            || {
                rayon::join(
                    || planned.par_iter().map(|run| profile_statistics(run, settings)).collect::<Vec<_>>(),
                    || spectral.then(|| planned.par_iter().map(|run| run_spectra(run, ratio, settings)).collect::<Vec<_>>()),
                )
            },
            || comfort.then(|| planned.par_iter().map(|run| run_comfort(run, fleet, settings)).collect::<Vec<_>>()),
        );
        (stats, (spectra, comfort))
    };
    let (sums, (stats, (spectra, comfort))) = match (backend, device) {
        (Backend::Gpu(_), Some(queue)) => {
            let ticket = queue.submit(plan, cancel);
            (PendingSums::Queued(ticket), cpu_side(&planned))
        }
        (Backend::Cpu(_), _) => {
            let (sums, cpu) = rayon::join(|| engine::execute(backend, &plan, cancel), || cpu_side(&planned));
            (PendingSums::Done(sums), cpu)
        }
        // The GPU's host side waits on the device: on a thread of its own,
        // so that every rayon worker stays free for the CPU-side indices.
        // (Where no thread can be started, it runs here, before the CPU side.)
        (Backend::Gpu(_), None) => std::thread::scope(|scope| {
            match std::thread::Builder::new().name("trri-gpu".into()).spawn_scoped(scope, || engine::execute(backend, &plan, cancel)) {
                Ok(device) => {
                    let cpu = cpu_side(&planned);
                    (PendingSums::Done(device.join().unwrap_or_else(|p| std::panic::resume_unwind(p))), cpu)
                }
                Err(_) => (PendingSums::Done(engine::execute(backend, &plan, cancel)), cpu_side(&planned)),
            }
        }),
    };
    StartedRuns { planned, stats, spectra, comfort, sums }
}

impl StartedRuns {
    /// Waits for the simulations and computes every index.
    pub fn finish(
        self,
        backend: &Backend,
        fleet: &[FleetEntry],
        settings: &Settings,
        cancel: &Cancel,
    ) -> Result<Vec<RunResult>, EngineError> {
        let fleet = settings.fleet_of(fleet);
        let StartedRuns { planned, stats, spectra, comfort, sums } = self;
        let sums = match sums {
            PendingSums::Done(s) => s?,
            PendingSums::Queued(t) => t.wait()?,
        };
        cancel.check()?;
        let ratio = node_ratio(fleet);
        let variances = spectra.map(|s| spectral_variances(backend, s, ratio, fleet)).transpose()?;
        Ok(planned
            .par_iter()
            .zip(stats)
            .enumerate()
            .map(|(k, (run, st))| {
                let (spectral, comfort) = (variances.as_ref().map(|v| &v[k]), comfort.as_ref().map(|c| &c[k]));
                finish_run(run, st, &sums, spectral, comfort, fleet, settings)
            })
            .collect())
    }
}

/// Every index of one run on the CPU backend (see [`analyze_runs`]).
pub fn analyze_run(profile: &RunProfile, intervals: &[Interval], fleet: &[FleetEntry], settings: &Settings) -> RunResult {
    let run = vec![RunInput { profile: profile.clone(), intervals: intervals.to_vec() }];
    analyze_runs(&Backend::cpu(), run, fleet, settings, &Cancel::new())
        .expect("the CPU backend does not fail, and nothing cancels it")
        .remove(0)
}
