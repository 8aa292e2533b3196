#![no_main]
//! Fuzz target `natnet_frame`: see `hitter_tests::fuzz_bodies::natnet_frame`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hitter_tests::fuzz_bodies::natnet_frame(data));
