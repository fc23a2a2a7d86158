//! cargo-fuzz entry for the `config` body (fuzz/src/lib.rs says what it checks).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| swarmpc_fuzz::config(data));
