//! A GPU's host side on a thread of its own: plans are executed one after
//! another in the order they were submitted, while the job prepares the next
//! group and finishes the last one. No rayon worker waits on the device, and
//! the device has the next group's plan as soon as it is done with one.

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

/// The thread executing submitted plans on one backend.
pub struct DeviceQueue {
    tx: Option<Sender<Job>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// A submitted plan's sums, to come.
pub struct Ticket(Receiver<Result<PlanSums, EngineError>>);

impl DeviceQueue {
    /// Starts the thread (named `trri-gpu`, for profilers).
    pub fn start(backend: Backend) -> std::io::Result<Self> {
        let (tx, rx) = channel::<Job>();
        let thread = std::thread::Builder::new().name("trri-gpu".into()).spawn(move || {
            for job in rx {
                let out = execute(&backend, &job.plan, &job.cancel);
                // The plan's slopes are freed before the caller hears back.
                drop(job.plan);
                // A caller that stopped waiting (an error elsewhere) needs no answer.
                let _ = job.reply.send(out);
            }
        })?;
        Ok(DeviceQueue { tx: Some(tx), thread: Some(thread) })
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
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
