//! Fuzz target: the OFF reader on arbitrary bytes must return, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::off;

fuzz_target!(|data: &[u8]| {
    let _ = off::parse(data);
});
