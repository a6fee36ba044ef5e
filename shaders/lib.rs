//! # sinew-shaders
//!
//! The WGSL kernels of Sinew, one per file beside this `lib.rs`, as `&str` constants. The
//! solver (`sinew-solver`'s `gpu` module) builds its compute pipelines from them, and the
//! app (`sinew-app`) its render pipelines; each compute kernel has a CPU twin in the
//! solver that the tests compare it with.
//!
//! What kernels share lives in `shared/`: `shared/common.wgsl` (the one
//! [`WORKGROUP_SIZE`]) in front of every compute kernel, and `shared/springs.wgsl` (the
//! spring and distance-constraint models) in front of the mass-spring kernels. WGSL has
//! no include, so each constant here is the concatenation of the shared files and the
//! kernel's own file, made at compile time; a kernel file on its own may not validate.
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

/// Invocations per workgroup of every compute kernel: the `WORKGROUP_SIZE` of
/// `shared/common.wgsl`, which every entry point declares as `@workgroup_size(WORKGROUP_SIZE)`
/// (the test suites check each entry point of [`ALL`] against this constant).
pub const WORKGROUP_SIZE: u32 = 64;

/// The constants every compute kernel shares (`shared/common.wgsl`).
pub const SHARED_COMMON: &str = include_str!("shared/common.wgsl");
/// The spring and constraint models the mass-spring kernels share (`shared/springs.wgsl`).
pub const SHARED_SPRINGS: &str = include_str!("shared/springs.wgsl");

/// A compute kernel's source: the shared modules it uses, then its own file (WGSL has no
/// include; the concatenation happens at compile time, so the result is a `&'static str`).
macro_rules! compose {
    ($($file:literal),+) => {
        concat!($(include_str!($file)),+)
    };
}

/// Applies one affine transform to every point (`transform_points.wgsl`).
pub const TRANSFORM_POINTS: &str = compose!("shared/common.wgsl", "transform_points.wgsl");
/// Linear blend skinning of positions and normals (`skin_lbs.wgsl`).
pub const SKIN_LBS: &str = compose!("shared/common.wgsl", "skin_lbs.wgsl");
/// Dual quaternion skinning with the two-phase handling of scale (`skin_dqs.wgsl`).
pub const SKIN_DQS: &str = compose!("shared/common.wgsl", "skin_dqs.wgsl");
/// Blendshapes (morph targets) with sparse deltas (`blendshape.wgsl`).
pub const BLENDSHAPE: &str = compose!("shared/common.wgsl", "blendshape.wgsl");
/// One symplectic Euler step of a mass-spring system (`springs_explicit.wgsl`, with the
/// spring model of `shared/springs.wgsl`).
pub const SPRINGS_EXPLICIT: &str = compose!(
    "shared/common.wgsl",
    "shared/springs.wgsl",
    "springs_explicit.wgsl"
);
/// One XPBD substep of distance constraints over graph colours (`xpbd_cloth.wgsl`, with
/// the constraint model of `shared/springs.wgsl`).
pub const XPBD_CLOTH: &str = compose!(
    "shared/common.wgsl",
    "shared/springs.wgsl",
    "xpbd_cloth.wgsl"
);
/// Particle positions to drawable vertices with normals (`particle_surface.wgsl`).
pub const PARTICLE_SURFACE: &str = compose!("shared/common.wgsl", "particle_surface.wgsl");
/// The app viewport's lit mesh and wireframe (`render_mesh.wgsl`; no compute entry point,
/// nothing shared).
pub const RENDER_MESH: &str = include_str!("render_mesh.wgsl");
/// The app viewport's overlays: lines, points and scalar-coloured surfaces (`overlay.wgsl`).
pub const OVERLAY: &str = include_str!("overlay.wgsl");

/// Every kernel as it is compiled (composed with the shared modules it uses), by its own
/// file name, for validation and for tools that list them.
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

/// The shared modules, by their path under the crate, each valid WGSL on its own.
pub const SHARED: &[(&str, &str)] = &[
    ("shared/common.wgsl", SHARED_COMMON),
    ("shared/springs.wgsl", SHARED_SPRINGS),
];
