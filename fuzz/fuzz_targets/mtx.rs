//! Fuzz target: the Matrix Market reader on arbitrary bytes must return, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::mtx;

fuzz_target!(|data: &[u8]| {
    let _ = mtx::parse(data);
});
