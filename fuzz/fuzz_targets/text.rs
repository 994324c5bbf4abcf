#![no_main]
//! Fuzz target: see `trri::fuzz::text`.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Decoder panics that trri turns into errors must not abort the fuzzer.
    trri::io::guard::install_panic_hook();
    trri::fuzz::text(data);
});
