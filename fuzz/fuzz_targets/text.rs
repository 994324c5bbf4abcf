#![no_main]
//! Fuzz target: see `trri::fuzz::text`.
#[macro_use]
#[path = "common.rs"]
mod common;
fuzz_target_of!(text);
