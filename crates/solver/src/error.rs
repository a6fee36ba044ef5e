//! The error type of `sinew-solver`.

/// Errors from the solvers.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A matrix that must be symmetric positive definite is not: the Cholesky
    /// factorization met a non-positive pivot.
    #[error("matrix is not positive definite (non-positive pivot at elimination step {pivot})")]
    NotPositiveDefinite {
        /// Index of the failing pivot in the (fill-reducing) elimination order.
        pivot: usize,
    },
    /// A matrix or vector has the wrong shape.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Actual size.
        got: usize,
    },
    /// A new matrix does not have the sparsity pattern the factorization was built for.
    #[error("sparsity pattern differs from the one the factorization was analysed for")]
    PatternMismatch,
    /// A value is NaN or infinite.
    #[error("non-finite value in {what} at index {index}")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Where.
        index: usize,
    },
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}`: {message}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// A connected part of the problem has nothing that fixes it (a mesh component with
    /// no handle): the system is singular there.
    #[error(
        "the connected component containing vertex {vertex} has no fixed vertex (handle); the system is singular there"
    )]
    Unconstrained {
        /// A vertex of the unconstrained component.
        vertex: usize,
    },
    /// The underlying linear-algebra library failed (out of memory, index overflow).
    #[error("linear algebra: {0}")]
    LinearAlgebra(String),
    /// No GPU adapter was found (or the one found lacks compute shaders).
    #[error("no suitable GPU adapter: {0}")]
    NoAdapter(String),
    /// The GPU device failed (device lost, mapping failed, validation error).
    #[error("GPU: {0}")]
    Gpu(String),
    /// An error from `sinew-geometry` (mesh validation, operators).
    #[error(transparent)]
    Geometry(#[from] sinew_geometry::Error),

    // ---- fem (hyperelastic FEM: materials, tetrahedra, Newton, L-BFGS) ----
    /// An unknown material model name.
    #[error(
        "unknown material model `{name}` in `{field}`; expected linear, fixed-corotated, stvk, neo-hookean, stable-neo-hookean or stable-neo-hookean-simple"
    )]
    UnknownMaterial {
        /// The field that held the name.
        field: &'static str,
        /// The name given.
        name: String,
    },
    /// A joint map names a joint that the skeleton does not have.
    #[error("the joint map names {side} joint {name:?}, which the {side} skeleton does not have")]
    UnknownJoint {
        /// "source" or "target".
        side: &'static str,
        /// The name.
        name: String,
    },

    /// Foot locking needs two legs the skeleton does not have.
    #[error("foot lock needs two legs (hip, knee and ankle each): {reason}")]
    NoLegs {
        /// What is missing.
        reason: String,
    },

    /// Retargeting found nothing to carry over.
    #[error("no joint of the target maps to a joint of the source: {reason}")]
    NoMappedJoints {
        /// Why, and what to do.
        reason: String,
    },

    /// A tetrahedron is inverted in the rest shape.
    #[error("tetrahedron {element} is inverted in the rest shape (signed volume {volume})")]
    InvertedRestElement {
        /// The element's index.
        element: usize,
        /// Its signed rest volume.
        volume: f64,
    },
    /// A tetrahedron has (numerically) zero volume in the rest shape.
    #[error("tetrahedron {element} has zero volume in the rest shape (signed volume {volume})")]
    DegenerateRestElement {
        /// The element's index.
        element: usize,
        /// Its signed rest volume.
        volume: f64,
    },
    /// The material is undefined at an element's deformation (Neo-Hookean with `J <= 0`).
    #[error("tetrahedron {element} is inverted (det F = {det}); the material is undefined there")]
    InvertedElement {
        /// The element's index.
        element: usize,
        /// `det F` of the element.
        det: f64,
    },
    /// No feasible path to the Dirichlet targets: the load (the prescribed displacement
    /// of the fixed nodes) was ramped in steps whose increment was halved down to its
    /// limit, and the next step still inverts `element`, where the material is undefined
    /// (Neo-Hookean with `det F <= 0`). `fraction` is the part of the prescribed
    /// displacement reached (the last accepted load step, in `[0, 1)`).
    #[error(
        "no feasible path to the prescribed positions: tetrahedron {element} inverts (det F = {det}) beyond {fraction} of the prescribed displacement"
    )]
    InfeasibleLoad {
        /// The element that blocks the next load step: the smallest `det F` among the
        /// elements where the material is undefined at that step's start.
        element: usize,
        /// Its `det F` in the rejected step.
        det: f64,
        /// Fraction of the prescribed displacement reached.
        fraction: f64,
    },
    /// A solver produced a non-finite state (it is reported rather than returned).
    #[error("the {what} became non-finite at node {node}")]
    NonFiniteState {
        /// Which quantity (positions, velocities, gradient).
        what: &'static str,
        /// The first offending node.
        node: usize,
    },

    // ---- solver::sim (mass-spring systems and cloth) ----
    /// An explicit integrator blew up: the state became non-finite or its energy grew past
    /// the blow-up threshold. `dt_critical` is the estimated stability limit
    /// `2 / omega_max` (Gershgorin bound on the spring system's highest frequency).
    #[error(
        "{integrator} became unstable at step {step} (t = {time} s, dt = {dt} s): {reason}; the estimated critical time step is {dt_critical:.4e} s (2 / omega_max); use a smaller dt, more substeps or an implicit integrator"
    )]
    Unstable {
        /// The integrator's scene name.
        integrator: &'static str,
        /// The step (1-based) that failed.
        step: usize,
        /// Simulated time after that step (s).
        time: f64,
        /// The (sub)step used (s).
        dt: f64,
        /// Estimated critical time step (s).
        dt_critical: f64,
        /// What was detected.
        reason: &'static str,
    },
    /// A particle index (a pin, a handle, a spring end) is out of range.
    #[error("{what}: particle index {index} is out of range (there are {count} particles)")]
    ParticleIndex {
        /// Where the index came from.
        what: String,
        /// The index.
        index: usize,
        /// Number of particles.
        count: usize,
    },
}

/// Result with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Convenience constructor for [`Error::InvalidParameter`].
    pub fn invalid_parameter(name: &'static str, message: impl Into<String>) -> Self {
        Error::InvalidParameter {
            name,
            message: message.into(),
        }
    }
}
