//! Integration tests: one target, a module per concern.

mod common;
mod indices;
mod kernel;
mod model;
mod real_profiles;
