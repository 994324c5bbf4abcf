//! Which SIMD build of the CPU twins runs: AVX-512 (16 lanes, one vector),
//! AVX2+FMA (16 lanes as two 8-wide halves that hide the FMA latency) or
//! portable (8 lanes, no fused multiply-add), chosen at run time.

/// Lanes of the AVX-512 build: one 16-wide vector per operation (32 lanes as
/// two vectors measured 35 % slower: register spills).
pub const AVX512_LANES: usize = 16;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    Avx512,
    Avx2,
    Portable,
}

impl Isa {
    /// Lanes per batch of this build.
    pub fn lanes(self) -> usize {
        match self {
            Isa::Avx512 => AVX512_LANES,
            Isa::Avx2 => 16,
            Isa::Portable => 8,
        }
    }

    fn rank(self) -> u8 {
        match self {
            Isa::Portable => 0,
            Isa::Avx2 => 1,
            Isa::Avx512 => 2,
        }
    }

    /// The weaker of this and what the CPU has (never dispatch beyond the CPU).
    pub fn supported(self) -> Isa {
        let cpu = detect();
        if self.rank() <= cpu.rank() {
            self
        } else {
            cpu
        }
    }
}

/// The environment variable that forces a kernel build, for benchmarks and
/// tests: `portable`, `avx2` or `avx512`.
pub const ISA_ENV: &str = "TRRI_ISA";

impl Isa {
    /// The name [`ISA_ENV`] gives this build.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Portable => "portable",
        }
    }
}

/// The build that [`ISA_ENV`]'s `value` asks for on a CPU whose best is
/// `cpu`: an error names what is wrong and what to set instead (a value
/// that names no build, or a build this CPU cannot run), never a silent
/// fallback to another build.
///
/// ```
/// use trri::kernel::isa::{parse_request, Isa};
/// assert_eq!(parse_request("avx2", Isa::Avx512), Ok(Isa::Avx2));
/// assert_eq!(parse_request("Portable", Isa::Avx2), Ok(Isa::Portable));
/// assert!(parse_request("avx512", Isa::Avx2).unwrap_err().contains("cannot run"));
/// assert!(parse_request("avx-2", Isa::Avx2).unwrap_err().contains("portable, avx2 or avx512"));
/// ```
pub fn parse_request(value: &str, cpu: Isa) -> Result<Isa, String> {
    let wanted =
        [Isa::Portable, Isa::Avx2, Isa::Avx512].into_iter().find(|i| i.name().eq_ignore_ascii_case(value.trim())).ok_or_else(|| {
            format!(
                "{ISA_ENV}={value:?} names no kernel build: set portable, avx2 or avx512, or unset it for this CPU's best ({})",
                cpu.name()
            )
        })?;
    if wanted.rank() > cpu.rank() {
        return Err(format!(
            "{ISA_ENV}={value} asks for a kernel build this CPU cannot run (its best is {}): set {} or lower, or unset it",
            cpu.name(),
            cpu.name()
        ));
    }
    Ok(wanted)
}

/// The build [`ISA_ENV`] asks for on this CPU: `Ok(None)` where it is unset
/// or empty. The build is fixed at the kernel's first use in a process: a
/// request made after that for another build (a later job of the Python
/// binding) is refused, not ignored.
pub fn requested() -> Result<Option<Isa>, String> {
    let wanted = match std::env::var_os(ISA_ENV) {
        None => None,
        Some(v) if v.is_empty() => None,
        Some(v) => match v.to_str() {
            Some(v) => Some(parse_request(v, detect())?),
            None => return Err(format!("{ISA_ENV} is not UTF-8: set portable, avx2 or avx512, or unset it")),
        },
    };
    match (ISA.get(), wanted) {
        (Some(&running), Some(w)) if w != running => Err(format!(
            "{ISA_ENV}={} asks for another kernel build than this process already runs ({}); a process keeps the build it started with",
            w.name(),
            running.name()
        )),
        _ => Ok(wanted),
    }
}

/// The build the kernel dispatches to, fixed at its first use.
static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();

/// The instruction set the kernel dispatches to: this CPU's best, or the
/// build [`ISA_ENV`] asks for. The CLI and [`crate::job::run_job`] refuse a
/// request [`requested`] finds wrong before anything runs, so the fallback
/// to the CPU's best here serves only code that never asked.
pub fn isa() -> Isa {
    *ISA.get_or_init(|| requested().ok().flatten().unwrap_or_else(detect))
}

/// Lanes per batch of the build chosen for this CPU.
pub fn lanes_per_batch() -> usize {
    isa().lanes()
}

fn detect() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma") {
            return Isa::Avx512;
        }
        if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            return Isa::Avx2;
        }
    }
    Isa::Portable
}

/// Whether the interval indices' loops run their AVX2 build: where the
/// kernel dispatches to AVX2 or AVX-512 (so `TRRI_ISA=portable` keeps the
/// baseline build for both).
pub fn vector_loops() -> bool {
    isa() != Isa::Portable
}

/// Defines a function twice, as written and compiled for AVX2, calling the
/// AVX2 build where [`vector_loops`] says so: for loops over samples written
/// as independent per-lane sums, which the compiler packs into one vector per
/// sum (two SSE2 vectors per 4-lane sum on the baseline x86-64 build). Only
/// AVX2 is enabled, not FMA, and no sum is reordered, so both builds give the
/// same bits. (A closure passed to a `#[target_feature]` function is called,
/// not inlined, and stays on the baseline build.)
macro_rules! vectorised_fn {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn body($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            if $crate::kernel::isa::vector_loops() {
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                // SAFETY: `vector_loops` holds only where the CPU reports AVX2.
                return unsafe { avx2($($arg),*) };
            }
            body($($arg),*)
        }
    };
}
pub(crate) use vectorised_fn;
