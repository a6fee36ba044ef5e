// Shared by every compute kernel (composed in front of each kernel's file by the
// shaders crate's lib.rs): the one workgroup size, which the Rust dispatch code reads as
// sinew_shaders::WORKGROUP_SIZE (a test checks every entry point against it).

const WORKGROUP_SIZE: u32 = 64u;
