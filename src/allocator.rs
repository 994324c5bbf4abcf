//! How the process's allocator treats freed memory. A job allocates and
//! frees buffers of a few MB all the time (decoded pages, a group's paths,
//! the writer's column buffers); glibc's default hands such blocks back to
//! the kernel on free (`mmap` above a threshold, heap trimming), so every
//! group touched fresh pages again: page faults were a quarter of the CPU
//! time of a fleet-only spectral job (issue 24, docs/performance.md).

/// Keeps freed blocks below 32 MB (glibc's largest `M_MMAP_THRESHOLD`)
/// in the process for reuse, and its heaps untrimmed up to 256 MB. The
/// resident size stays near the job's peak instead of rising and falling
/// with each group; the peak grows by what the heaps keep unused (0.01–0.02
/// GB on the season and the fleet-only jobs). A no-op where the C library
/// is not glibc.
///
/// Tried and not kept (issue 24, docs/performance.md): one heap for all
/// threads (`M_ARENA_MAX` 1: the fleet-only job 4 % faster, the season 6–8 %
/// slower on the one heap's lock), and that heap in transparent huge pages
/// (the fleet-only job's page faults 37 000 → 1 500 and its median time
/// −14 %, but on the virtual machine we measure on one run in four or five
/// zeroed huge pages its host had not backed yet, 0.1–0.4 s of kernel time,
/// so that its mean time was no better, and the season was 13 % slower).
///
/// Call it once, at the start of `main`, before threads allocate.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets allocator parameters; both values are within glibc's documented ranges.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
            libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
        }
    }
}
