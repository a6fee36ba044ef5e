//! The heat method for geodesic distance (Crane, Weischedel and Wardetzky 2013, "Geodesics
//! in heat") and heat-diffusion weights from handles (after Baran and Popovic 2007,
//! "Automatic rigging and animation of 3D characters").
//!
//! # Geodesic distance
//!
//! [`HeatGeodesic`] follows the paper's three steps with libigl's discretization choices,
//! so that it reproduces `igl::heat_geodesics` (libigl 2.6.3) to round-off:
//!
//! 1. Heat flow for one backward-Euler step of length `t`: `(M - t L) u = delta`, with `L`
//!    the cotangent Laplacian (negative semi-definite, [`operators::cotangent_laplacian`]),
//!    `M` the mixed-Voronoi lumped mass matrix and `delta` one at every source vertex (not
//!    divided by the mass). On a mesh with boundary, the Neumann solution (the system as
//!    is) and the Dirichlet solution (`u = 0` on every boundary vertex) are averaged, as
//!    the paper recommends (section 3.2.5) and libigl does. The default time is
//!    `t = h^2`, `h` the mean edge length ([`operators::mean_edge_length`]; only the
//!    edges of non-degenerate triangles count, which on a clean mesh is all of them).
//! 2. The unit field `X = -grad u / |grad u|` per face ([`operators::gradient`]), with the
//!    norm computed as `m sqrt(sum (g_d / m)^2)`, `m = max |g_d|`, so that the tiny
//!    gradients far from the sources (1e-300 and below) do not underflow; faces with a
//!    zero (or non-finite) gradient get `X = 0`.
//! 3. The Poisson problem `-L phi = G^T A X`, the least-squares fit of `grad phi` to `X`
//!    (`-L = G^T A G`, `A` the face areas; the right-hand side is minus the integrated
//!    divergence of [`operators::divergence`]), solved with one vertex pinned per
//!    connected component (the system is singular only by the constants), then shifted
//!    so that the mean of `phi` over the sources is zero. libigl fixes the constant by a
//!    mass-weighted mean constraint instead and then applies the same shift, so the two
//!    agree to round-off (libigl then negates the result if its mean is negative, which
//!    with these signs never happens; it is not repeated here).
//!
//! Both systems are SPD and factored once ([`FixedSolver`] over `SparseCholesky`); [`HeatGeodesic::distance`]
//! is two or three triangular solves plus a few sparse products, without allocating after
//! its first call.
//!
//! Robustness: triangles that are degenerate ([`operators::degenerate_triangles`]) carry
//! no weight in any operator. A vertex on no non-degenerate triangle ("inactive") takes
//! the distance of the nearest active vertex along mesh edges plus the length of that
//! path (its "anchor", found once by Dijkstra), and a source at an inactive vertex emits
//! its heat from that anchor; vertices that no path of edges and non-degenerate
//! triangles connects to a source get `f64::INFINITY`. Nothing produces NaN.
//!
//! Meshes as scanned, in these terms: an unreferenced vertex is at `f64::INFINITY` (no
//! edge reaches it); a vertex of another connected component than every source is at
//! `f64::INFINITY`, and with a source in each component each gets the distances it
//! gets alone; a zero-area triangle changes nothing (its edges count as boundary only
//! where no non-degenerate triangle uses them, and then only through the triangles
//! that do); holes are boundary (the Neumann and Dirichlet solutions are averaged);
//! coincident (duplicate) vertices are separate vertices, so a seam of split vertices
//! is a boundary; a non-manifold edge sums the weights of all its triangles.
//!
//! # Heat-diffusion weights
//!
//! [`heat_weights`] computes one weight function per handle set `S_k` by the heat
//! equilibrium of Baran and Popovic (their eq. for bone weights, with vertex sets as
//! handles): at every vertex `j` that is not a handle,
//!
//! `(-L + M H) w_k = M H p_k`,  `H_jj = c / d_j^2`,
//!
//! where `d_j` is the heat-method geodesic distance from `j` to the nearest handle vertex
//! (floored at `1e-6` mean edge lengths so that `H` stays finite),
//! `p_k(j) = 1` when that nearest handle belongs to set `k` (0 otherwise), and `c` the
//! [`HeatWeightsOptions::strength`]. Handle vertices are Dirichlet constraints: `w_k = 1`
//! on `S_k`, `0` on every other set. (Baran and Popovic write `-Delta + H` with the
//! area-normalized Laplacian `Delta = M^-1 L`; multiplying by `M` gives the symmetric form
//! above, which is dimensionless and so scale-invariant.) With `c = 0` this is harmonic
//! interpolation of the handle values, `L w_k = 0` away from handles.
//!
//! **Partition of unity.** Summing the systems over `k`: `sum_k p_k = 1` at every free
//! vertex and `sum_k w_k = 1` on every handle, so `s = sum_k w_k` solves the same SPD system
//! with right-hand side `M H 1` and boundary values 1. The constant vector does too
//! (`L 1 = 0`), so by uniqueness `s = 1` exactly, before any normalization.
//! **Non-negativity** follows from the discrete maximum principle when every cotangent
//! weight is non-negative (the matrix is then an M-matrix and the right-hand side is
//! non-negative); on meshes with obtuse angles small negative values can appear, and they
//! are clamped to zero and each vertex renormalized ([`HandleWeights::clamped`] counts
//! them). [`HandleWeights::sparsify`] keeps the `k` largest weights per vertex for
//! skinning.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra_sparse::CsrMatrix;
use sinew_geometry::TriMesh;
use sinew_geometry::operators::{self, MassKind};
use sinew_geometry::topology::{EdgeMap, connected_components};

use crate::error::{Error, Result};
use crate::linalg::{CholeskyOptions, FixedSolver, NullSpace};

/// Marks a vertex that is not an unknown of a restricted system.
const NONE: usize = usize::MAX;

/// `y = A x` into a preallocated `y`.
fn multiply_into(a: &CsrMatrix<f64>, x: &[f64], y: &mut [f64]) {
    for (yi, row) in y.iter_mut().zip(a.row_iter()) {
        *yi = row
            .col_indices()
            .iter()
            .zip(row.values())
            .map(|(&j, &v)| v * x[j])
            .sum();
    }
}

/// A prefactored heat or Poisson system: `FixedSolver` with every known value zero.
struct ZeroFixed {
    solver: FixedSolver,
    zeros: Vec<f64>,
}

impl ZeroFixed {
    /// `a` with the `known` indices held at zero; `a` must be definite on the rest.
    fn new(a: &CsrMatrix<f64>, known: Vec<usize>) -> Result<Self> {
        let solver =
            FixedSolver::with_options(a, &known, NullSpace::Definite, &CholeskyOptions::default())?;
        Ok(ZeroFixed {
            solver,
            zeros: vec![0.0; known.len()],
        })
    }

    /// Solves `A x = b` over the free indices, zero at the known ones, into `out`.
    fn solve(&mut self, b: &[f64], out: &mut [f64]) -> Result<()> {
        if self.solver.free().is_empty() {
            out.fill(0.0);
            return Ok(());
        }
        self.solver.solve_scalar(Some(b), &self.zeros, out)
    }
}

/// A heap entry for Dijkstra: smallest distance first, then lowest vertex.
#[derive(PartialEq)]
struct Candidate(f64, usize);

impl Eq for Candidate {}

impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Geodesic distance by the heat method, prefactored for one mesh and one time step.
/// See the module documentation for the formulas.
pub struct HeatGeodesic {
    n: usize,
    faces: usize,
    time: f64,
    gradient: CsrMatrix<f64>,
    /// `G^T`, to form `G^T A X`.
    gradient_t: CsrMatrix<f64>,
    areas: Vec<f64>,
    /// Heat system `M - t L` over the active vertices (Neumann).
    neumann: ZeroFixed,
    /// The same with `u = 0` on boundary vertices, when the mesh has a boundary.
    dirichlet: Option<ZeroFixed>,
    /// `-L` over the active vertices, one pinned vertex per component at zero.
    poisson: ZeroFixed,
    /// Active component of each vertex, or [`NONE`] for an inactive one.
    component: Vec<usize>,
    /// For each vertex, the active vertex it takes its distance from (itself when
    /// active, [`NONE`] when unreachable) and the length of the edge path to it.
    anchor: Vec<(usize, f64)>,
    // Per-call workspace.
    delta: Vec<f64>,
    heat: Vec<f64>,
    heat_dirichlet: Vec<f64>,
    field: Vec<f64>,
    rhs: Vec<f64>,
    source_sum: Vec<f64>,
    source_count: Vec<usize>,
}

impl std::fmt::Debug for HeatGeodesic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeatGeodesic")
            .field("vertices", &self.n)
            .field("faces", &self.faces)
            .field("time", &self.time)
            .field("boundary", &self.dirichlet.is_some())
            .finish()
    }
}

impl HeatGeodesic {
    /// Builds the operators and factors the heat and Poisson systems. `time` is the heat
    /// flow time `t` (in squared length units); `None` takes `h^2`, `h` the mean edge
    /// length (of the edges of non-degenerate triangles: a zero-area triangle does not
    /// change it). Fails on a mesh without any non-degenerate triangle, on a non-positive or
    /// non-finite `time`, and on non-finite coordinates.
    pub fn new(mesh: &TriMesh, time: Option<f64>) -> Result<Self> {
        mesh.check_finite()?;
        let n = mesh.vertex_count();
        let faces = mesh.triangle_count();
        let degenerate = operators::degenerate_triangles(mesh)?;
        if degenerate.iter().all(|&d| d) {
            return Err(Error::Geometry(sinew_geometry::Error::Empty(
                "the heat method needs at least one non-degenerate triangle",
            )));
        }
        let time = match time {
            Some(t) if t.is_finite() && t > 0.0 => t,
            Some(t) => {
                return Err(Error::invalid_parameter(
                    "time",
                    format!("must be positive and finite, got {t}"),
                ));
            }
            // The mean length of the edges of non-degenerate triangles: on a clean mesh
            // `operators::mean_edge_length`, and unchanged by zero-area triangles.
            None => solid_mean_edge_length(mesh, &degenerate).powi(2),
        };

        // Active vertices and their components (through non-degenerate triangles).
        let mut active = vec![false; n];
        let mut solid_edges = Vec::new();
        for (tri, &d) in mesh.triangles().iter().zip(&degenerate) {
            if !d {
                for k in 0..3 {
                    active[tri[k] as usize] = true;
                    solid_edges.push([tri[k], tri[(k + 1) % 3]]);
                }
            }
        }
        let (labels, _) = connected_components(n, &solid_edges);
        let mut component_of_label = vec![NONE; n];
        let mut component = vec![NONE; n];
        let mut pins = Vec::new();
        for v in 0..n {
            if active[v] {
                let label = labels[v] as usize;
                if component_of_label[label] == NONE {
                    component_of_label[label] = pins.len();
                    pins.push(v);
                }
                component[v] = component_of_label[label];
            }
        }
        let components = pins.len();

        let edge_map = EdgeMap::new(mesh);
        let anchor = anchors(mesh, &edge_map, &active);
        // Boundary edges: used by exactly one non-degenerate triangle (a zero-area face
        // carries no weight, so it neither closes a hole nor opens one).
        let mut solid_count = vec![0u32; edge_map.edges().len()];
        for (t, &d) in degenerate.iter().enumerate() {
            if !d {
                for k in 0..3 {
                    solid_count[edge_map.opposite_edge(t, k)] += 1;
                }
            }
        }
        let mut boundary = vec![false; n];
        for (e, &count) in edge_map.edges().iter().zip(&solid_count) {
            if count == 1 {
                boundary[e[0] as usize] = true;
                boundary[e[1] as usize] = true;
            }
        }

        let l = operators::cotangent_laplacian(mesh)?;
        let mass = operators::mass_diagonal(mesh, MassKind::Voronoi)?;
        let mut heat_matrix = l.clone();
        {
            let (offsets, columns, values) = heat_matrix.csr_data_mut();
            for i in 0..n {
                for k in offsets[i]..offsets[i + 1] {
                    values[k] *= -time;
                    if columns[k] == i {
                        values[k] += mass[i];
                    }
                }
            }
        }
        let inactive: Vec<usize> = (0..n).filter(|&v| !active[v]).collect();
        let neumann = ZeroFixed::new(&heat_matrix, inactive.clone())?;
        let dirichlet = if boundary.iter().any(|&b| b) {
            let known = (0..n).filter(|&v| !active[v] || boundary[v]).collect();
            Some(ZeroFixed::new(&heat_matrix, known)?)
        } else {
            None
        };
        let mut poisson_matrix = l;
        for v in poisson_matrix.values_mut() {
            *v = -*v;
        }
        let mut known = inactive;
        known.extend_from_slice(&pins);
        let poisson = ZeroFixed::new(&poisson_matrix, known)?;

        let gradient = operators::gradient(mesh)?;
        let gradient_t = gradient.transpose();
        let areas = mesh
            .triangle_areas()
            .into_iter()
            .zip(&degenerate)
            .map(|(a, &d)| if d { 0.0 } else { a })
            .collect();
        Ok(HeatGeodesic {
            n,
            faces,
            time,
            gradient,
            gradient_t,
            areas,
            neumann,
            dirichlet,
            poisson,
            component,
            anchor,
            delta: vec![0.0; n],
            heat: vec![0.0; n],
            heat_dirichlet: vec![0.0; n],
            field: vec![0.0; 3 * faces],
            rhs: vec![0.0; n],
            source_sum: vec![0.0; components],
            source_count: vec![0; components],
        })
    }

    /// Number of mesh vertices.
    pub fn vertex_count(&self) -> usize {
        self.n
    }

    /// The heat flow time `t` in use.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Whether the mesh has boundary edges (and the Neumann and Dirichlet heat solutions
    /// are averaged).
    pub fn has_boundary(&self) -> bool {
        self.dirichlet.is_some()
    }

    /// Writes the approximate geodesic distance from the nearest of `sources` (vertex
    /// indices; repeats are allowed and, as in libigl, weigh the final shift) to every
    /// vertex into `out` (`out.len() == vertex_count()`). Zero at a single source;
    /// `f64::INFINITY` where no source can be reached. Allocation-free after the first
    /// call.
    pub fn distance(&mut self, sources: &[usize], out: &mut [f64]) -> Result<()> {
        if sources.is_empty() {
            return Err(Error::invalid_parameter(
                "sources",
                "at least one source vertex is needed",
            ));
        }
        if let Some((i, &s)) = sources.iter().enumerate().find(|&(_, &s)| s >= self.n) {
            return Err(Error::invalid_parameter(
                "sources",
                format!(
                    "entry {i} is vertex {s}, but the mesh has {} vertices",
                    self.n
                ),
            ));
        }
        if out.len() != self.n {
            return Err(Error::DimensionMismatch {
                what: "distance output",
                expected: self.n,
                got: out.len(),
            });
        }

        // 1. Heat flow from the sources (moved to their anchors when inactive).
        self.delta.fill(0.0);
        for &s in sources {
            let (a, _) = self.anchor[s];
            if a != NONE {
                self.delta[a] = 1.0;
            }
        }
        self.neumann.solve(&self.delta, &mut self.heat)?;
        if let Some(dirichlet) = self.dirichlet.as_mut() {
            dirichlet.solve(&self.delta, &mut self.heat_dirichlet)?;
            for (u, ud) in self.heat.iter_mut().zip(&self.heat_dirichlet) {
                *u = 0.5 * (*u + ud);
            }
        }

        // 2. Normalized negative gradient, weighted by the face areas.
        multiply_into(&self.gradient, &self.heat, &mut self.field);
        let f = self.faces;
        for t in 0..f {
            let g = [self.field[t], self.field[f + t], self.field[2 * f + t]];
            let largest = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let norm = largest * g.iter().map(|v| (v / largest).powi(2)).sum::<f64>().sqrt();
            let scale = if largest > 0.0 && norm > 0.0 && norm.is_finite() {
                -self.areas[t] / norm
            } else {
                0.0
            };
            for d in 0..3 {
                self.field[d * f + t] = g[d] * scale;
            }
        }

        // 3. Poisson problem -L phi = G^T A X, pinned vertices at zero.
        multiply_into(&self.gradient_t, &self.field, &mut self.rhs);
        self.poisson.solve(&self.rhs, out)?;

        // Shift each component so that its sources average zero.
        self.source_sum.fill(0.0);
        self.source_count.fill(0);
        for &s in sources {
            let (a, _) = self.anchor[s];
            if a != NONE {
                let c = self.component[a];
                self.source_sum[c] += out[a];
                self.source_count[c] += 1;
            }
        }
        for v in 0..self.n {
            let c = self.component[v];
            if c != NONE {
                out[v] = if self.source_count[c] > 0 {
                    out[v] - self.source_sum[c] / self.source_count[c] as f64
                } else {
                    f64::INFINITY
                };
            }
        }
        // Inactive vertices: through their anchor; inactive sources are at zero.
        for v in 0..self.n {
            if self.component[v] == NONE {
                let (a, length) = self.anchor[v];
                out[v] = if a == NONE {
                    f64::INFINITY
                } else {
                    out[a] + length
                };
            }
        }
        for &s in sources {
            if self.component[s] == NONE {
                out[s] = 0.0;
            }
        }
        Ok(())
    }
}

/// The mean length of the unique edges of the non-degenerate triangles (there is at
/// least one).
fn solid_mean_edge_length(mesh: &TriMesh, degenerate: &[bool]) -> f64 {
    let edges = EdgeMap::new(mesh);
    let mut solid = vec![false; edges.edges().len()];
    for (t, &d) in degenerate.iter().enumerate() {
        if !d {
            for k in 0..3 {
                solid[edges.opposite_edge(t, k)] = true;
            }
        }
    }
    let p = mesh.positions();
    let (total, count) = edges.edges().iter().zip(&solid).filter(|(_, s)| **s).fold(
        (0.0, 0usize),
        |(total, count), (&[a, b], _)| {
            (total + (p[a as usize] - p[b as usize]).length(), count + 1)
        },
    );
    total / count as f64
}

/// For every vertex, the nearest active vertex along mesh edges and the path length
/// (multi-source Dijkstra from all active vertices): `(v, 0)` for an active `v`,
/// `(NONE, inf)` when no active vertex is reachable.
fn anchors(mesh: &TriMesh, edge_map: &EdgeMap, active: &[bool]) -> Vec<(usize, f64)> {
    let n = mesh.vertex_count();
    let mut anchor: Vec<(usize, f64)> = (0..n)
        .map(|v| {
            if active[v] {
                (v, 0.0)
            } else {
                (NONE, f64::INFINITY)
            }
        })
        .collect();
    if active.iter().all(|&a| a) {
        return anchor;
    }
    let p = mesh.positions();
    let mut neighbors: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for &[a, b] in edge_map.edges() {
        let (a, b) = (a as usize, b as usize);
        let length = (p[a] - p[b]).length();
        neighbors[a].push((b, length));
        neighbors[b].push((a, length));
    }
    let mut heap: BinaryHeap<Candidate> = (0..n)
        .filter(|&v| active[v])
        .map(|v| Candidate(0.0, v))
        .collect();
    while let Some(Candidate(dist, v)) = heap.pop() {
        if dist > anchor[v].1 {
            continue; // a stale entry
        }
        for &(u, length) in &neighbors[v] {
            if !active[u] && dist + length < anchor[u].1 {
                anchor[u] = (anchor[v].0, dist + length);
                heap.push(Candidate(dist + length, u));
            }
        }
    }
    anchor
}

/// Options of [`heat_weights`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeatWeightsOptions {
    /// The screening strength `c` of `H_jj = c / d_j^2` (dimensionless, `>= 0`).
    /// Baran and Popovic use 1; 0 gives harmonic interpolation of the handle values.
    pub strength: f64,
    /// Heat-method time for the geodesic distances `d_j` (squared length units); `None`
    /// takes the mean edge length squared. Unused when `strength == 0`.
    pub time: Option<f64>,
}

impl Default for HeatWeightsOptions {
    fn default() -> Self {
        HeatWeightsOptions {
            strength: 1.0,
            time: None,
        }
    }
}

/// Dense per-vertex weights, one per handle set: see [`heat_weights`].
#[derive(Clone, Debug, PartialEq)]
pub struct HandleWeights {
    vertex_count: usize,
    handle_count: usize,
    /// Vertex-major: `weights[v * handle_count + k]`.
    weights: Vec<f64>,
    clamped: usize,
}

impl HandleWeights {
    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Number of handle sets (weight functions).
    pub fn handle_count(&self) -> usize {
        self.handle_count
    }

    /// All weights, vertex-major: `as_slice()[v * handle_count() + k]`.
    pub fn as_slice(&self) -> &[f64] {
        &self.weights
    }

    /// The weights of vertex `v` (one per handle set); `None` out of range.
    pub fn vertex(&self, v: usize) -> Option<&[f64]> {
        (v < self.vertex_count)
            .then(|| &self.weights[v * self.handle_count..(v + 1) * self.handle_count])
    }

    /// Weight function `k` at every vertex; `None` out of range.
    pub fn handle(&self, k: usize) -> Option<Vec<f64>> {
        (k < self.handle_count).then(|| {
            self.weights
                .chunks_exact(self.handle_count)
                .map(|w| w[k])
                .collect()
        })
    }

    /// How many negative values (possible on meshes with negative cotangent weights)
    /// were clamped to zero before renormalization.
    pub fn clamped(&self) -> usize {
        self.clamped
    }

    /// The `k` largest weights of every vertex, renormalized to sum to one, for
    /// skinning. Ties go to the lower handle index; vertices with fewer than `k`
    /// handles are padded with weight 0 on handle 0.
    pub fn sparsify(&self, k: usize) -> Result<SparseWeights> {
        if k == 0 {
            return Err(Error::invalid_parameter(
                "k",
                "at least one influence per vertex is needed",
            ));
        }
        let m = self.handle_count;
        let mut indices = Vec::with_capacity(self.vertex_count * k);
        let mut weights = Vec::with_capacity(self.vertex_count * k);
        let mut order: Vec<usize> = Vec::with_capacity(m);
        for row in self.weights.chunks_exact(m) {
            order.clear();
            order.extend(0..m);
            order.sort_by(|&a, &b| row[b].total_cmp(&row[a]).then(a.cmp(&b)));
            let kept = k.min(m);
            let total: f64 = order[..kept].iter().map(|&h| row[h]).sum();
            for &h in &order[..kept] {
                indices.push(h as u32);
                weights.push(if total > 0.0 { row[h] / total } else { 0.0 });
            }
            for _ in kept..k {
                indices.push(0);
                weights.push(0.0);
            }
        }
        Ok(SparseWeights {
            influences: k,
            indices,
            weights,
        })
    }
}

/// At most `influences` (handle, weight) pairs per vertex, vertex-major, weights summing
/// to one (the layout of skinning influences).
#[derive(Clone, Debug, PartialEq)]
pub struct SparseWeights {
    influences: usize,
    indices: Vec<u32>,
    weights: Vec<f64>,
}

impl SparseWeights {
    /// Influences per vertex.
    pub fn influences(&self) -> usize {
        self.influences
    }

    /// Handle indices, `influences()` per vertex.
    pub fn indices(&self) -> &[u32] {
        &self.indices
    }

    /// Weights, `influences()` per vertex, largest first.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The handles and weights of vertex `v`; `None` out of range.
    pub fn vertex(&self, v: usize) -> Option<(&[u32], &[f64])> {
        let k = self.influences;
        let range = v.checked_mul(k)?..(v + 1).checked_mul(k)?;
        Some((self.indices.get(range.clone())?, self.weights.get(range)?))
    }
}

/// Heat-equilibrium (or, with `strength = 0`, harmonic) weights for the given disjoint,
/// non-empty handle vertex sets: one function per set, 1 on its own handles, 0 on the
/// other sets' handles, non-negative and summing to 1 at every vertex. See the module
/// documentation for the system and why it is a partition of unity.
///
/// Errors name the problem: no handle sets, an empty set, an out-of-range or repeated
/// handle vertex, a handle on no non-degenerate triangle, a connected part of the mesh
/// with no handle ([`Error::Unconstrained`], naming one of its vertices), a negative or
/// non-finite strength.
///
/// Defects of scanned meshes: a vertex on degenerate triangles only takes the weights of
/// the nearest vertex reached along mesh edges that is on a non-degenerate triangle; a
/// vertex that reaches none (an **unreferenced vertex**, or a part of the mesh made of
/// degenerate triangles only) is refused with [`Error::Unconstrained`] naming it (no
/// handle can reach it, so it has no weights; remove unreferenced vertices first, e.g.
/// after `sinew info` lists them). A connected component without a handle is refused the
/// same way. Coincident vertices are separate vertices, holes and non-manifold edges need
/// nothing special, and zero-area triangles change nothing (with the default time too).
pub fn heat_weights(
    mesh: &TriMesh,
    handle_sets: &[Vec<usize>],
    options: &HeatWeightsOptions,
) -> Result<HandleWeights> {
    let n = mesh.vertex_count();
    let m = handle_sets.len();
    if m == 0 {
        return Err(Error::invalid_parameter(
            "handle_sets",
            "at least one handle set is needed",
        ));
    }
    if !(options.strength.is_finite() && options.strength >= 0.0) {
        return Err(Error::invalid_parameter(
            "strength",
            format!("must be finite and non-negative, got {}", options.strength),
        ));
    }
    // Which set each handle vertex belongs to.
    let mut owner = vec![NONE; n];
    for (k, set) in handle_sets.iter().enumerate() {
        if set.is_empty() {
            return Err(Error::invalid_parameter(
                "handle_sets",
                format!("set {k} is empty"),
            ));
        }
        for &v in set {
            if v >= n {
                return Err(Error::invalid_parameter(
                    "handle_sets",
                    format!("set {k} names vertex {v}, but the mesh has {n} vertices"),
                ));
            }
            if owner[v] != NONE {
                return Err(Error::invalid_parameter(
                    "handle_sets",
                    format!(
                        "vertex {v} is a handle twice (in set {} and in set {k})",
                        owner[v]
                    ),
                ));
            }
            owner[v] = k;
        }
    }

    let mut geodesic = HeatGeodesic::new(mesh, options.time)?;
    for (k, set) in handle_sets.iter().enumerate() {
        if let Some(&v) = set.iter().find(|&&v| geodesic.component[v] == NONE) {
            return Err(Error::invalid_parameter(
                "handle_sets",
                format!("handle vertex {v} (set {k}) lies on no non-degenerate triangle"),
            ));
        }
    }
    let mut has_handle = vec![false; geodesic.source_sum.len()];
    for v in 0..n {
        if owner[v] != NONE {
            has_handle[geodesic.component[v]] = true;
        }
    }
    for v in 0..n {
        let (a, _) = geodesic.anchor[v];
        if a == NONE || !has_handle[geodesic.component[a]] {
            return Err(Error::Unconstrained { vertex: v });
        }
    }

    // Nearest handle set and distance to it at every vertex.
    let mut nearest = vec![0usize; n];
    let mut distance = vec![f64::INFINITY; n];
    if options.strength > 0.0 {
        let mut d = vec![0.0; n];
        for (k, set) in handle_sets.iter().enumerate() {
            geodesic.distance(set, &mut d)?;
            for v in 0..n {
                if d[v] < distance[v] {
                    distance[v] = d[v];
                    nearest[v] = k;
                }
            }
        }
    }
    let floor = 1e-6 * operators::mean_edge_length(mesh)?;

    // The system over the active, non-handle vertices.
    let l = operators::cotangent_laplacian(mesh)?;
    let mass = operators::mass_diagonal(mesh, MassKind::Voronoi)?;
    let screen: Vec<f64> = (0..n)
        .map(|v| {
            if options.strength > 0.0 && owner[v] == NONE && distance[v].is_finite() {
                options.strength * mass[v] / distance[v].max(floor).powi(2)
            } else {
                0.0
            }
        })
        .collect();
    let mut system = l;
    {
        let (offsets, columns, values) = system.csr_data_mut();
        for i in 0..n {
            for k in offsets[i]..offsets[i + 1] {
                values[k] = -values[k];
                if columns[k] == i {
                    values[k] += screen[i];
                }
            }
        }
    }
    // Known: every handle (1 on its own set, 0 on the others) and every inactive vertex
    // (a zero row; its weights are copied from its anchor below).
    let known: Vec<usize> = (0..n)
        .filter(|&v| owner[v] != NONE || geodesic.component[v] == NONE)
        .collect();
    let null_space = if options.strength > 0.0 {
        NullSpace::Definite
    } else {
        NullSpace::ConstantPerComponent
    };
    let mut solver =
        FixedSolver::with_options(&system, &known, null_space, &CholeskyOptions::default())?;
    let mut weights = vec![0.0; n * m];
    let mut known_values = vec![0.0; known.len()];
    let mut b = vec![0.0; n];
    let mut column = vec![0.0; n];
    for k in 0..m {
        for (value, &v) in known_values.iter_mut().zip(&known) {
            *value = if owner[v] == k { 1.0 } else { 0.0 };
        }
        for v in 0..n {
            b[v] = if nearest[v] == k { screen[v] } else { 0.0 };
        }
        if solver.free().is_empty() {
            column.fill(0.0);
            for (&v, &value) in known.iter().zip(&known_values) {
                column[v] = value;
            }
        } else {
            solver.solve_scalar(Some(&b), &known_values, &mut column)?;
        }
        for v in 0..n {
            weights[v * m + k] = column[v];
        }
    }
    // Inactive vertices copy their anchor.
    for v in 0..n {
        if geodesic.component[v] == NONE {
            let (a, _) = geodesic.anchor[v];
            weights.copy_within(a * m..(a + 1) * m, v * m);
        }
    }
    let mut clamped = 0;
    for row in weights.chunks_exact_mut(m) {
        for w in row.iter_mut() {
            if *w < 0.0 {
                *w = 0.0;
                clamped += 1;
            }
        }
        let total: f64 = row.iter().sum();
        for w in row.iter_mut() {
            *w /= total;
        }
    }
    Ok(HandleWeights {
        vertex_count: n,
        handle_count: m,
        weights,
        clamped,
    })
}
