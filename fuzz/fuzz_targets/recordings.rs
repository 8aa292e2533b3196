#![no_main]
//! Fuzz target `recordings`: see `hitter_tests::fuzz_bodies::recordings`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hitter_tests::fuzz_bodies::recordings(data));
