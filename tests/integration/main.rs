//! Integration tests: one target, a module per concern.
// Tests report what they measured and skipped on stdout/stderr.
#![allow(clippy::print_stdout, clippy::print_stderr)]

mod analysis;
mod cli;
mod comfort;
mod common;
mod dataset;
mod decoding;
mod edges;
mod fuzz_corpus;
mod indices;
mod kernel;
mod localized;
mod location;
mod model;
mod real_profiles;
mod result_columns;
mod road_spectrum;
mod robustness;
mod season;
mod selection;
mod shards;
mod spectral;
