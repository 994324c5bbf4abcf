//! The vehicle recursion over slope series: the f32 lane kernel (SIMD across
//! lanes, runtime CPU-feature dispatch), the f64 scalar reference, and the
//! chunked two-pass integration of SPEC §7.

pub mod chunked;
pub mod lane;
pub mod reference;
pub mod sums;
mod transpose;

pub use chunked::{integrate_series, Variant, DEFAULT_CHUNK};
pub use lane::{LaneCoeffs, Segment, NO_SLOT};
pub use sums::Sums;
