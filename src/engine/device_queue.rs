//! A GPU's host side on threads of its own: plans are executed in the order
//! they were submitted, two at once (each on its own set of the context's
//! buffers: [`crate::engine::gpu::PLANS_IN_FLIGHT`]), so that group n+1
//! uploads, settles and is scanned while group n's pass 2 runs, and the job
//! prepares the next group and finishes the last meanwhile. No rayon worker
//! waits on the device.

use std::sync::mpsc::{channel, Receiver, Sender};

use super::{execute, Backend, EngineError, LanePlan, Sums};
use crate::interrupt::Cancel;

/// Per series, per variant, the sums of each slot (what [`execute`] returns).
pub type PlanSums = Vec<Vec<Vec<Sums>>>;

struct Job {
    plan: LanePlan,
    cancel: Cancel,
    reply: Sender<Result<PlanSums, EngineError>>,
}

/// The threads executing submitted plans on one backend.
pub struct DeviceQueue {
    tx: Option<Sender<Job>>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

/// A submitted plan's sums, to come.
pub struct Ticket(Receiver<Result<PlanSums, EngineError>>);

impl DeviceQueue {
    /// Starts the threads (named `trri-gpu-K`, for profilers).
    pub fn start(backend: Backend) -> std::io::Result<Self> {
        let (tx, rx) = channel::<Job>();
        let rx = std::sync::Arc::new(std::sync::Mutex::new(rx));
        let mut threads = Vec::new();
        for k in 0..crate::engine::gpu::PLANS_IN_FLIGHT {
            let (rx, backend) = (rx.clone(), backend.clone());
            threads.push(std::thread::Builder::new().name(format!("trri-gpu-{k}")).spawn(move || loop {
                // One job at a time per thread; the lock is held only to take it.
                let job = match rx.lock() {
                    Ok(r) => r.recv(),
                    Err(_) => return,
                };
                let Ok(job) = job else { return };
                let out = execute(&backend, &job.plan, &job.cancel);
                // The plan's slopes are freed before the caller hears back.
                drop(job.plan);
                // A caller that stopped waiting (an error elsewhere) needs no answer.
                let _ = job.reply.send(out);
            })?);
        }
        Ok(DeviceQueue { tx: Some(tx), threads })
    }

    /// Queues `plan`; its sums come with [`Ticket::wait`].
    pub fn submit(&self, plan: LanePlan, cancel: &Cancel) -> Ticket {
        let (reply, rx) = channel();
        if let Some(tx) = &self.tx {
            // A send fails only if the thread ended; the ticket then says so.
            let _ = tx.send(Job { plan, cancel: cancel.clone(), reply });
        }
        Ticket(rx)
    }
}

impl Ticket {
    /// Waits for the plan's sums.
    pub fn wait(self) -> Result<PlanSums, EngineError> {
        self.0.recv().unwrap_or(Err(EngineError::DeviceThread))
    }
}

impl Drop for DeviceQueue {
    fn drop(&mut self) {
        self.tx.take();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
