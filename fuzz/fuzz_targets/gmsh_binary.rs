//! Fuzz target: the Gmsh reader on binary `.msh` bodies. The first byte picks the version
//! (2.2 or 4.1) and the byte order of a valid binary header that is put before the rest;
//! the raw bytes are parsed too. No input may panic, and whatever parses must come back
//! unchanged through the binary 4.1 and 2.2 writers.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::gmsh;

fuzz_target!(|data: &[u8]| {
    let _ = gmsh::parse(data);
    let Some((&mode, body)) = data.split_first() else {
        return;
    };
    let mut input = b"$MeshFormat\n".to_vec();
    input.extend_from_slice(match mode & 3 {
        0 | 1 => b"2.2 1 8\n".as_slice(),
        2 => b"4.1 1 8\n",
        _ => b"4.1 1 4\n",
    });
    let one: [u8; 4] = if mode & 4 == 0 {
        1i32.to_le_bytes()
    } else {
        1i32.to_be_bytes()
    };
    input.extend_from_slice(&one);
    input.extend_from_slice(b"\n$EndMeshFormat\n");
    input.extend_from_slice(body);
    if let Ok(mesh) = gmsh::parse(&input) {
        for version in [gmsh::WriteVersion::V41, gmsh::WriteVersion::V22] {
            let mut out = Vec::new();
            let options = gmsh::WriteOptions {
                version,
                binary: true,
            };
            gmsh::write(&mut out, &mesh, &options).expect("writing to memory succeeds");
            let back = gmsh::parse(&out).expect("the writer's output parses");
            assert_eq!(back, mesh, "{version:?} round trip");
        }
    }
});
