//! Integration tests: one target, a module per concern.

mod cli;
mod common;
mod indices;
mod kernel;
mod model;
mod real_profiles;
