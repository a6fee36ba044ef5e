//! Fuzz target: the Gmsh .msh reader on arbitrary bytes must return, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::gmsh;

fuzz_target!(|data: &[u8]| {
    let _ = gmsh::parse(data);
});
