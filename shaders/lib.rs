//! # sinew-shaders
//!
//! The WGSL kernels of Sinew, one per file beside this `lib.rs`, as `&str` constants. The
//! solver (`sinew-solver`'s `gpu` module) builds its compute pipelines from them, and the
//! app (`sinew-app`) its render pipelines; each compute kernel has a CPU twin in the
//! solver that the tests compare it with.
//!
//! Keeping the sources in a crate of their own lets every crate that uses them package
//! and build from its `.crate` alone: no `include_str!` reaches outside a package.
//!
//! ```
//! // Every kernel parses and validates (naga does the same in the test suites).
//! for (name, source) in sinew_shaders::ALL {
//!     assert!(name.ends_with(".wgsl"));
//!     assert!(source.contains("fn "), "{name} has a function");
//! }
//! assert!(sinew_shaders::SKIN_LBS.contains("@compute"));
//! ```

#![warn(missing_docs)]
#![no_std]

/// Applies one affine transform to every point (`transform_points.wgsl`).
pub const TRANSFORM_POINTS: &str = include_str!("transform_points.wgsl");
/// Linear blend skinning of positions and normals (`skin_lbs.wgsl`).
pub const SKIN_LBS: &str = include_str!("skin_lbs.wgsl");
/// Dual quaternion skinning with the two-phase handling of scale (`skin_dqs.wgsl`).
pub const SKIN_DQS: &str = include_str!("skin_dqs.wgsl");
/// Blendshapes (morph targets) with sparse deltas (`blendshape.wgsl`).
pub const BLENDSHAPE: &str = include_str!("blendshape.wgsl");
/// One symplectic Euler step of a mass-spring system (`springs_explicit.wgsl`).
pub const SPRINGS_EXPLICIT: &str = include_str!("springs_explicit.wgsl");
/// One XPBD substep of distance constraints over graph colours (`xpbd_cloth.wgsl`).
pub const XPBD_CLOTH: &str = include_str!("xpbd_cloth.wgsl");
/// Particle positions to drawable vertices with normals (`particle_surface.wgsl`).
pub const PARTICLE_SURFACE: &str = include_str!("particle_surface.wgsl");
/// The app viewport's lit mesh and wireframe (`render_mesh.wgsl`).
pub const RENDER_MESH: &str = include_str!("render_mesh.wgsl");
/// The app viewport's overlays: lines, points and scalar-coloured surfaces (`overlay.wgsl`).
pub const OVERLAY: &str = include_str!("overlay.wgsl");

/// Every kernel, by file name, for validation and for tools that list them.
pub const ALL: &[(&str, &str)] = &[
    ("transform_points.wgsl", TRANSFORM_POINTS),
    ("skin_lbs.wgsl", SKIN_LBS),
    ("skin_dqs.wgsl", SKIN_DQS),
    ("blendshape.wgsl", BLENDSHAPE),
    ("springs_explicit.wgsl", SPRINGS_EXPLICIT),
    ("xpbd_cloth.wgsl", XPBD_CLOTH),
    ("particle_surface.wgsl", PARTICLE_SURFACE),
    ("render_mesh.wgsl", RENDER_MESH),
    ("overlay.wgsl", OVERLAY),
];
