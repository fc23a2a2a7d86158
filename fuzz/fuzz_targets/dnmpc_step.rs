//! cargo-fuzz entry for the `dnmpc_step` body (fuzz/src/lib.rs says what it checks).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmpc_fuzz::dnmpc_step(data));
