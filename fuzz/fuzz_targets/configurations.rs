#![no_main]
//! Fuzz target `configurations`: see `hitter_tests::fuzz_bodies::configurations`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hitter_tests::fuzz_bodies::configurations(data));
