//! Integration tests: one target, a module per concern.

mod common;
mod kernel;
mod model;
