#![no_main]
//! Fuzz target `mcap`: see `hitter_tests::fuzz_bodies::mcap`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hitter_tests::fuzz_bodies::mcap(data));
