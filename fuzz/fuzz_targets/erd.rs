#![no_main]
//! Fuzz target: see `trri::fuzz::erd`.
#[macro_use]
#[path = "common.rs"]
mod common;
fuzz_target_of!(erd);
