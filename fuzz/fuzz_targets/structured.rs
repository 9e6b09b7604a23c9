//! cargo-fuzz target `structured`: see [`sinew_fuzz::structured`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| sinew_fuzz::structured(data));
