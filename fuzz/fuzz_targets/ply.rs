//! Fuzz target: the PLY reader on arbitrary bytes must return, never panic; whatever it
//! accepts must come back unchanged through the writer in every encoding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::ply;

fuzz_target!(|data: &[u8]| {
    if let Ok(mesh) = ply::parse(data) {
        for encoding in [
            ply::PlyEncoding::Ascii,
            ply::PlyEncoding::BinaryLittleEndian,
            ply::PlyEncoding::BinaryBigEndian,
        ] {
            let mut out = Vec::new();
            ply::write(&mut out, &mesh, encoding).expect("writing to memory succeeds");
            let back = ply::parse(&out).expect("the writer's output parses");
            assert_eq!(back, mesh, "{encoding:?} round trip");
        }
    }
});
