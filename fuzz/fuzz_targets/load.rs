//! cargo-fuzz target `load`: see [`sinew_fuzz::load`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| sinew_fuzz::load(data));
