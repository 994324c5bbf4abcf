//! Profile preparation (SPEC §4): units, uniform resampling, dropouts,
//! tyre enveloping and lead-in initialisation. All in f64.

pub mod failure;
pub mod limits;
pub mod path;
pub mod prep;
pub mod raw;
pub mod run;
pub mod units;

pub use failure::RunFailure;
pub use limits::Limits;
pub use prep::{
    bridge_dropouts, enveloped_slopes, enveloping_base_samples, extend_kernel_slopes, kernel_slopes, lead_in_slope, median_spacing,
    resample_uniform, Dropouts, LeadIn, SubRun, PLAUSIBLE_ELEVATION_M,
};
pub use raw::{RawRun, Stations};
pub use run::RunProfile;
pub use units::LengthUnit;
