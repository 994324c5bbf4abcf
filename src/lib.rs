//! TRRI engine: Truck Response to Roughness Index, IRI and ride/load indices
//! for measured road profiles (see SPEC.md and README.md).

/// Writes a diagnostic to stderr, dropping it where stderr is closed or full
/// (`2>&1 | head -1`, `2>/dev/full`): a message that cannot be shown never
/// stops a job or changes its exit code (`eprintln!` would panic).
#[macro_export]
macro_rules! diag {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stderr(), $($t)*);
    }};
}

/// [`diag!`] with a newline.
#[macro_export]
macro_rules! diagln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

pub mod allocator;
pub mod analysis;
pub mod cli;
pub mod dev;
pub mod engine;
pub mod fleet;
pub mod indices;
pub mod interrupt;
pub mod io;
pub mod job;
pub mod kernel;
pub mod model;
pub mod profile;
pub mod shard;
pub mod spectral;
pub mod synth;
pub mod usage;
