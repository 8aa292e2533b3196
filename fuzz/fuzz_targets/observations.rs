#![no_main]
//! Fuzz target `observations`: see `hitter_tests::fuzz_bodies::observations`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hitter_tests::fuzz_bodies::observations(data));
