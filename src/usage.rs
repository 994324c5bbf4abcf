//! CPU time of this thread and of the process (Linux clocks), so that a job
//! can say what share of its computer time went to writing: on a machine
//! whose cores the computation keeps busy, the writer's wall-clock busy time
//! also counts the time it waited for a core.

fn clock_seconds(clock: libc::clockid_t) -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `t` is a valid timespec for the call to fill.
    if unsafe { libc::clock_gettime(clock, &mut t) } != 0 {
        return 0.0;
    }
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// CPU time this thread has used [s].
///
/// ```
/// let a = trri::usage::thread_cpu_seconds();
/// let mut x = 0u64;
/// for i in 0..5_000_000u64 { x = x.wrapping_mul(31).wrapping_add(i); }
/// assert!(x != 1 && trri::usage::thread_cpu_seconds() > a);
/// ```
pub fn thread_cpu_seconds() -> f64 {
    clock_seconds(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// CPU time every thread of the process has used [s].
pub fn process_cpu_seconds() -> f64 {
    clock_seconds(libc::CLOCK_PROCESS_CPUTIME_ID)
}
