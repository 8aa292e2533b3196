#![no_main]
//! Fuzz target `urdf`: see `hitter_tests::fuzz_bodies::urdf`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hitter_tests::fuzz_bodies::urdf(data));
