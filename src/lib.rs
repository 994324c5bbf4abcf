//! TRRI engine: Truck Response to Roughness Index, IRI and ride/load indices
//! for measured road profiles (see SPEC.md and README.md).

pub mod analysis;
pub mod bench;
pub mod cli;
pub mod engine;
pub mod fleet;
pub mod fuzz;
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
