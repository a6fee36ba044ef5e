//! Fuzz target: the TetGen reader on arbitrary bytes must return, never panic. The input
//! is split at its first NUL byte into a `.node` and an `.ele` file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::tetgen;

fuzz_target!(|data: &[u8]| {
    match data.iter().position(|&b| b == 0) {
        Some(at) => {
            let _ = tetgen::parse(&data[..at], &data[at + 1..]);
        }
        None => {
            let _ = tetgen::parse_node(data);
        }
    }
});
