//! Bounded biharmonic weights (Jacobson, Baran, Popović and Sorkine 2011, "Bounded
//! Biharmonic Weights for Real-Time Deformation", ACM Transactions on Graphics 30(4)).
//!
//! # The problem
//!
//! For each handle `h` (a bone segment or a point), the weight `w_h` over the vertices of
//! a tet mesh (a volume) or a triangle mesh (a surface or a planar domain) minimizes the
//! discrete Laplacian energy
//!
//! ```text
//! min  1/2 w_h^T Q w_h,   Q = L M^-1 L,
//! s.t. w_h(b) = bc_h      (boundary conditions on the handles' vertices)
//!      0 <= w_h <= 1      (the bounds)
//! ```
//!
//! with `L` the cotangent Laplacian and `M` the lumped mass matrix
//! ([`sinew_geometry::operators`]; by default barycentric for tets and mixed Voronoi for
//! triangles, libigl's defaults). `Q` is positive semi-definite and its null space is the
//! constants on each connected component, so with a fixed vertex in every component the
//! problem is a strictly convex QP with one solution. Without the bounds it is the
//! biharmonic interpolation of the boundary conditions ([`biharmonic_weights`]), whose
//! weights overshoot: negative lobes and local maxima away from their handle, which is
//! what the bounds remove.
//!
//! The handles' problems are independent (libigl's `bbw` solves them one after the other
//! and, like the paper's implementation, does not couple them by a partition-of-unity
//! constraint); here they run in parallel over rayon's pool (sequentially in the browser
//! build). Partition of unity is either a row normalization afterwards
//! ([`PartitionOfUnity::Normalize`]) or a constraint ([`PartitionOfUnity::Constrained`],
//! below); sparsification to `k` influences per vertex is that of
//! [`super::bone_heat_weights`] (the `k` largest, renormalized).
//!
//! # Boundary conditions ([`bbw_boundary_conditions`])
//!
//! As libigl's `boundary_conditions` does: a vertex within `tolerance` of a bone segment
//! (or of a point handle) is on that handle and gets 1 for it, 0 for the others; a vertex
//! on several handles (the joint shared by two bones) gets `1 / k` for each of its `k`
//! handles (rows normalized); the mesh must have vertices *on* the skeleton (a tet mesh
//! tetrahedralized with the bones as constraints). libigl 2.6.3 takes a vertex when its
//! squared distance to the bone's line is at most `1e-7` (absolute, in squared mesh units)
//! and its projection falls within the segment up to about `1e-7` of the bone's length
//! (measured with its Python bindings); here the rule is the distance to the segment
//! against `tolerance`, by default `1e-6` of the bounding box diagonal, which does not
//! depend on the units. A handle with no vertex on it is an error naming the handle: a
//! skeleton outside the mesh, or a mesh not sampled along its bones.
//!
//! # The solver: a primal-dual active set method on the sparse Cholesky
//!
//! Each handle's QP is solved by the primal-dual active set method (Hintermüller, Ito and
//! Kunisch 2003, "The primal-dual active set strategy as a semismooth Newton method"),
//! on the free (non-boundary) vertices `F` with `A = Q_FF` and `c = Q_Fb bc_h`:
//!
//! 1. start from the unbounded solution `A y = -c` (one factorization of `A`, shared by
//!    every handle: all right-hand sides in one multi-column solve);
//! 2. with the gradient `g = A y + c` as the multiplier on the active vertices: a free
//!    vertex with `y < 0` (`y > 1`) becomes active at its lower (upper) bound; a vertex
//!    active at its lower (upper) bound whose multiplier `g` is negative (positive) is
//!    released;
//! 3. with the active vertices fixed at their bounds, solve the reduced system
//!    `A_II y_I = -c_I - A_IA y_A` on the inactive vertices `I` (a fresh sparse Cholesky
//!    of `A_II` with its own fill-reducing ordering); repeat from 2 until the active sets
//!    do not change, at which point `y` satisfies the KKT conditions (bounds exactly,
//!    multipliers of the right sign up to round-off).
//!
//! Why this method: it changes many constraints per step (a semismooth Newton method,
//! locally superlinear), and each step is one sparse Cholesky of a matrix no larger than
//! `Q_FF`, often much smaller, since a handle's weight is zero on most of a many-bone
//! mesh. The result is exact at the bounds, so `0 <= w <= 1` holds to the last bit, with
//! no new dependency (it builds for wasm32 as the rest of the crate does). Measured on
//! the 20-bone hand of `examples/23_bbw.rs` (7,169 vertices, 31,776 tets): 3-7 steps per
//! handle, 87 in all, 1.3-1.6 s on two cores (3.4-3.6 s under heavy load), where libigl
//! 2.6.3's `bbw` (an active-set method too, run to convergence) took 22 s (33-40 s); the weights agree to 1e-13 (`BENCHMARKS.md`, "Bounded biharmonic
//! weights"). An interior-point QP crate (such as `clarabel`) was not measured: it would
//! factor a KKT system of the same size as `Q_FF` (or larger) some tens of times per
//! handle, against a handful of often smaller factorizations here, and it meets the
//! bounds only to its tolerance.
//!
//! Cycling, which the method can do on matrices that are not M-matrices, is guarded by a
//! heuristic: if an active set repeats one already seen, that step moves only the most
//! violated constraint, then the full steps resume; an active set still changing after
//! `max_iterations` steps is an error. Vertices that no element references
//! (no row in `Q`) are outside the QP and take the weights of their nearest handle.
//!
//! # Partition of unity as a constraint ([`PartitionOfUnity::Constrained`])
//!
//! The paper's full problem couples the handles:
//!
//! ```text
//! min  sum_h 1/2 w_h^T Q w_h   s.t.  w_h(b) = bc_h,  w_h >= 0,  sum_h w_h = 1,
//! ```
//!
//! (the upper bound `w <= 1` follows). Its optimality conditions, with a multiplier
//! `lambda_i` for vertex `i`'s sum and `g_ih = (A y_h + c_h)_i`: `g_ih = lambda_i` where
//! `y_ih > 0`, `g_ih >= lambda_i` where `y_ih = 0`. The same primal-dual active set
//! method solves it, over the pairs `(i, h)`: a pair with `y_ih < 0` becomes active (held
//! at 0), an active pair with `g_ih < lambda_i` is released. It starts from the
//! independent solutions normalized, whose zero set is close to the coupled one.
//!
//! Each step's equality-constrained problem is solved by elimination: every vertex keeps
//! one of its inactive handles as its pivot `p(i)` (the largest weight), whose weight is
//! `1 - sum` of the others', so `y = T x + t` with `x` the remaining inactive weights. The
//! reduced Hessian `H = T^T (I ⊗ A) T` is symmetric positive definite (`T` has full column
//! rank and `A` is positive definite), with
//!
//! ```text
//! H[(i,h), (j,k)] = A_ij ([h = k] - [h = p(j)] - [p(i) = k] + [p(i) = p(j)])
//! ```
//!
//! and one sparse Cholesky of it gives the step. Its size is the number of inactive pairs
//! less one per vertex: small where each vertex has few non-zero weights, as on a
//! many-bone skeleton. The multipliers follow from the gradients: `lambda_i` is the mean of
//! `g_ih` over vertex `i`'s inactive handles (equal at the step's solution).
//!
//! The cost: on the 20-bone hand of `examples/23_bbw.rs`, 8 coupled steps after the
//! handles' own solves, 16-17 s on two cores against 0.9 s for the independent weights.
//! The coupled weights have wider supports than the normalized ones (the last system has
//! 33,217 unknowns: 5.8 non-zero weights per free vertex, against 2.5 at the start) and
//! differ from them by up to 0.036; the factorizations (up to 44 M nonzeros) are most of
//! the time.
//! Why not a first-order method (ADMM, as OSQP uses) with one shared factorization:
//! `Q` is a bi-Laplacian, whose conditioning grows as `h^-4`, so such methods need
//! thousands of iterations for an accuracy the active set reaches exactly in a few.

use glam::DVec3;
use rayon::prelude::*;
use sinew_geometry::nalgebra_sparse::CsrMatrix;
use sinew_geometry::operators::{self, MassKind};
use sinew_geometry::{TetMesh, TriMesh};

use super::SkinWeights;
use super::weights::{BoneSegment, sparsify};
use crate::error::{Error, Result};
use crate::linalg::{CholeskyOptions, FixedSolver, SparseCholesky};

/// A handle of bounded biharmonic weights: a bone segment or a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BbwHandle {
    /// A bone: every mesh vertex on the segment is bound to it.
    Bone(BoneSegment),
    /// A point handle: the mesh vertices at the point are bound to it.
    Point(DVec3),
}

impl BbwHandle {
    /// Distance from `p` to the handle.
    pub fn distance(&self, p: DVec3) -> f64 {
        match self {
            BbwHandle::Bone(bone) => bone.distance(p),
            BbwHandle::Point(q) => (p - *q).length(),
        }
    }

    fn is_finite(&self) -> bool {
        match self {
            BbwHandle::Bone(b) => b.head.is_finite() && b.tail.is_finite(),
            BbwHandle::Point(q) => q.is_finite(),
        }
    }

    fn describe(&self) -> String {
        match self {
            BbwHandle::Bone(b) => format!(
                "bone from ({}, {}, {}) to ({}, {}, {})",
                b.head.x, b.head.y, b.head.z, b.tail.x, b.tail.y, b.tail.z
            ),
            BbwHandle::Point(q) => format!("point ({}, {}, {})", q.x, q.y, q.z),
        }
    }
}

impl From<BoneSegment> for BbwHandle {
    fn from(bone: BoneSegment) -> Self {
        BbwHandle::Bone(bone)
    }
}

/// The domain of the weights: a volume (tet mesh) or a surface (triangle mesh).
#[derive(Clone, Copy, Debug)]
pub enum BbwDomain<'a> {
    /// A tetrahedral mesh (the paper's and libigl's usual domain).
    Tetrahedra(&'a TetMesh),
    /// A triangle mesh: a surface, or a planar domain in the `z = 0` plane.
    Triangles(&'a TriMesh),
}

impl<'a> From<&'a TetMesh> for BbwDomain<'a> {
    fn from(mesh: &'a TetMesh) -> Self {
        BbwDomain::Tetrahedra(mesh)
    }
}

impl<'a> From<&'a TriMesh> for BbwDomain<'a> {
    fn from(mesh: &'a TriMesh) -> Self {
        BbwDomain::Triangles(mesh)
    }
}

impl BbwDomain<'_> {
    fn positions(&self) -> &[DVec3] {
        match self {
            BbwDomain::Tetrahedra(m) => m.positions(),
            BbwDomain::Triangles(m) => m.positions(),
        }
    }
}

/// Partition of unity of [`bounded_biharmonic_weights`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PartitionOfUnity {
    /// The weights as solved, each handle on its own (libigl's `bbw` output); their rows
    /// sum to 1 only approximately ([`BbwReport::partition_error`]).
    #[default]
    AsSolved,
    /// Each row divided by its sum afterwards (libigl's `normalize_row_sums`, what its
    /// tutorial does after `bbw`); bounds still hold.
    Normalize,
    /// `sum_h w_h = 1` at every vertex as a constraint of one QP over all the handles at
    /// once (the paper's formulation, eq. 3; libigl's `partition_unity` option, which it
    /// leaves unimplemented): the weights of each vertex lie on the probability simplex,
    /// and the sum of the handles' energies is the least over all such weights. Costlier
    /// than [`PartitionOfUnity::Normalize`] (one coupled system per active-set step, see
    /// the module documentation) and lower in energy.
    Constrained,
}

/// Options of [`bounded_biharmonic_weights`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BbwOptions {
    /// Distance under which a vertex is on a handle (mesh units); `None`: `1e-6` of the
    /// bounding box diagonal.
    pub tolerance: Option<f64>,
    /// Rows as solved, normalized afterwards, or a partition of unity by constraint.
    pub partition_of_unity: PartitionOfUnity,
    /// Keep the `k` largest weights per vertex, renormalized to sum to 1 (as bone heat
    /// does); `None` keeps every weight. Sparsifying implies normalized rows.
    pub influences: Option<usize>,
    /// The lumped mass matrix in `Q = L M^-1 L`; `None`: barycentric for tets, mixed
    /// Voronoi for triangles (libigl's `MASSMATRIX_TYPE_DEFAULT`).
    pub mass: Option<MassKind>,
    /// Active-set steps allowed per handle before giving up (default 200).
    pub max_iterations: usize,
}

impl Default for BbwOptions {
    fn default() -> Self {
        BbwOptions {
            tolerance: None,
            partition_of_unity: PartitionOfUnity::AsSolved,
            influences: None,
            mass: None,
            max_iterations: 200,
        }
    }
}

/// Fixed values of the weights: `values[i * handles + h]` is handle `h`'s weight at
/// vertex `vertices[i]`.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundaryConditions {
    /// The vertices with fixed weights, ascending.
    pub vertices: Vec<usize>,
    /// Their weights, row-major (`vertices.len() x handles`); each row sums to 1.
    pub values: Vec<f64>,
    /// Number of handles (columns).
    pub handles: usize,
}

/// Dense weights, one row per vertex and one column per handle.
#[derive(Clone, Debug, PartialEq)]
pub struct BbwWeights {
    /// Number of vertices (rows).
    pub vertices: usize,
    /// Number of handles (columns), in the order the handles were given.
    pub handles: usize,
    /// Row-major values: `data[v * handles + h]`.
    pub data: Vec<f64>,
}

impl BbwWeights {
    /// Weight of handle `h` at vertex `v`.
    pub fn get(&self, v: usize, h: usize) -> Option<f64> {
        (v < self.vertices && h < self.handles).then(|| self.data[v * self.handles + h])
    }

    /// The weights of vertex `v`, one per handle.
    pub fn row(&self, v: usize) -> Option<&[f64]> {
        (v < self.vertices).then(|| &self.data[v * self.handles..(v + 1) * self.handles])
    }

    /// Handle `h`'s weight at every vertex.
    pub fn column(&self, h: usize) -> Vec<f64> {
        (0..self.vertices)
            .map(|v| self.data[v * self.handles + h])
            .collect()
    }

    /// As sparse skin weights (zeros dropped), for skinning.
    pub fn to_skin_weights(&self) -> Result<SkinWeights> {
        SkinWeights::from_dense(self.vertices, self.handles, &self.data)
    }
}

/// What [`bounded_biharmonic_weights`] found besides the weights.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BbwReport {
    /// Vertices with fixed weights (on a handle).
    pub boundary_vertices: usize,
    /// Vertices that no element references: outside the QP, given their nearest handle.
    pub loose_vertices: usize,
    /// Active-set steps per handle (0: the unbounded solution was already within bounds).
    pub iterations: Vec<usize>,
    /// Steps of the coupled active-set method ([`PartitionOfUnity::Constrained`]; 0
    /// otherwise), after the handles' own steps.
    pub partition_iterations: usize,
    /// Free vertices at the lower bound (0) per handle, at the solution.
    pub lower_active: Vec<usize>,
    /// Free vertices at the upper bound (1) per handle, at the solution.
    pub upper_active: Vec<usize>,
    /// Largest violation of the optimality conditions over all handles, relative to the
    /// largest diagonal entry of `Q`: `|g_i|` on inactive vertices, the wrong-signed
    /// part of `g_i` on active ones (`g = Q w` restricted to the free vertices); with
    /// the partition of unity constrained, `g_ih - lambda_i` in their place.
    pub kkt_residual: f64,
    /// Largest `|sum_h w_h - 1|` over the vertices, before any normalization (round-off
    /// with the partition of unity constrained).
    pub partition_error: f64,
}

/// Boundary conditions of the handles on a mesh (see the module documentation): errors
/// for no handles, non-finite input, a non-positive tolerance, and a handle with no
/// vertex within `tolerance` ([`Error::InvalidParameter`] naming the handle by index).
pub fn bbw_boundary_conditions(
    positions: &[DVec3],
    handles: &[BbwHandle],
    tolerance: f64,
) -> Result<BoundaryConditions> {
    check_handles(handles)?;
    if !(tolerance.is_finite() && tolerance > 0.0) {
        return Err(Error::invalid_parameter(
            "tolerance",
            format!("must be positive and finite, got {tolerance}"),
        ));
    }
    if let Some(v) = positions.iter().position(|p| !p.is_finite()) {
        return Err(Error::NonFinite {
            what: "positions",
            index: v,
        });
    }
    let m = handles.len();
    let mut vertices = Vec::new();
    let mut values = Vec::new();
    let mut count = vec![0usize; m];
    let mut on = Vec::with_capacity(m);
    for (v, &p) in positions.iter().enumerate() {
        on.clear();
        on.extend((0..m).filter(|&h| handles[h].distance(p) <= tolerance));
        if on.is_empty() {
            continue;
        }
        vertices.push(v);
        let start = values.len();
        values.resize(start + m, 0.0);
        for &h in &on {
            values[start + h] = 1.0 / on.len() as f64;
            count[h] += 1;
        }
    }
    if let Some(h) = count.iter().position(|&c| c == 0) {
        let nearest = positions
            .iter()
            .map(|&p| handles[h].distance(p))
            .fold(f64::INFINITY, f64::min);
        return Err(Error::invalid_parameter(
            "handles",
            format!(
                "handle {h} ({}) has no mesh vertex within {tolerance:e} of it (the nearest \
                 is {nearest:e} away): bounded biharmonic weights need mesh vertices on every \
                 bone and point handle, e.g. a tet mesh of the volume with the skeleton \
                 inside it, sampled along its bones",
                handles[h].describe()
            ),
        ));
    }
    Ok(BoundaryConditions {
        vertices,
        values,
        handles: m,
    })
}

fn check_handles(handles: &[BbwHandle]) -> Result<()> {
    if handles.is_empty() {
        return Err(Error::invalid_parameter(
            "handles",
            "at least one handle (bone or point) is needed",
        ));
    }
    if let Some(h) = handles.iter().position(|h| !h.is_finite()) {
        return Err(Error::NonFinite {
            what: "handles",
            index: h,
        });
    }
    Ok(())
}

/// Bounded biharmonic weights of `handles` on `domain` (see the module documentation):
/// one column per handle, in order.
///
/// Errors: no handles, non-finite input, a handle with no vertex on it (naming it), a
/// connected part of the mesh with no handle vertex ([`Error::Unconstrained`]), bad
/// options, or an active set still changing after `max_iterations` steps.
pub fn bounded_biharmonic_weights(
    domain: BbwDomain<'_>,
    handles: &[BbwHandle],
    options: &BbwOptions,
) -> Result<(BbwWeights, BbwReport)> {
    solve(domain, handles, options, true)
}

/// The unbounded biharmonic weights with the same boundary conditions and operator (the
/// QP of [`bounded_biharmonic_weights`] without `0 <= w <= 1`): smooth, a partition of
/// unity by construction, but with negative lobes and local maxima away from their
/// handles. For comparisons; options as for the bounded weights (`max_iterations` unused).
pub fn biharmonic_weights(
    domain: BbwDomain<'_>,
    handles: &[BbwHandle],
    options: &BbwOptions,
) -> Result<(BbwWeights, BbwReport)> {
    solve(domain, handles, options, false)
}

/// `Q = L M^-1 L` of the domain, and which vertices are loose (an empty row of `L`).
fn biharmonic_operator(
    domain: BbwDomain<'_>,
    mass: Option<MassKind>,
) -> Result<(CsrMatrix<f64>, Vec<bool>)> {
    let (laplacian, masses) = match domain {
        BbwDomain::Tetrahedra(mesh) => (
            operators::tet_cotangent_laplacian(mesh)?,
            operators::tet_mass_diagonal(mesh, mass.unwrap_or(MassKind::Barycentric))?,
        ),
        BbwDomain::Triangles(mesh) => (
            operators::cotangent_laplacian(mesh)?,
            operators::mass_diagonal(mesh, mass.unwrap_or(MassKind::Voronoi))?,
        ),
    };
    let n = laplacian.nrows();
    let (offsets, columns, values) = laplacian.csr_data();
    let loose: Vec<bool> = (0..n)
        .map(|i| {
            (offsets[i]..offsets[i + 1]).all(|k| columns[k] == i || values[k] == 0.0)
                || masses[i] <= 0.0
        })
        .collect();
    let inverse_mass: Vec<f64> = masses
        .iter()
        .zip(&loose)
        .map(|(&m, &l)| if l { 0.0 } else { 1.0 / m })
        .collect();
    // Row i of Q is sum_k L_ik / m_k * (row k of L), gathered with a dense accumulator
    // per thread.
    let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..n)
        .into_par_iter()
        .map_init(
            || (vec![0.0f64; n], vec![false; n]),
            |(acc, marked), i| {
                let mut touched = Vec::new();
                for a in offsets[i]..offsets[i + 1] {
                    let k = columns[a];
                    let s = values[a] * inverse_mass[k];
                    if s == 0.0 {
                        continue;
                    }
                    for b in offsets[k]..offsets[k + 1] {
                        let j = columns[b];
                        if !marked[j] {
                            marked[j] = true;
                            touched.push(j);
                        }
                        acc[j] += s * values[b];
                    }
                }
                touched.sort_unstable();
                let vals: Vec<f64> = touched.iter().map(|&j| acc[j]).collect();
                for &j in &touched {
                    acc[j] = 0.0;
                    marked[j] = false;
                }
                (touched, vals)
            },
        )
        .collect();
    let q = csr_from_rows(n, rows, "biharmonic operator")?;
    Ok((q, loose))
}

/// The square CSR matrix of `rows` (each its sorted, distinct columns and their values).
fn csr_from_rows(
    n: usize,
    rows: Vec<(Vec<usize>, Vec<f64>)>,
    what: &str,
) -> Result<CsrMatrix<f64>> {
    let mut offsets = Vec::with_capacity(n + 1);
    let mut columns = Vec::new();
    let mut values = Vec::new();
    offsets.push(0);
    for (c, v) in rows {
        columns.extend(c);
        values.extend(v);
        offsets.push(columns.len());
    }
    CsrMatrix::try_from_csr_data(n, n, offsets, columns, values)
        .map_err(|e| Error::LinearAlgebra(format!("{what}: {e}")))
}

const FREE: u8 = 0;
const LOWER: u8 = 1;
const UPPER: u8 = 2;

/// One handle's solution on the free vertices.
struct HandleSolution {
    y: Vec<f64>,
    iterations: usize,
    lower: usize,
    upper: usize,
    kkt: f64,
}

/// The reduced problem shared by every handle: `A = Q_FF` and the free vertices.
struct Reduced {
    a: CsrMatrix<f64>,
    /// Largest diagonal entry of `A` (the scale of the multipliers).
    scale: f64,
}

fn cholesky_options() -> CholeskyOptions {
    CholeskyOptions {
        threads: 1,
        solve_threads: 1,
        ..CholeskyOptions::default()
    }
}

impl Reduced {
    /// `A y + c` at row `i`.
    fn gradient(&self, i: usize, y: &[f64], c: &[f64]) -> f64 {
        let (offsets, columns, values) = self.a.csr_data();
        let mut g = c[i];
        for k in offsets[i]..offsets[i + 1] {
            g += values[k] * y[columns[k]];
        }
        g
    }

    /// Solves `A_II y_I = -c_I - A_IA y_A` for the free entries of `status`, in place
    /// in `y` (whose active entries hold their bounds).
    fn solve_inactive(&self, status: &[u8], c: &[f64], y: &mut [f64]) -> Result<()> {
        let nf = status.len();
        let mut slot = vec![usize::MAX; nf];
        let mut inactive = Vec::new();
        for i in 0..nf {
            if status[i] == FREE {
                slot[i] = inactive.len();
                inactive.push(i);
            }
        }
        if inactive.is_empty() {
            return Ok(());
        }
        let (offsets, columns, values) = self.a.csr_data();
        let ni = inactive.len();
        let mut sub_offsets = Vec::with_capacity(ni + 1);
        let mut sub_columns = Vec::new();
        let mut sub_values = Vec::new();
        let mut rhs = vec![0.0; ni];
        sub_offsets.push(0);
        for (r, &i) in inactive.iter().enumerate() {
            let mut b = -c[i];
            for k in offsets[i]..offsets[i + 1] {
                let j = columns[k];
                if slot[j] != usize::MAX {
                    sub_columns.push(slot[j]);
                    sub_values.push(values[k]);
                } else {
                    b -= values[k] * y[j];
                }
            }
            rhs[r] = b;
            sub_offsets.push(sub_columns.len());
        }
        let sub = CsrMatrix::try_from_csr_data(ni, ni, sub_offsets, sub_columns, sub_values)
            .map_err(|e| Error::LinearAlgebra(format!("inactive block: {e}")))?;
        let mut cholesky = SparseCholesky::with_options(&sub, &cholesky_options())?;
        cholesky.solve_vector_in_place(&mut rhs)?;
        for (r, &i) in inactive.iter().enumerate() {
            y[i] = rhs[r];
        }
        Ok(())
    }

    /// The primal-dual active set iteration of one handle (see the module
    /// documentation), from the unbounded solution `y0`.
    fn solve_bounded(
        &self,
        handle: usize,
        c: &[f64],
        y0: Vec<f64>,
        max_iterations: usize,
    ) -> Result<HandleSolution> {
        let nf = c.len();
        let eps_y = 1e-12;
        let eps_g = 1e-12 * self.scale;
        let mut y = y0;
        let mut status = vec![FREE; nf];
        let mut multiplier = vec![0.0; nf];
        let mut seen: Vec<u64> = Vec::new();
        let mut iterations = 0;
        loop {
            // The new active sets from the current primal and dual values.
            let mut next = status.clone();
            let mut worst: Option<(usize, u8, f64)> = None;
            for i in 0..nf {
                let (to, violation) = match status[i] {
                    FREE if y[i] < -eps_y => (LOWER, -y[i]),
                    FREE if y[i] > 1.0 + eps_y => (UPPER, y[i] - 1.0),
                    LOWER if multiplier[i] < -eps_g => (FREE, -multiplier[i] / self.scale),
                    UPPER if multiplier[i] > eps_g => (FREE, multiplier[i] / self.scale),
                    s => (s, 0.0),
                };
                next[i] = to;
                if to != status[i] && worst.is_none_or(|(_, _, v)| violation > v) {
                    worst = Some((i, to, violation));
                }
            }
            let Some((worst_index, worst_to, _)) = worst else {
                break;
            };
            if iterations >= max_iterations {
                return Err(Error::invalid_parameter(
                    "max_iterations",
                    format!(
                        "handle {handle}: the active set still changes after {max_iterations} steps"
                    ),
                ));
            }
            let fingerprint = fingerprint(&next);
            if seen.contains(&fingerprint) {
                // A cycle: move only the worst violator this step.
                next.clone_from(&status);
                next[worst_index] = worst_to;
                seen.clear();
            }
            seen.push(fingerprint);
            status = next;
            for i in 0..nf {
                match status[i] {
                    LOWER => y[i] = 0.0,
                    UPPER => y[i] = 1.0,
                    _ => {}
                }
            }
            self.solve_inactive(&status, c, &mut y)?;
            for i in 0..nf {
                multiplier[i] = if status[i] == FREE {
                    0.0
                } else {
                    self.gradient(i, &y, c)
                };
            }
            iterations += 1;
        }
        // Round-off of the solve: free values within eps_y of a bound are clamped.
        let mut kkt = 0.0f64;
        let (mut lower, mut upper) = (0, 0);
        for v in y.iter_mut() {
            // `+ 0.0` turns a -0.0 into 0.0.
            *v = v.clamp(0.0, 1.0) + 0.0;
        }
        for i in 0..nf {
            let g = self.gradient(i, &y, c);
            let violation = match status[i] {
                LOWER => {
                    lower += 1;
                    (-g).max(0.0)
                }
                UPPER => {
                    upper += 1;
                    g.max(0.0)
                }
                _ => g.abs(),
            };
            kkt = kkt.max(violation / self.scale);
        }
        Ok(HandleSolution {
            y,
            iterations,
            lower,
            upper,
            kkt,
        })
    }
}

/// The coupled QP's solution on the free vertices, column-major (`nf x m`).
struct CoupledSolution {
    y: Vec<f64>,
    iterations: usize,
    kkt: f64,
}

impl Reduced {
    /// `g_h = A y_h + c_h` for every handle, column-major (`nf x m`).
    fn gradients(&self, y: &[f64], c: &[f64]) -> Vec<f64> {
        let nf = self.a.nrows();
        let mut g = vec![0.0; c.len()];
        g.par_chunks_mut(nf).enumerate().for_each(|(h, gh)| {
            let (yh, ch) = (&y[h * nf..(h + 1) * nf], &c[h * nf..(h + 1) * nf]);
            for (i, gi) in gh.iter_mut().enumerate() {
                *gi = self.gradient(i, yh, ch);
            }
        });
        g
    }

    /// The multiplier of each vertex's sum: the mean gradient over its inactive handles.
    fn sum_multipliers(g: &[f64], active: &[bool], nf: usize, m: usize) -> Vec<f64> {
        (0..nf)
            .map(|i| {
                let (mut sum, mut count) = (0.0, 0usize);
                for h in 0..m {
                    if !active[h * nf + i] {
                        sum += g[h * nf + i];
                        count += 1;
                    }
                }
                sum / count.max(1) as f64
            })
            .collect()
    }

    /// One step of the coupled problem (see the module documentation): with the pairs in
    /// `active` held at 0, minimizes `sum_h 1/2 y_h^T A y_h + c_h^T y_h` subject to
    /// `sum_h y_ih = 1` at every free vertex, by eliminating each vertex's pivot handle
    /// (its largest weight in `y` on entry), and writes the solution to `y`.
    fn solve_partition_step(
        &self,
        active: &[bool],
        c: &[f64],
        m: usize,
        y: &mut [f64],
    ) -> Result<()> {
        let nf = self.a.nrows();
        let (offsets, columns, values) = self.a.csr_data();
        // The pivots, and the unknowns `x` (the other inactive pairs) grouped by vertex.
        let mut pivot = vec![0usize; nf];
        let mut unknown_handle = Vec::new();
        let mut vertex_start = Vec::with_capacity(nf + 1);
        vertex_start.push(0);
        for i in 0..nf {
            let p = (0..m)
                .filter(|&h| !active[h * nf + i])
                .max_by(|&a, &b| y[a * nf + i].total_cmp(&y[b * nf + i]))
                .ok_or_else(|| {
                    Error::LinearAlgebra(format!(
                        "partition of unity: free vertex {i} has every handle held at zero"
                    ))
                })?;
            pivot[i] = p;
            unknown_handle.extend((0..m).filter(|&h| h != p && !active[h * nf + i]));
            vertex_start.push(unknown_handle.len());
        }
        // r = (I ⊗ A) t + c, with t the pivots' ones.
        let mut r = c.to_vec();
        for i in 0..nf {
            for k in offsets[i]..offsets[i + 1] {
                r[pivot[columns[k]] * nf + i] += values[k];
            }
        }
        let unknowns = unknown_handle.len();
        if unknowns > 0 {
            // Rows of H, one per unknown; columns come out sorted and distinct because
            // A's rows are sorted and the unknowns are grouped by vertex in order.
            let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..nf)
                .into_par_iter()
                .flat_map_iter(|i| {
                    let (pi, unknown_handle, vertex_start) =
                        (pivot[i], &unknown_handle, &vertex_start);
                    let pivot = &pivot;
                    (vertex_start[i]..vertex_start[i + 1]).map(move |row| {
                        let h = unknown_handle[row];
                        let mut cols = Vec::new();
                        let mut vals = Vec::new();
                        for k in offsets[i]..offsets[i + 1] {
                            let j = columns[k];
                            let pj = pivot[j];
                            for col in vertex_start[j]..vertex_start[j + 1] {
                                let kk = unknown_handle[col];
                                let coefficient =
                                    i32::from(h == kk) - i32::from(h == pj) - i32::from(pi == kk)
                                        + i32::from(pi == pj);
                                if coefficient != 0 {
                                    cols.push(col);
                                    vals.push(values[k] * f64::from(coefficient));
                                }
                            }
                        }
                        (cols, vals)
                    })
                })
                .collect();
            let hessian = csr_from_rows(unknowns, rows, "partition-of-unity step")?;
            let mut x: Vec<f64> = Vec::with_capacity(unknowns);
            for i in 0..nf {
                let rp = r[pivot[i] * nf + i];
                x.extend(
                    unknown_handle[vertex_start[i]..vertex_start[i + 1]]
                        .iter()
                        .map(|&h| rp - r[h * nf + i]),
                );
            }
            // One large factorization per step: over rayon's pool.
            let options = CholeskyOptions {
                threads: 0,
                ..CholeskyOptions::default()
            };
            let mut cholesky = SparseCholesky::with_options(&hessian, &options)?;
            cholesky.solve_vector_in_place(&mut x)?;
            y.iter_mut().zip(active).for_each(|(v, &a)| {
                if a {
                    *v = 0.0;
                }
            });
            for i in 0..nf {
                let mut rest = 0.0;
                for (row, &h) in unknown_handle
                    .iter()
                    .enumerate()
                    .take(vertex_start[i + 1])
                    .skip(vertex_start[i])
                {
                    y[h * nf + i] = x[row];
                    rest += x[row];
                }
                y[pivot[i] * nf + i] = 1.0 - rest;
            }
        } else {
            y.iter_mut().for_each(|v| *v = 0.0);
            for i in 0..nf {
                y[pivot[i] * nf + i] = 1.0;
            }
        }
        Ok(())
    }

    /// The primal-dual active set iteration of the coupled problem (see the module
    /// documentation), from `start` (column-major `nf x m`, rows summing to 1).
    fn solve_partitioned(
        &self,
        c: &[f64],
        start: Vec<f64>,
        m: usize,
        max_iterations: usize,
    ) -> Result<CoupledSolution> {
        let nf = self.a.nrows();
        let eps_y = 1e-12;
        let eps_g = 1e-12 * self.scale;
        let mut y = start;
        let mut active: Vec<bool> = y.iter().map(|&v| v <= 0.0).collect();
        let mut seen: Vec<u64> = Vec::new();
        let mut iterations = 0;
        loop {
            self.solve_partition_step(&active, c, m, &mut y)?;
            iterations += 1;
            let g = self.gradients(&y, c);
            let lambda = Self::sum_multipliers(&g, &active, nf, m);
            let mut next = active.clone();
            let mut worst: Option<(usize, f64)> = None;
            for (k, (a, n)) in active.iter().zip(next.iter_mut()).enumerate() {
                let violation = if *a {
                    (lambda[k % nf] - g[k]) / self.scale
                } else {
                    -y[k]
                };
                let threshold = if *a { eps_g / self.scale } else { eps_y };
                if violation > threshold {
                    *n = !*a;
                    if worst.is_none_or(|(_, v)| violation > v) {
                        worst = Some((k, violation));
                    }
                }
            }
            let Some((worst_index, _)) = worst else {
                break;
            };
            if iterations >= max_iterations {
                return Err(Error::invalid_parameter(
                    "max_iterations",
                    format!(
                        "partition of unity: the active set still changes after {max_iterations} steps"
                    ),
                ));
            }
            let as_bytes: Vec<u8> = next.iter().map(|&a| u8::from(a)).collect();
            let fingerprint = fingerprint(&as_bytes);
            if seen.contains(&fingerprint) {
                // A cycle: move only the worst violator this step.
                next.clone_from(&active);
                next[worst_index] = !next[worst_index];
                seen.clear();
            }
            seen.push(fingerprint);
            // A vertex keeps at least one inactive handle (its sum must be met): the one
            // with the largest weight.
            for i in 0..nf {
                if (0..m).all(|h| next[h * nf + i]) {
                    let best = (0..m)
                        .max_by(|&a, &b| y[a * nf + i].total_cmp(&y[b * nf + i]))
                        .unwrap_or(0);
                    next[best * nf + i] = false;
                }
            }
            active = next;
        }
        // Round-off of the solve: values within eps_y of zero are clamped.
        for v in y.iter_mut() {
            *v = v.clamp(0.0, 1.0) + 0.0;
        }
        let g = self.gradients(&y, c);
        let lambda = Self::sum_multipliers(&g, &active, nf, m);
        let kkt = (0..nf * m)
            .map(|k| {
                let d = g[k] - lambda[k % nf];
                if active[k] { (-d).max(0.0) } else { d.abs() }
            })
            .fold(0.0f64, f64::max)
            / self.scale;
        Ok(CoupledSolution { y, iterations, kkt })
    }
}

/// A hash of an active-set assignment (FNV-1a), to detect cycles.
fn fingerprint(status: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &s in status {
        h ^= u64::from(s);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn solve(
    domain: BbwDomain<'_>,
    handles: &[BbwHandle],
    options: &BbwOptions,
    bounded: bool,
) -> Result<(BbwWeights, BbwReport)> {
    check_handles(handles)?;
    if options.influences == Some(0) {
        return Err(Error::invalid_parameter("influences", "must be at least 1"));
    }
    if options.max_iterations == 0 {
        return Err(Error::invalid_parameter(
            "max_iterations",
            "must be at least 1",
        ));
    }
    let positions = domain.positions();
    let n = positions.len();
    let m = handles.len();
    let diagonal = sinew_geometry::mesh::Aabb::from_points(positions).map_or(0.0, |b| b.diagonal());
    let tolerance = match options.tolerance {
        Some(t) => t,
        None if diagonal > 0.0 => 1e-6 * diagonal,
        None => f64::MIN_POSITIVE,
    };
    let bc = bbw_boundary_conditions(positions, handles, tolerance)?;
    let (q, loose) = biharmonic_operator(domain, options.mass)?;

    // Known: boundary and loose vertices; free: the rest.
    let mut known_value: Vec<Option<usize>> = vec![None; n];
    for (r, &v) in bc.vertices.iter().enumerate() {
        known_value[v] = Some(r);
    }
    let mut known: Vec<usize> = bc.vertices.clone();
    known.extend((0..n).filter(|&v| loose[v] && known_value[v].is_none()));
    FixedSolver::check_components(&q, &known)?;
    let mut free_slot = vec![usize::MAX; n];
    let mut free = Vec::new();
    for v in 0..n {
        if known_value[v].is_none() && !loose[v] {
            free_slot[v] = free.len();
            free.push(v);
        }
    }
    let nf = free.len();

    // A = Q_FF and the right-hand sides c_h = Q_Fb bc_h (column-major, nf x m).
    let (offsets, columns, values) = q.csr_data();
    let mut a_offsets = Vec::with_capacity(nf + 1);
    let mut a_columns = Vec::new();
    let mut a_values = Vec::new();
    let mut c = vec![0.0; nf * m];
    a_offsets.push(0);
    for (r, &i) in free.iter().enumerate() {
        for k in offsets[i]..offsets[i + 1] {
            let j = columns[k];
            if free_slot[j] != usize::MAX {
                a_columns.push(free_slot[j]);
                a_values.push(values[k]);
            } else if let Some(b) = known_value[j] {
                for h in 0..m {
                    c[h * nf + r] += values[k] * bc.values[b * m + h];
                }
            }
        }
        a_offsets.push(a_columns.len());
    }
    let a = CsrMatrix::try_from_csr_data(nf, nf, a_offsets, a_columns, a_values)
        .map_err(|e| Error::LinearAlgebra(format!("free block: {e}")))?;
    let scale = (0..nf)
        .map(|i| {
            let (o, cols, vals) = a.csr_data();
            (o[i]..o[i + 1])
                .find(|&k| cols[k] == i)
                .map_or(0.0, |k| vals[k])
        })
        .fold(0.0f64, f64::max)
        .max(f64::MIN_POSITIVE);
    let reduced = Reduced { a, scale };

    // The unbounded solution of every handle: one factorization, m right-hand sides.
    let mut unbounded: Vec<f64> = c.iter().map(|&x| -x).collect();
    if nf > 0 {
        let mut cholesky = SparseCholesky::with_options(&reduced.a, &cholesky_options())?;
        cholesky.solve_in_place(&mut unbounded, m)?;
    }

    let solutions: Vec<HandleSolution> = if bounded && nf > 0 {
        (0..m)
            .into_par_iter()
            .map(|h| {
                let ch = &c[h * nf..(h + 1) * nf];
                let y0 = unbounded[h * nf..(h + 1) * nf].to_vec();
                reduced.solve_bounded(h, ch, y0, options.max_iterations)
            })
            .collect::<Result<_>>()?
    } else {
        (0..m)
            .map(|h| HandleSolution {
                y: unbounded[h * nf..(h + 1) * nf].to_vec(),
                iterations: 0,
                lower: 0,
                upper: 0,
                kkt: 0.0,
            })
            .collect()
    };

    // Partition of unity as a constraint: the coupled problem, from the independent
    // solutions normalized.
    let coupled =
        if bounded && nf > 0 && options.partition_of_unity == PartitionOfUnity::Constrained {
            let mut start = vec![0.0; nf * m];
            for i in 0..nf {
                let sum: f64 = solutions.iter().map(|s| s.y[i]).sum();
                for (h, s) in solutions.iter().enumerate() {
                    start[h * nf + i] = if sum > 0.0 {
                        s.y[i] / sum
                    } else {
                        1.0 / m as f64
                    };
                }
            }
            Some(reduced.solve_partitioned(&c, start, m, options.max_iterations)?)
        } else {
            None
        };

    // Assemble the dense weights.
    let mut data = vec![0.0; n * m];
    for (r, &v) in bc.vertices.iter().enumerate() {
        data[v * m..(v + 1) * m].copy_from_slice(&bc.values[r * m..(r + 1) * m]);
    }
    let mut loose_count = 0;
    for v in (0..n).filter(|&v| loose[v] && known_value[v].is_none()) {
        loose_count += 1;
        let d: Vec<f64> = handles.iter().map(|h| h.distance(positions[v])).collect();
        let nearest = d.iter().copied().fold(f64::INFINITY, f64::min);
        let ties: Vec<usize> = (0..m)
            .filter(|&h| d[h] <= nearest * 1.01 + tolerance)
            .collect();
        for &h in &ties {
            data[v * m + h] = 1.0 / ties.len() as f64;
        }
    }
    for (h, s) in solutions.iter().enumerate() {
        let y = match &coupled {
            Some(coupled) => &coupled.y[h * nf..(h + 1) * nf],
            None => &s.y[..],
        };
        for (r, &v) in free.iter().enumerate() {
            data[v * m + h] = y[r];
        }
    }
    let partition_error = data
        .chunks_exact(m)
        .map(|row| (row.iter().sum::<f64>() - 1.0).abs())
        .fold(0.0f64, f64::max);
    // Free vertices of handle `h` at `bound` in the coupled solution, if there is one.
    let at_bound = |h: usize, bound: f64| {
        coupled.as_ref().map(|c| {
            c.y[h * nf..(h + 1) * nf]
                .iter()
                .filter(|&&v| v == bound)
                .count()
        })
    };
    let report = BbwReport {
        boundary_vertices: bc.vertices.len(),
        loose_vertices: loose_count,
        iterations: solutions.iter().map(|s| s.iterations).collect(),
        partition_iterations: coupled.as_ref().map_or(0, |c| c.iterations),
        lower_active: (0..m)
            .map(|h| at_bound(h, 0.0).unwrap_or(solutions[h].lower))
            .collect(),
        upper_active: (0..m)
            .map(|h| at_bound(h, 1.0).unwrap_or(solutions[h].upper))
            .collect(),
        kkt_residual: match &coupled {
            Some(c) => c.kkt,
            None => solutions.iter().map(|s| s.kkt).fold(0.0, f64::max),
        },
        partition_error,
    };
    if let Some(k) = options.influences {
        sparsify(n, m, &mut data, k)?;
    } else if options.partition_of_unity == PartitionOfUnity::Normalize {
        for (v, row) in data.chunks_exact_mut(m).enumerate() {
            let sum: f64 = row.iter().sum();
            if !(sum > 0.0 && sum.is_finite()) {
                return Err(Error::invalid_parameter(
                    "partition_of_unity",
                    format!("vertex {v}: its weights sum to {sum}, which cannot be normalized"),
                ));
            }
            row.iter_mut().for_each(|w| *w /= sum);
        }
    }
    Ok((
        BbwWeights {
            vertices: n,
            handles: m,
            data,
        },
        report,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_geometry::generate;

    fn bone(head: [f64; 3], tail: [f64; 3]) -> BbwHandle {
        BbwHandle::Bone(BoneSegment {
            head: DVec3::from_array(head),
            tail: DVec3::from_array(tail),
        })
    }

    /// The optimality conditions, checked from scratch with the operators: with
    /// `g = Q w` on the free vertices, `g = 0` where `0 < w < 1`, `g >= 0` where `w = 0`,
    /// `g <= 0` where `w = 1` (KKT of the convex QP, which are sufficient), relative to
    /// the largest `|Q_ij|`.
    fn kkt_violation(q: &CsrMatrix<f64>, fixed: &[bool], w: &[f64]) -> f64 {
        let scale = q.values().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let (o, c, vals) = q.csr_data();
        let mut worst = 0.0f64;
        for i in 0..q.nrows() {
            if fixed[i] {
                continue;
            }
            let g: f64 = (o[i]..o[i + 1]).map(|k| vals[k] * w[c[k]]).sum();
            let v = if w[i] <= 0.0 {
                (-g).max(0.0)
            } else if w[i] >= 1.0 {
                g.max(0.0)
            } else {
                g.abs()
            };
            worst = worst.max(v / scale);
        }
        worst
    }

    /// A tet bar with a three-bone chain along its centre line: bounds exact, boundary
    /// conditions exact, the optimality conditions hold, and the bones' weights fall off
    /// along the bar.
    #[test]
    fn tet_bar_weights_are_optimal_bounded_and_exact_on_the_bones() {
        let mesh = generate::tet_box(DVec3::new(3.0, 0.5, 0.5), [18, 4, 4]).unwrap();
        let handles = [
            bone([0.0, 0.25, 0.25], [1.0, 0.25, 0.25]),
            bone([1.0, 0.25, 0.25], [2.0, 0.25, 0.25]),
            bone([2.0, 0.25, 0.25], [3.0, 0.25, 0.25]),
        ];
        let (w, report) =
            bounded_biharmonic_weights((&mesh).into(), &handles, &BbwOptions::default()).unwrap();
        assert!(w.data.iter().all(|&x| (0.0..=1.0).contains(&x)));
        let bc = bbw_boundary_conditions(mesh.positions(), &handles, 1e-9).unwrap();
        assert_eq!(bc.vertices.len(), report.boundary_vertices);
        for (r, &v) in bc.vertices.iter().enumerate() {
            for h in 0..3 {
                assert_eq!(w.get(v, h), Some(bc.values[r * 3 + h]));
            }
        }
        // The shared joints get 1/2 for each bone.
        let joint = bc
            .vertices
            .iter()
            .position(|&v| (mesh.positions()[v] - DVec3::new(1.0, 0.25, 0.25)).length() < 1e-12)
            .unwrap();
        assert_eq!(&bc.values[joint * 3..joint * 3 + 3], &[0.5, 0.5, 0.0]);
        let (q, _) = biharmonic_operator((&mesh).into(), None).unwrap();
        let mut fixed = vec![false; mesh.vertex_count()];
        bc.vertices.iter().for_each(|&v| fixed[v] = true);
        for h in 0..3 {
            let column = w.column(h);
            assert!(kkt_violation(&q, &fixed, &column) < 1e-9, "handle {h}");
        }
        // Handle 0's weight at the far end is zero, at its own bone one.
        let far = mesh
            .positions()
            .iter()
            .position(|p| p.x > 2.99 && p.y < 1e-9 && p.z < 1e-9)
            .unwrap();
        assert_eq!(w.get(far, 0), Some(0.0));
        assert!(report.partition_error < 0.1, "{report:?}");
    }

    /// On a planar grid with four point handles, the unbounded biharmonic weights dip
    /// below zero (and rise above one) while the bounded ones stay in `[0, 1]`, have no
    /// local maximum away from their handle, are smooth (small jumps along edges), and
    /// become a partition of unity or `k` influences when asked.
    #[test]
    fn planar_weights_are_bounded_smooth_and_without_spurious_maxima() {
        let n = 24;
        let mesh = generate::grid(n + 1, n + 1, 1.0, 1.0).unwrap();
        let at = |i: usize, j: usize| {
            let p = mesh.positions()[j * (n + 1) + i];
            BbwHandle::Point(p)
        };
        let handles = [at(3, 3), at(20, 4), at(12, 20), at(6, 14)];
        let options = BbwOptions::default();
        let (bounded, report) =
            bounded_biharmonic_weights((&mesh).into(), &handles, &options).unwrap();
        let (unbounded, _) = biharmonic_weights((&mesh).into(), &handles, &options).unwrap();
        let min = |w: &BbwWeights| w.data.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(min(&unbounded) < -1e-3, "unbounded min {}", min(&unbounded));
        assert!(min(&bounded) >= 0.0);
        assert!(bounded.data.iter().all(|&w| w <= 1.0));
        assert!(report.iterations.iter().any(|&k| k > 0));

        // Neighbours along edges, for local maxima and smoothness.
        let mut neighbours = vec![Vec::new(); mesh.vertex_count()];
        for t in mesh.triangles() {
            for k in 0..3 {
                let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
                neighbours[a].push(b);
                neighbours[b].push(a);
            }
        }
        let handle_vertex: Vec<usize> = handles
            .iter()
            .map(|h| {
                let BbwHandle::Point(p) = h else {
                    unreachable!()
                };
                mesh.positions()
                    .iter()
                    .position(|q| (*q - *p).length() < 1e-12)
                    .unwrap()
            })
            .collect();
        let strict_maxima = |w: &BbwWeights, h: usize| {
            (0..mesh.vertex_count())
                .filter(|&v| v != handle_vertex[h])
                .filter(|&v| {
                    let x = w.data[v * 4 + h];
                    x > 0.0 && neighbours[v].iter().all(|&u| w.data[u * 4 + h] < x)
                })
                .count()
        };
        for h in 0..4 {
            assert_eq!(strict_maxima(&bounded, h), 0, "handle {h}");
        }
        let jump = (0..mesh.vertex_count())
            .flat_map(|v| neighbours[v].iter().map(move |&u| (v, u)))
            .flat_map(|(v, u)| (0..4).map(move |h| (v, u, h)))
            .map(|(v, u, h)| (bounded.data[v * 4 + h] - bounded.data[u * 4 + h]).abs())
            .fold(0.0f64, f64::max);
        assert!(jump < 0.35, "largest jump along an edge {jump}");

        let normalized = BbwOptions {
            partition_of_unity: PartitionOfUnity::Normalize,
            ..Default::default()
        };
        let (w, _) = bounded_biharmonic_weights((&mesh).into(), &handles, &normalized).unwrap();
        for row in w.data.chunks_exact(4) {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(row.iter().all(|&x| (0.0..=1.0).contains(&x)));
        }
        let sparse = BbwOptions {
            influences: Some(2),
            ..Default::default()
        };
        let (w, _) = bounded_biharmonic_weights((&mesh).into(), &handles, &sparse).unwrap();
        for row in w.data.chunks_exact(4) {
            assert!(row.iter().filter(|&&x| x > 0.0).count() <= 2);
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        let skin = w.to_skin_weights().unwrap();
        assert_eq!(skin.bone_count(), 4);
    }

    /// Euclidean projection onto the probability simplex (Duchi, Shalev-Shwartz, Singer
    /// and Chandra 2008, "Efficient projections onto the l1-ball"), for the reference
    /// solver below.
    fn project_to_simplex(v: &mut [f64]) {
        let mut u = v.to_vec();
        u.sort_by(|a, b| b.total_cmp(a));
        let (mut sum, mut theta) = (0.0, 0.0);
        for (j, &uj) in u.iter().enumerate() {
            sum += uj;
            let t = (sum - 1.0) / (j + 1) as f64;
            if uj - t > 0.0 {
                theta = t;
            }
        }
        v.iter_mut().for_each(|x| *x = (*x - theta).max(0.0));
    }

    /// The coupled problem's minimizer by another method: accelerated projected gradient
    /// (FISTA with gradient restarts) over the free rows, each projected onto the simplex,
    /// with step `1 / L`, `L` the largest absolute row sum of `Q` (a bound on its largest
    /// eigenvalue). Row-major `n x m`, fixed rows as given.
    fn projected_gradient_reference(
        q: &CsrMatrix<f64>,
        fixed: &[bool],
        start: &[f64],
        m: usize,
    ) -> Vec<f64> {
        let n = q.nrows();
        let (o, c, vals) = q.csr_data();
        let lipschitz = (0..n)
            .map(|i| (o[i]..o[i + 1]).map(|k| vals[k].abs()).sum::<f64>())
            .fold(0.0f64, f64::max);
        let gradient = |w: &[f64], g: &mut [f64]| {
            for i in 0..n {
                for h in 0..m {
                    g[i * m + h] = (o[i]..o[i + 1]).map(|k| vals[k] * w[c[k] * m + h]).sum();
                }
            }
        };
        let mut w = start.to_vec();
        let mut y = w.clone();
        let mut g = vec![0.0; n * m];
        let mut t = 1.0f64;
        for _ in 0..200_000 {
            gradient(&y, &mut g);
            let mut next = y.clone();
            for i in (0..n).filter(|&i| !fixed[i]) {
                let row = &mut next[i * m..(i + 1) * m];
                for h in 0..m {
                    row[h] -= g[i * m + h] / lipschitz;
                }
                project_to_simplex(row);
            }
            let change = next
                .iter()
                .zip(&w)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f64, f64::max);
            // Restart when the momentum points uphill (O'Donoghue and Candès 2015).
            let uphill: f64 = (0..n * m).map(|k| g[k] * (next[k] - w[k])).sum();
            let t_next = if uphill > 0.0 {
                1.0
            } else {
                (1.0 + (1.0 + 4.0 * t * t).sqrt()) / 2.0
            };
            let beta = if uphill > 0.0 {
                0.0
            } else {
                (t - 1.0) / t_next
            };
            for k in 0..n * m {
                y[k] = next[k] + beta * (next[k] - w[k]);
            }
            w = next;
            t = t_next;
            if change < 1e-15 {
                break;
            }
        }
        w
    }

    /// The partition of unity as a constraint: rows sum to 1, the bounds and boundary
    /// conditions hold, the coupled problem's optimality conditions hold (checked from
    /// scratch), its energy is below the normalized weights', and it matches an
    /// accelerated projected-gradient solution of the same problem.
    #[test]
    fn constrained_partition_of_unity_is_the_coupled_minimizer() {
        let n = 8;
        let mesh = generate::grid(n + 1, n + 1, 1.0, 1.0).unwrap();
        let at = |i: usize, j: usize| BbwHandle::Point(mesh.positions()[j * (n + 1) + i]);
        let handles = [at(1, 1), at(7, 2), at(4, 7)];
        let m = handles.len();
        let constrained = BbwOptions {
            partition_of_unity: PartitionOfUnity::Constrained,
            ..Default::default()
        };
        let normalized = BbwOptions {
            partition_of_unity: PartitionOfUnity::Normalize,
            ..Default::default()
        };
        let (w, report) =
            bounded_biharmonic_weights((&mesh).into(), &handles, &constrained).unwrap();
        let (wn, _) = bounded_biharmonic_weights((&mesh).into(), &handles, &normalized).unwrap();
        assert!(report.partition_iterations > 0, "{report:?}");
        assert!(report.partition_error < 1e-12, "{report:?}");
        for row in w.data.chunks_exact(m) {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(row.iter().all(|&x| (0.0..=1.0).contains(&x)));
        }
        let bc = bbw_boundary_conditions(mesh.positions(), &handles, 1e-9).unwrap();
        let mut fixed = vec![false; mesh.vertex_count()];
        for (r, &v) in bc.vertices.iter().enumerate() {
            fixed[v] = true;
            assert_eq!(w.row(v), Some(&bc.values[r * m..(r + 1) * m]));
        }
        // Optimality from scratch: g = Q w, lambda_i the mean of g over the positive
        // weights; g = lambda where w > 0, g >= lambda where w = 0.
        let (q, _) = biharmonic_operator((&mesh).into(), None).unwrap();
        let scale = q.values().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let (o, c, vals) = q.csr_data();
        let g = |v: usize, h: usize, w: &[f64]| -> f64 {
            (o[v]..o[v + 1]).map(|k| vals[k] * w[c[k] * m + h]).sum()
        };
        let mut worst = 0.0f64;
        for v in (0..mesh.vertex_count()).filter(|&v| !fixed[v]) {
            let positive: Vec<usize> = (0..m).filter(|&h| w.data[v * m + h] > 0.0).collect();
            let lambda =
                positive.iter().map(|&h| g(v, h, &w.data)).sum::<f64>() / positive.len() as f64;
            for h in 0..m {
                let d = g(v, h, &w.data) - lambda;
                let violation = if w.data[v * m + h] > 0.0 {
                    d.abs()
                } else {
                    (-d).max(0.0)
                };
                worst = worst.max(violation / scale);
            }
        }
        assert!(worst < 1e-9, "KKT violation {worst}");
        assert!(report.kkt_residual < 1e-9, "{report:?}");
        let energy = |w: &[f64]| -> f64 {
            (0..mesh.vertex_count())
                .flat_map(|v| (0..m).map(move |h| (v, h)))
                .map(|(v, h)| 0.5 * w[v * m + h] * g(v, h, w))
                .sum()
        };
        assert!(
            energy(&w.data) < energy(&wn.data),
            "{} vs {}",
            energy(&w.data),
            energy(&wn.data)
        );
        // The coupled constraint is active: the normalized weights are not its minimizer.
        let moved = w
            .data
            .iter()
            .zip(&wn.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, f64::max);
        assert!(moved > 1e-4, "{moved}");
        let reference = projected_gradient_reference(&q, &fixed, &wn.data, m);
        let difference = w
            .data
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f64, f64::max);
        assert!(
            difference < 1e-6,
            "against projected gradient: {difference}"
        );
    }

    /// A vertex that no tet references is outside the QP and takes its nearest handle;
    /// the other vertices get the weights of the mesh without it.
    #[test]
    fn an_unreferenced_vertex_takes_its_nearest_handle() {
        let mesh = generate::tet_box(DVec3::new(2.0, 0.5, 0.5), [8, 2, 2]).unwrap();
        let handles = [
            bone([0.0, 0.25, 0.25], [1.0, 0.25, 0.25]),
            bone([1.0, 0.25, 0.25], [2.0, 0.25, 0.25]),
        ];
        let options = BbwOptions::default();
        let (clean, _) = bounded_biharmonic_weights((&mesh).into(), &handles, &options).unwrap();
        let mut positions = mesh.positions().to_vec();
        positions.push(DVec3::new(1.9, 3.0, 0.25));
        let with_loose = TetMesh::new(positions, mesh.tets().to_vec()).unwrap();
        let (w, report) =
            bounded_biharmonic_weights((&with_loose).into(), &handles, &options).unwrap();
        assert_eq!(report.loose_vertices, 1);
        let n = mesh.vertex_count();
        assert_eq!(w.row(n), Some(&[0.0, 1.0][..]));
        for (a, b) in w.data[..2 * n].iter().zip(&clean.data) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_input_names_the_handle() {
        let mesh = generate::tet_box(DVec3::ONE, [4, 4, 4]).unwrap();
        let inside = bone([0.5, 0.5, 0.5], [0.5, 0.5, 1.0]);
        // A skeleton outside the mesh.
        let outside = bone([2.0, 0.5, 0.5], [3.0, 0.5, 0.5]);
        match bounded_biharmonic_weights((&mesh).into(), &[inside, outside], &Default::default()) {
            Err(Error::InvalidParameter { name, message }) => {
                assert_eq!(name, "handles");
                assert!(message.starts_with("handle 1 "), "{message}");
            }
            other => panic!("expected an error naming handle 1, got {other:?}"),
        }
        // A bone inside the mesh but between the grid lines: no vertex on it.
        let between = bone([0.1, 0.1, 0.1], [0.2, 0.2, 0.15]);
        let err =
            bounded_biharmonic_weights((&mesh).into(), &[between, inside], &Default::default())
                .unwrap_err()
                .to_string();
        assert!(err.contains("handle 0 "), "{err}");
        assert!(bounded_biharmonic_weights((&mesh).into(), &[], &Default::default()).is_err());
        let nan = BbwHandle::Point(DVec3::NAN);
        assert!(matches!(
            bounded_biharmonic_weights((&mesh).into(), &[inside, nan], &Default::default()),
            Err(Error::NonFinite { index: 1, .. })
        ));
        let zero = BbwOptions {
            influences: Some(0),
            ..Default::default()
        };
        assert!(bounded_biharmonic_weights((&mesh).into(), &[inside], &zero).is_err());
        // A second component with no handle.
        let other = generate::tet_box(DVec3::ONE, [2, 2, 2]).unwrap();
        let offset = mesh.vertex_count() as u32;
        let mut positions = mesh.positions().to_vec();
        positions.extend(
            other
                .positions()
                .iter()
                .map(|p| *p + DVec3::new(5.0, 0.0, 0.0)),
        );
        let mut tets = mesh.tets().to_vec();
        tets.extend(other.tets().iter().map(|t| t.map(|i| i + offset)));
        let two = TetMesh::new(positions, tets).unwrap();
        assert!(matches!(
            bounded_biharmonic_weights((&two).into(), &[inside], &Default::default()),
            Err(Error::Unconstrained { vertex }) if vertex >= offset as usize
        ));
    }
}
