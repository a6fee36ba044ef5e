//! Fuzz target: the TGF skeleton reader on arbitrary bytes must return, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::tgf;

fuzz_target!(|data: &[u8]| {
    let _ = tgf::parse(data);
});
