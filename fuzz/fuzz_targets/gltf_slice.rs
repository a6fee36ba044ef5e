//! Fuzz target: the glTF/GLB slice reader on arbitrary bytes must return, never panic,
//! with and without node transforms.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sinew_geometry::io::gltf::{self, GltfReadOptions};

fuzz_target!(|data: &[u8]| {
    for apply_node_transforms in [true, false] {
        let _ = gltf::parse(
            data,
            &GltfReadOptions {
                apply_node_transforms,
            },
        );
    }
});
