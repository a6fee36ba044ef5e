//! Fuzz target: the STL reader (exact and tolerant welding) on arbitrary bytes must
//! return, never panic; what it accepts must keep its triangles through the ASCII writer.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::stl;

fuzz_target!(|data: &[u8]| {
    let _ = stl::parse_with(
        data,
        &stl::StlReadOptions {
            weld_tolerance: 1e-3,
        },
    );
    if let Ok(mesh) = stl::parse(data) {
        let mut out = Vec::new();
        stl::write(&mut out, &mesh, stl::StlEncoding::Ascii).expect("writing to memory succeeds");
        let back = stl::parse(&out).expect("the writer's output parses");
        assert_eq!(back.triangle_count(), mesh.triangle_count());
    }
});
