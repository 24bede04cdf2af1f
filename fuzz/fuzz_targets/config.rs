//! `momastage_fuzz_checks::check_config` on every input; the property is documented there.

#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| momastage_fuzz_checks::check_config(data));
