//! Fuzz target: the Medit .mesh reader on arbitrary bytes must return, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::medit;

fuzz_target!(|data: &[u8]| {
    let _ = medit::parse(data);
});
