//! Clean interrupts: SIGINT and SIGTERM set a flag that long work checks at
//! safe points (between groups of runs, fleet slices, engine batches and
//! waves); the job then unwinds through its normal error path, so that every
//! temporary file is removed, and the binary exits 130 (SIGINT) or 143
//! (SIGTERM). A second signal while stopping ends the process at once.

use std::sync::atomic::{AtomicI32, Ordering};

use thiserror::Error;

/// The signal that asked the job to stop (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// The job was stopped by a signal.
#[derive(Debug, Error)]
#[error("interrupted by {}; no result written", signal_name(*.signal))]
pub struct Interrupted {
    pub signal: i32,
}

impl Interrupted {
    /// The conventional exit status of a process stopped by this signal: 128 + its number.
    pub fn exit_code(&self) -> u8 {
        (128 + self.signal).clamp(0, 255) as u8
    }
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        _ => "a signal",
    }
}

/// `Err` once a stop was asked for.
pub fn check() -> Result<(), Interrupted> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => Ok(()),
        signal => Err(Interrupted { signal }),
    }
}

/// The stop request behind an error, if that is what ended the work.
pub fn find(e: &anyhow::Error) -> Option<&Interrupted> {
    e.chain().find_map(|c| {
        c.downcast_ref::<Interrupted>().or(match c.downcast_ref::<crate::engine::EngineError>() {
            Some(crate::engine::EngineError::Interrupted(i)) => Some(i),
            _ => None,
        })
    })
}

/// Asks running work to stop, as a signal would (tests, embedding code).
pub fn request(signal: i32) {
    SIGNAL.store(signal, Ordering::Relaxed);
}

/// Forgets a stop request, before a new job in the same process (the Python
/// binding, after a KeyboardInterrupt stopped the previous one).
pub fn clear() {
    SIGNAL.store(0, Ordering::Relaxed);
}

extern "C" fn on_signal(signal: libc::c_int) {
    // Only async-signal-safe work here: an atomic swap, and `_exit` on a second signal.
    if SIGNAL.swap(signal, Ordering::Relaxed) != 0 {
        unsafe { libc::_exit(128 + signal) };
    }
}

/// Installs the SIGINT and SIGTERM handlers (the binary calls this once).
pub fn install_handlers() {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: `on_signal` only touches an atomic and calls `_exit`, both async-signal-safe.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut action.sa_mask);
            // Restart interrupted system calls: the flag is polled, never waited on.
            action.sa_flags = libc::SA_RESTART;
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}
