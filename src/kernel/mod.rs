//! The vehicle recursion over slope series: the per-step arithmetic, the
//! kernel stages (`settle`, `accumulate`, `reduce_blocks`) and the spectral
//! method's response stage (the Rust twins of `shaders/*.wgsl`), the memory
//! layout they share with the shaders, and the f64 scalar reference.

pub mod accumulate;
pub mod isa;
pub mod lane_step;
pub mod layout;
pub mod reduce_blocks;
pub mod settle;
pub mod spectral_response;
mod transpose;
