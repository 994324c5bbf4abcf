//! Clean interrupts: SIGINT and SIGTERM set a flag that long work checks at
//! safe points (between groups of runs, fleet slices, engine batches and
//! waves); the job then unwinds through its normal error path, so that every
//! temporary file is removed, and the binary exits 130 (SIGINT) or 143
//! (SIGTERM). A second signal while stopping ends the process at once.

use std::sync::atomic::{AtomicBool, AtomicI32, AtomicPtr, Ordering};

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
        c.downcast_ref::<Interrupted>()
            .or(match c.downcast_ref::<crate::engine::EngineError>() {
                Some(crate::engine::EngineError::Interrupted(i)) => Some(i),
                _ => None,
            })
            .or(match c.downcast_ref::<crate::io::merge::MergeError>() {
                Some(crate::io::merge::MergeError::Interrupted(i)) => Some(i),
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

/// Whether a signal ends the process at once (commands that never poll the flag).
static AT_ONCE: AtomicBool = AtomicBool::new(false);
/// The temporary files being written, as leaked C strings (null: a free
/// slot), removed by a signal that ends the process.
static TEMP_FILES: [AtomicPtr<libc::c_char>; 4] = [const { AtomicPtr::new(std::ptr::null_mut()) }; 4];

/// For commands that do not poll [`check`] (the analysis commands, import,
/// info): the first SIGINT/SIGTERM removes the temporary files being written
/// (see [`TempFileGuard`]) and exits 130/143 at once.
pub fn stop_at_once() {
    AT_ONCE.store(true, Ordering::SeqCst);
}

/// Registers a temporary file for removal should a signal end the process
/// while it is written; dropping the guard forgets it. (Four at a time; a
/// fifth is not registered, and is then left behind by a signal.)
pub struct TempFileGuard(Option<usize>);

impl TempFileGuard {
    pub fn new(path: &std::path::Path) -> Self {
        use std::os::unix::ffi::OsStrExt;
        let c = std::ffi::CString::new(path.as_os_str().as_bytes()).unwrap_or_default().into_raw();
        for (k, slot) in TEMP_FILES.iter().enumerate() {
            if slot.compare_exchange(std::ptr::null_mut(), c, Ordering::SeqCst, Ordering::SeqCst).is_ok() {
                return TempFileGuard(Some(k));
            }
        }
        // SAFETY: `c` came from CString::into_raw and was stored nowhere.
        drop(unsafe { std::ffi::CString::from_raw(c) });
        TempFileGuard(None)
    }
}

impl Drop for TempFileGuard {
    fn drop(&mut self) {
        if let Some(k) = self.0 {
            let old = TEMP_FILES[k].swap(std::ptr::null_mut(), Ordering::SeqCst);
            if !old.is_null() {
                // SAFETY: every pointer stored here came from CString::into_raw.
                drop(unsafe { std::ffi::CString::from_raw(old) });
            }
        }
    }
}

extern "C" fn on_signal(signal: libc::c_int) {
    // Only async-signal-safe work here: atomics, `unlink` and `_exit`.
    if AT_ONCE.load(Ordering::SeqCst) {
        for slot in &TEMP_FILES {
            let tmp = slot.load(Ordering::SeqCst);
            if !tmp.is_null() {
                unsafe { libc::unlink(tmp) };
            }
        }
        let msg: &[u8] = if signal == libc::SIGINT { b"trri: interrupted by SIGINT\n" } else { b"trri: interrupted by SIGTERM\n" };
        unsafe {
            libc::write(2, msg.as_ptr().cast(), msg.len());
            libc::_exit(128 + signal)
        };
    }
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
