#![no_main]
//! Fuzz target `onnx`: see `hitter_tests::fuzz_bodies::onnx`.

libfuzzer_sys::fuzz_target!(|data: &[u8]| hitter_tests::fuzz_bodies::onnx(data));
