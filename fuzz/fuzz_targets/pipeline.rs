//! cargo-fuzz target `pipeline`: see [`sinew_fuzz::pipeline`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| sinew_fuzz::pipeline(data));
