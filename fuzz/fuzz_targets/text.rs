#![no_main]
//! Fuzz target: see `trri::fuzz::text`.
use libfuzzer_sys::fuzz_target;

#[path = "alloc_limit.rs"]
mod alloc_limit;

#[global_allocator]
static ALLOC: alloc_limit::LimitAlloc = alloc_limit::LimitAlloc;

fuzz_target!(|data: &[u8]| {
    // Decoder panics that trri turns into errors must not abort the fuzzer.
    trri::io::guard::install_panic_hook();
    trri::fuzz::text(data);
});
