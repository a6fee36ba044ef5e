//! Fuzz target: the OBJ reader on arbitrary bytes must return, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::obj;

fuzz_target!(|data: &[u8]| {
    let _ = obj::parse(data);
});
