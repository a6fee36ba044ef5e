//! Fuzz target: the DMAT reader on arbitrary bytes must return, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::dmat;

fuzz_target!(|data: &[u8]| {
    let _ = dmat::parse(data);
});
