//! What the GPU path moved and made: lane-steps, bytes each way, dispatches,
//! buffers and bind groups created, and host time spent on read-back records.
//! These show the path's efficiency on llvmpipe, where no speed figure means
//! anything, and say which term a real card would be held by.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use serde::{Deserialize, Serialize};

/// A reading of the counters (or the difference of two).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GpuCounts {
    /// Pass-2 (accumulate) lane-steps: the fleet workload.
    pub lane_steps: u64,
    /// Pass-1 (settle) lane-steps.
    pub settle_lane_steps: u64,
    pub dispatches: u64,
    pub buffers_created: u64,
    pub bind_groups_created: u64,
    pub bytes_uploaded: u64,
    pub bytes_read_back: u64,
    /// Host time turning read-back records into lane sums [ns].
    pub host_reduce_ns: u64,
    /// Device time of the timed submissions, from timestamp queries [ns].
    #[serde(default)]
    pub device_ns: u64,
    /// Submissions timed by timestamp queries (0: the adapter has none).
    #[serde(default)]
    pub timed_submissions: u64,
    /// The most plans (groups) the device worked on at once.
    #[serde(default)]
    pub max_plans_in_flight: u64,
}

impl GpuCounts {
    /// What happened between `earlier` and this reading.
    pub fn since(&self, earlier: &GpuCounts) -> GpuCounts {
        GpuCounts {
            lane_steps: self.lane_steps - earlier.lane_steps,
            settle_lane_steps: self.settle_lane_steps - earlier.settle_lane_steps,
            dispatches: self.dispatches - earlier.dispatches,
            buffers_created: self.buffers_created - earlier.buffers_created,
            bind_groups_created: self.bind_groups_created - earlier.bind_groups_created,
            bytes_uploaded: self.bytes_uploaded - earlier.bytes_uploaded,
            bytes_read_back: self.bytes_read_back - earlier.bytes_read_back,
            host_reduce_ns: self.host_reduce_ns - earlier.host_reduce_ns,
            device_ns: self.device_ns - earlier.device_ns,
            timed_submissions: self.timed_submissions - earlier.timed_submissions,
            max_plans_in_flight: self.max_plans_in_flight,
        }
    }

    /// The sum of two readings' work (shards of one job).
    pub fn plus(&self, o: &GpuCounts) -> GpuCounts {
        GpuCounts {
            lane_steps: self.lane_steps + o.lane_steps,
            settle_lane_steps: self.settle_lane_steps + o.settle_lane_steps,
            dispatches: self.dispatches + o.dispatches,
            buffers_created: self.buffers_created + o.buffers_created,
            bind_groups_created: self.bind_groups_created + o.bind_groups_created,
            bytes_uploaded: self.bytes_uploaded + o.bytes_uploaded,
            bytes_read_back: self.bytes_read_back + o.bytes_read_back,
            host_reduce_ns: self.host_reduce_ns + o.host_reduce_ns,
            device_ns: self.device_ns + o.device_ns,
            timed_submissions: self.timed_submissions + o.timed_submissions,
            max_plans_in_flight: self.max_plans_in_flight.max(o.max_plans_in_flight),
        }
    }

    /// Bytes read back per pass-2 lane-step.
    pub fn read_back_per_lane_step(&self) -> f64 {
        self.bytes_read_back as f64 / self.lane_steps.max(1) as f64
    }

    /// Bytes uploaded per pass-2 lane-step.
    pub fn uploaded_per_lane_step(&self) -> f64 {
        self.bytes_uploaded as f64 / self.lane_steps.max(1) as f64
    }

    /// One line for a summary or `trri bench`.
    ///
    /// ```
    /// use trri::engine::counters::GpuCounts;
    /// let c = GpuCounts { lane_steps: 1000, bytes_read_back: 110, dispatches: 3, ..Default::default() };
    /// assert!(c.describe().contains("0.110 B read back and 0.000 B uploaded per lane-step"));
    /// assert!(c.describe().contains("no device time (the adapter has no timestamp queries)"));
    /// let t = GpuCounts { lane_steps: 2_000_000_000, device_ns: 1_000_000_000, timed_submissions: 4, ..c };
    /// assert!(t.describe().contains("1.000 s of device time over 4 submissions (2.00 G lane-steps/s)"));
    /// ```
    pub fn describe(&self) -> String {
        let device = if self.timed_submissions == 0 {
            "no device time (the adapter has no timestamp queries)".to_string()
        } else {
            format!(
                "{:.3} s of device time over {} submissions ({:.2} G lane-steps/s)",
                self.device_ns as f64 * 1e-9,
                self.timed_submissions,
                self.lane_steps as f64 / (self.device_ns.max(1) as f64)
            )
        };
        format!(
            "{:.3e} lane-steps ({:.3e} settling), {:.3} B read back and {:.3} B uploaded per lane-step, {} dispatches, {} buffers and {} bind groups created, {:.3} s of host reduction, {device}, at most {} plans at once",
            self.lane_steps as f64,
            self.settle_lane_steps as f64,
            self.read_back_per_lane_step(),
            self.uploaded_per_lane_step(),
            self.dispatches,
            self.buffers_created,
            self.bind_groups_created,
            self.host_reduce_ns as f64 * 1e-9,
            self.max_plans_in_flight
        )
    }
}

/// The running counters of one GPU context.
#[derive(Debug, Default)]
pub struct GpuCounters {
    lane_steps: AtomicU64,
    settle_lane_steps: AtomicU64,
    dispatches: AtomicU64,
    buffers_created: AtomicU64,
    bind_groups_created: AtomicU64,
    bytes_uploaded: AtomicU64,
    bytes_read_back: AtomicU64,
    host_reduce_ns: AtomicU64,
    device_ns: AtomicU64,
    timed_submissions: AtomicU64,
    plans_in_flight: AtomicU64,
    max_plans_in_flight: AtomicU64,
}

impl GpuCounters {
    pub fn read(&self) -> GpuCounts {
        GpuCounts {
            lane_steps: self.lane_steps.load(Relaxed),
            settle_lane_steps: self.settle_lane_steps.load(Relaxed),
            dispatches: self.dispatches.load(Relaxed),
            buffers_created: self.buffers_created.load(Relaxed),
            bind_groups_created: self.bind_groups_created.load(Relaxed),
            bytes_uploaded: self.bytes_uploaded.load(Relaxed),
            bytes_read_back: self.bytes_read_back.load(Relaxed),
            host_reduce_ns: self.host_reduce_ns.load(Relaxed),
            device_ns: self.device_ns.load(Relaxed),
            timed_submissions: self.timed_submissions.load(Relaxed),
            max_plans_in_flight: self.max_plans_in_flight.load(Relaxed),
        }
    }
    pub fn buffer_created(&self) {
        self.buffers_created.fetch_add(1, Relaxed);
    }
    pub fn bind_group_created(&self) {
        self.bind_groups_created.fetch_add(1, Relaxed);
    }
    pub fn uploaded(&self, bytes: u64) {
        self.bytes_uploaded.fetch_add(bytes, Relaxed);
    }
    pub fn dispatch(&self) {
        self.dispatches.fetch_add(1, Relaxed);
    }
    pub fn read_back(&self, bytes: u64) {
        self.bytes_read_back.fetch_add(bytes, Relaxed);
    }
    pub fn lane_steps(&self, accumulate: u64, settle: u64) {
        self.lane_steps.fetch_add(accumulate, Relaxed);
        self.settle_lane_steps.fetch_add(settle, Relaxed);
    }
    /// A plan's session began (`true`) or ended.
    pub fn plan_in_flight(&self, began: bool) {
        if began {
            let now = self.plans_in_flight.fetch_add(1, Relaxed) + 1;
            self.max_plans_in_flight.fetch_max(now, Relaxed);
        } else {
            self.plans_in_flight.fetch_sub(1, Relaxed);
        }
    }
    pub fn device_time(&self, ns: u64) {
        self.device_ns.fetch_add(ns, Relaxed);
        self.timed_submissions.fetch_add(1, Relaxed);
    }
    pub fn reduced(&self, took: std::time::Duration) {
        self.host_reduce_ns.fetch_add(took.as_nanos() as u64, Relaxed);
    }
}
