//! Harmonic cage coordinates (Joshi, Meyer, DeRose, Green and Sanocki 2007, "Harmonic
//! Coordinates for Character Articulation"), solved on a regular grid as in the paper.
//!
//! # The coordinates
//!
//! For a closed triangle cage with vertices `c_1 .. c_m`, the harmonic coordinate `h_i` of
//! cage vertex `i` is the function on the cage's interior `Omega` with
//!
//! ```text
//! laplace(h_i) = 0         in Omega,
//! h_i = hat_i              on the cage surface,
//! ```
//!
//! where `hat_i` is the piecewise linear hat function of vertex `i` on the cage's
//! triangles (its barycentric coordinate on every triangle that uses it, zero on the
//! others). A point `x` inside the cage deforms to `x' = sum_i h_i(x) c'_i` for new cage
//! positions `c'`. Because `sum_i hat_i = 1` and `sum_i hat_i c_i = y` on the surface,
//! and constants and linear functions are harmonic, the coordinates are a partition of
//! unity and reproduce linear functions (`sum_i h_i(x) c_i = x`), so an affine map of the
//! cage moves the points by the same map. By the maximum principle they lie in `[0, 1]`:
//! unlike mean value coordinates they never go negative, also in concave cages, and their
//! influence does not reach across a gap of the cage (the paper's motivation).
//!
//! # The discretization (the paper's section 3)
//!
//! The cage's bounding box, padded by [`PAD`] cells, gets a regular grid of spacing
//! `h = (longest side of the box) / resolution`. Every node gets its distance `d` to the
//! cage and the closest point on it (by rasterizing each triangle into the nodes within
//! `2h` of it). Then
//!
//! - **boundary nodes**, `d < h`: the value of every coordinate is the hat function at the
//!   closest point on the cage (three barycentric weights);
//! - the other nodes fall into 6-connected components, which never cross the cage (two
//!   neighbours on either side of a surface are `h` apart, so one is within `h / 2` of
//!   it); a component whose seed node has generalized winding number
//!   `|sum_T Omega_T(x) / 4 pi| > 1/2` (solid angles of the cage's triangles, van
//!   Oosterom and Strackee 1983) is **interior**, the others **exterior**; exterior nodes
//!   with `d < 2h` keep their closest-point values (a halo, so that points near the cage
//!   have all eight cell corners valued);
//! - on the interior nodes the 7-point Laplacian,
//!   `6 u_k - sum_(neighbours l) u_l = 0`, with the boundary neighbours' values moved to
//!   the right-hand side. An interior node is never next to an unvalued exterior one, so
//!   the system is closed; it is symmetric positive definite (a diagonally dominant
//!   M-matrix) and is factorized once with [`crate::linalg::SparseCholesky`] (geometric
//!   nested dissection order), then solved for all `m` coordinates in blocks of columns.
//!
//! A point's coordinates are the trilinear interpolation of the eight corners of its
//! grid cell. Points outside the cage are accepted while their cell's corners all have
//! values (within about `h` of the cage); farther out they are refused: harmonic
//! coordinates are defined inside the cage only.
//!
//! # Accuracy
//!
//! The 7-point Laplacian and trilinear interpolation are exact on linear functions, and
//! the discrete solution obeys the discrete maximum principle (the matrix is an
//! M-matrix). So the discrete coordinates are exactly non-negative (up to round-off) and
//! a partition of unity, and the linear-reproduction error `|sum_i h_i(x) c_i - x|` is at
//! most the largest distance from a valued node to its closest cage point: below `h` for
//! a point whose cell has only boundary and interior corners, below `2h` with halo
//! corners. The coordinates themselves converge as `O(h)` (the closest-point boundary
//! values are first-order accurate), which the tests measure.
//!
//! # On a tet mesh
//!
//! [`HarmonicCage::from_tet_mesh`] solves the same problem on a given tet mesh of the
//! cage's interior with linear finite elements (the cotangent tet Laplacian), Dirichlet
//! values at its boundary vertices and barycentric interpolation; see there.
//!
//! # Storage
//!
//! Coordinates whose magnitude is at most [`HarmonicCageOptions::drop_below`] are dropped
//! and each point's kept coordinates are rescaled to sum to one; they are kept in
//! compressed rows (CSR), and rows that kept every coordinate are read as dense rows.
//! The per-frame deformation touches only the kept coordinates, which pays where many of
//! a point's coordinates are negligible; in the convex cage of the benchmark and the L
//! of example 24 nearly all are kept (the figures are in `BENCHMARKS.md`).

use glam::DVec3;
use nalgebra_sparse::CsrMatrix;
use rayon::prelude::*;
use sinew_geometry::{Aabb, TetMesh, TriMesh};

use super::cage::{closest_on_triangle, validate_cage};
use crate::error::{Error, Result};
use crate::linalg::{CholeskyOptions, Ordering, SparseCholesky};

/// Padding of the grid around the cage's bounding box, in cells (the halo reaches `2h`).
pub const PAD: usize = 3;

/// Largest accepted [`HarmonicCageOptions::resolution`].
pub const MAX_RESOLUTION: usize = 512;

/// Options of [`HarmonicCage::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HarmonicCageOptions {
    /// Grid cells along the longest side of the cage's bounding box (the spacing is
    /// `h = longest side / resolution`). At least 4, at most [`MAX_RESOLUTION`]. The cost
    /// grows about as `resolution^4` (the factorization) plus
    /// `cage vertices x resolution^3 x log` (the solves). Default 32.
    pub resolution: usize,
    /// Coordinates of magnitude at or below this are dropped (and each point's kept ones
    /// rescaled to sum to one). Non-negative and finite; default `1e-9`. Zero keeps every
    /// nonzero coordinate.
    pub drop_below: f64,
}

impl Default for HarmonicCageOptions {
    fn default() -> Self {
        HarmonicCageOptions {
            resolution: 32,
            drop_below: 1e-9,
        }
    }
}

/// What the grid of a [`HarmonicCage`] was.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HarmonicCageGrid {
    /// Node spacing `h`.
    pub spacing: f64,
    /// Nodes along x, y and z.
    pub dims: [usize; 3],
    /// Position of node `(0, 0, 0)`.
    pub origin: DVec3,
    /// Interior nodes (the unknowns of the Laplace solve).
    pub interior_nodes: usize,
    /// Boundary nodes (within `h` of the cage, values from the closest cage point).
    pub boundary_nodes: usize,
    /// Exterior nodes within `2h` of the cage that keep closest-point values.
    pub halo_nodes: usize,
    /// Nonzeros of the Cholesky factor.
    pub factor_nonzeros: usize,
    /// The largest distance from a valued node to its closest cage point, over the
    /// boundary nodes next to interior ones and the valued corners of the points' cells:
    /// the bound on the linear-reproduction error of these points.
    pub max_boundary_offset: f64,
}

/// Harmonic coordinates of a set of points with respect to a cage, precomputed on a grid;
/// deforms the points for any new cage vertex positions. See the module documentation.
#[derive(Clone, Debug)]
pub struct HarmonicCage {
    cage_vertices: usize,
    /// CSR rows, one per point: `offsets[i]..offsets[i + 1]` index `columns` and `values`.
    offsets: Vec<usize>,
    columns: Vec<u32>,
    values: Vec<f64>,
    domain: Domain,
}

/// Where the Laplace equation was solved.
#[derive(Clone, Debug)]
enum Domain {
    Grid(HarmonicCageGrid),
    Tets(HarmonicCageTets),
}

/// What the tet mesh of a [`HarmonicCage::from_tet_mesh`] was.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HarmonicCageTets {
    /// Tetrahedra.
    pub tets: usize,
    /// Interior vertices (the unknowns).
    pub interior_vertices: usize,
    /// Boundary vertices (values from the cage).
    pub boundary_vertices: usize,
    /// Nonzeros of the Cholesky factor.
    pub factor_nonzeros: usize,
    /// The largest distance from a boundary vertex to the cage.
    pub max_boundary_offset: f64,
    /// Negative off-diagonal entries of the stiffness matrix (cotangent weights below
    /// zero, from obtuse dihedral angles): with none, the coordinates are non-negative.
    pub negative_weights: usize,
}

/// Node classes.
const EXTERIOR: u8 = 0;
const BOUNDARY: u8 = 1;
const HALO: u8 = 2;
const INTERIOR: u8 = 3;

/// The grid with its classification and closest-point data.
struct Grid {
    origin: DVec3,
    h: f64,
    dims: [usize; 3],
    class: Vec<u8>,
    /// Squared distance to the cage (infinite beyond `2h`).
    dist2: Vec<f64>,
    /// Closest cage triangle and barycentric weights of the closest point.
    closest: Vec<(u32, [f64; 3])>,
    /// Unknown index of interior nodes (`u32::MAX` for the others).
    unknown: Vec<u32>,
    interior: usize,
}

impl Grid {
    fn index(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }

    fn coords(&self, index: usize) -> [usize; 3] {
        let x = index % self.dims[0];
        let y = (index / self.dims[0]) % self.dims[1];
        let z = index / (self.dims[0] * self.dims[1]);
        [x, y, z]
    }

    fn position(&self, [x, y, z]: [usize; 3]) -> DVec3 {
        self.origin + self.h * DVec3::new(x as f64, y as f64, z as f64)
    }

    /// The six neighbours of a node in increasing index order (-z, -y, -x, +x, +y, +z),
    /// `None` off the grid.
    fn neighbours(&self, index: usize) -> [Option<usize>; 6] {
        let [x, y, z] = self.coords(index);
        let [nx, ny, nz] = self.dims;
        let sx = 1;
        let sy = nx;
        let sz = nx * ny;
        [
            (z > 0).then(|| index - sz),
            (y > 0).then(|| index - sy),
            (x > 0).then(|| index - sx),
            (x + 1 < nx).then(|| index + sx),
            (y + 1 < ny).then(|| index + sy),
            (z + 1 < nz).then(|| index + sz),
        ]
    }

    fn valued(&self, index: usize) -> bool {
        matches!(self.class[index], BOUNDARY | HALO)
    }
}

/// The solid angle of triangle `p` seen from `x` (van Oosterom and Strackee 1983):
/// `tan(Omega / 2) = a . (b x c) / (|a||b||c| + (a.b)|c| + (b.c)|a| + (c.a)|b|)`,
/// with `a, b, c` the corners relative to `x`; signed by the triangle's orientation.
fn solid_angle(x: DVec3, p: [DVec3; 3]) -> f64 {
    let [a, b, c] = p.map(|q| q - x);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let numerator = a.dot(b.cross(c));
    let denominator = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * numerator.atan2(denominator)
}

/// Generalized winding number of the cage at `x`: `sum_T Omega_T(x) / (4 pi)`.
fn winding_number(cage: &TriMesh, x: DVec3) -> f64 {
    let p = cage.positions();
    cage.triangles()
        .iter()
        .map(|t| solid_angle(x, t.map(|i| p[i as usize])))
        .sum::<f64>()
        / (4.0 * std::f64::consts::PI)
}

fn validate_options(options: &HarmonicCageOptions) -> Result<()> {
    if options.resolution < 4 || options.resolution > MAX_RESOLUTION {
        return Err(Error::invalid_parameter(
            "resolution",
            format!(
                "the grid resolution must be between 4 and {MAX_RESOLUTION} cells, got {}",
                options.resolution
            ),
        ));
    }
    if !(options.drop_below.is_finite() && options.drop_below >= 0.0) {
        return Err(Error::invalid_parameter(
            "drop_below",
            format!(
                "the drop tolerance must be finite and non-negative, got {}",
                options.drop_below
            ),
        ));
    }
    Ok(())
}

/// Builds the grid: closest points within `2h`, boundary nodes, components, winding
/// numbers, halo and unknown numbering.
fn build_grid(cage: &TriMesh, resolution: usize) -> Result<Grid> {
    let bounds = cage
        .bounds()
        .ok_or_else(|| Error::invalid_parameter("cage", "the cage has no vertices"))?;
    let extent = bounds.max - bounds.min;
    let longest = extent.max_element();
    let h = longest / resolution as f64;
    let cells = |e: f64| ((e / h).ceil() as usize).max(1);
    let dims = [cells(extent.x), cells(extent.y), cells(extent.z)].map(|c| c + 1 + 2 * PAD);
    let total = dims[0]
        .checked_mul(dims[1])
        .and_then(|v| v.checked_mul(dims[2]))
        .filter(|&v| v < u32::MAX as usize)
        .ok_or_else(|| {
            Error::invalid_parameter("resolution", "the grid has too many nodes for the cage")
        })?;
    let origin = bounds.min - DVec3::splat(PAD as f64 * h);
    let mut grid = Grid {
        origin,
        h,
        dims,
        class: vec![EXTERIOR; total],
        dist2: vec![f64::INFINITY; total],
        closest: vec![(0, [0.0; 3]); total],
        unknown: vec![u32::MAX; total],
        interior: 0,
    };

    // Closest points: rasterize each triangle into the nodes within 2h of its box.
    let positions = cage.positions();
    let reach = 2.0 * h;
    for (t, tri) in cage.triangles().iter().enumerate() {
        let p = tri.map(|i| positions[i as usize]);
        let lo = p[0].min(p[1]).min(p[2]) - DVec3::splat(reach);
        let hi = p[0].max(p[1]).max(p[2]) + DVec3::splat(reach);
        let range = |axis: usize| {
            let a = ((lo[axis] - origin[axis]) / h).ceil().max(0.0) as usize;
            let b = (((hi[axis] - origin[axis]) / h).floor().max(0.0) as usize).min(dims[axis] - 1);
            a..=b
        };
        for z in range(2) {
            for y in range(1) {
                for x in range(0) {
                    let node = grid.index(x, y, z);
                    let q = grid.position([x, y, z]);
                    let (closest, bary) = closest_on_triangle(q, p);
                    let d2 = (closest - q).length_squared();
                    if d2 < grid.dist2[node] {
                        grid.dist2[node] = d2;
                        grid.closest[node] = (t as u32, bary);
                    }
                }
            }
        }
    }

    // Boundary nodes, then the components of the others.
    let h2 = h * h;
    for node in 0..total {
        if grid.dist2[node] < h2 {
            grid.class[node] = BOUNDARY;
        }
    }
    let mut component = vec![u32::MAX; total];
    let mut stack = Vec::new();
    let mut members = Vec::new();
    for seed in 0..total {
        if grid.class[seed] == BOUNDARY || component[seed] != u32::MAX {
            continue;
        }
        members.clear();
        component[seed] = seed as u32;
        stack.push(seed);
        while let Some(node) = stack.pop() {
            members.push(node);
            for nb in grid.neighbours(node).into_iter().flatten() {
                if grid.class[nb] != BOUNDARY && component[nb] == u32::MAX {
                    component[nb] = seed as u32;
                    stack.push(nb);
                }
            }
        }
        let inside = winding_number(cage, grid.position(grid.coords(seed))).abs() > 0.5;
        for &node in &members {
            grid.class[node] = if inside {
                INTERIOR
            } else if grid.dist2[node] < 4.0 * h2 {
                HALO
            } else {
                EXTERIOR
            };
        }
    }
    let mut next = 0u32;
    for node in 0..total {
        if grid.class[node] == INTERIOR {
            grid.unknown[node] = next;
            next += 1;
        }
    }
    grid.interior = next as usize;
    Ok(grid)
}

/// The 7-point Laplacian on the interior nodes and the boundary terms of its right-hand
/// sides: `(unknown, cage vertex, value)`, sorted by cage vertex; and the largest
/// distance from a boundary node that enters them to its closest cage point.
type Assembled = (CsrMatrix<f64>, Vec<(u32, u32, f64)>, f64);

fn assemble(grid: &Grid, cage: &TriMesh) -> Result<Assembled> {
    let n = grid.interior;
    let mut offsets = Vec::with_capacity(n + 1);
    let mut columns = Vec::with_capacity(7 * n);
    let mut values = Vec::with_capacity(7 * n);
    let mut terms = Vec::new();
    let mut max_offset = 0.0f64;
    offsets.push(0);
    for node in 0..grid.class.len() {
        let k = grid.unknown[node];
        if k == u32::MAX {
            continue;
        }
        let neighbours = grid.neighbours(node);
        let mut diagonal_done = false;
        for (slot, nb) in neighbours.into_iter().enumerate() {
            if slot == 3 && !diagonal_done {
                columns.push(k as usize);
                values.push(6.0);
                diagonal_done = true;
            }
            let Some(nb) = nb else {
                return Err(Error::invalid_parameter(
                    "cage",
                    format!("interior grid node {node} lies on the grid's edge"),
                ));
            };
            if grid.class[nb] == INTERIOR {
                columns.push(grid.unknown[nb] as usize);
                values.push(-1.0);
            } else if grid.valued(nb) {
                let (t, bary) = grid.closest[nb];
                max_offset = max_offset.max(grid.dist2[nb]);
                let tri = cage.triangles()[t as usize];
                for (corner, &b) in tri.iter().zip(&bary) {
                    if b != 0.0 {
                        terms.push((k, *corner, b));
                    }
                }
            } else {
                return Err(Error::invalid_parameter(
                    "cage",
                    format!(
                        "interior grid node {node} is next to exterior node {nb} that no boundary separates"
                    ),
                ));
            }
        }
        offsets.push(columns.len());
    }
    terms.sort_unstable_by_key(|&(k, v, _)| (v, k));
    let a = CsrMatrix::try_from_csr_data(n, n, offsets, columns, values)
        .map_err(|e| Error::LinearAlgebra(format!("grid Laplacian: {e}")))?;
    Ok((a, terms, max_offset.sqrt()))
}

/// Columns solved together: a block of right-hand sides of about 4M values.
fn block_columns(unknowns: usize, cage_vertices: usize) -> usize {
    ((1usize << 22) / unknowns.max(1))
        .clamp(8, 128)
        .min(cage_vertices.max(1))
}

impl HarmonicCage {
    /// Validates the cage ([`super::cage::validate_cage`]) and the options, builds the
    /// grid, solves Laplace's equation for every cage vertex and interpolates the
    /// coordinates of every point. Fails on a non-finite point ([`Error::NonFinite`]), on
    /// a point outside the cage farther than the grid's halo, and on bad options (the
    /// error names `resolution` or `drop_below`).
    pub fn new(cage: &TriMesh, points: &[DVec3], options: &HarmonicCageOptions) -> Result<Self> {
        validate_cage(cage)?;
        validate_options(options)?;
        if let Some(index) = points.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "points",
                index,
            });
        }
        let m = cage.vertex_count();
        let grid = build_grid(cage, options.resolution)?;

        // Each point's cell: boundary and halo corners go straight into its dense row,
        // interior corners are kept for the solves.
        let mut dense = vec![0.0; points.len() * m];
        let mut corner_offsets = Vec::with_capacity(points.len() + 1);
        let mut corners: Vec<(u32, f64)> = Vec::with_capacity(8 * points.len());
        corner_offsets.push(0);
        let mut max_offset = 0.0f64;
        let mut used = vec![false; grid.class.len()];
        for (i, &x) in points.iter().enumerate() {
            let local = (x - grid.origin) / grid.h;
            let mut cell = [0usize; 3];
            let mut frac = [0.0; 3];
            for axis in 0..3 {
                let c = local[axis].floor();
                if c < 0.0 || c > (grid.dims[axis] - 1) as f64 {
                    return Err(outside(i, x));
                }
                let c = (c as usize).min(grid.dims[axis] - 2);
                cell[axis] = c;
                frac[axis] = local[axis] - c as f64;
            }
            let row = &mut dense[i * m..(i + 1) * m];
            for corner in 0..8 {
                let bit = [corner & 1, (corner >> 1) & 1, (corner >> 2) & 1];
                let weight: f64 = (0..3)
                    .map(|a| if bit[a] == 1 { frac[a] } else { 1.0 - frac[a] })
                    .product();
                if weight == 0.0 {
                    continue;
                }
                let node = grid.index(cell[0] + bit[0], cell[1] + bit[1], cell[2] + bit[2]);
                match grid.class[node] {
                    INTERIOR => corners.push((grid.unknown[node], weight)),
                    BOUNDARY | HALO => {
                        let (t, bary) = grid.closest[node];
                        let tri = cage.triangles()[t as usize];
                        for (&v, &b) in tri.iter().zip(&bary) {
                            row[v as usize] += weight * b;
                        }
                        if !used[node] {
                            used[node] = true;
                            max_offset = max_offset.max(grid.dist2[node].sqrt());
                        }
                    }
                    _ => return Err(outside(i, x)),
                }
            }
            corner_offsets.push(corners.len());
        }

        // The Laplace solves, a block of cage vertices at a time.
        let (a, terms, rhs_offset) = assemble(&grid, cage)?;
        let max_offset = max_offset.max(rhs_offset);
        let n = grid.interior;
        let factor_nonzeros = solve_into_rows(
            &a,
            &terms,
            || {
                (0..grid.class.len())
                    .filter(|&node| grid.class[node] == INTERIOR)
                    .map(|node| grid.position(grid.coords(node)))
                    .collect()
            },
            &Interpolation {
                corners: &corners,
                offsets: &corner_offsets,
            },
            m,
            &mut dense,
        )?;
        let (offsets, columns, values) = compress(&dense, m, points.len(), options.drop_below)?;
        let boundary_nodes = grid.class.iter().filter(|&&c| c == BOUNDARY).count();
        let halo_nodes = grid.class.iter().filter(|&&c| c == HALO).count();
        Ok(HarmonicCage {
            cage_vertices: m,
            offsets,
            columns,
            values,
            domain: Domain::Grid(HarmonicCageGrid {
                spacing: grid.h,
                dims: grid.dims,
                origin: grid.origin,
                interior_nodes: n,
                boundary_nodes,
                halo_nodes,
                factor_nonzeros,
                max_boundary_offset: max_offset,
            }),
        })
    }

    /// Harmonic coordinates solved on a tet mesh of the cage's interior instead of a grid:
    /// the cotangent tet Laplacian `L_ij = -sum_t V_t grad phi_i . grad phi_j` (linear
    /// finite elements), Dirichlet values on the tet mesh's boundary vertices (the hat
    /// functions at their closest cage point), `(-L)_II u_I = L_IB u_B` factorized once
    /// and solved for every cage vertex, and each point's coordinates the barycentric
    /// interpolation in its tetrahedron. Linear functions are reproduced to round-off
    /// (linear elements are exact on them); the coordinates are non-negative where no
    /// cotangent weight is negative (no obtuse dihedral angles, reported in
    /// [`HarmonicCageTets::negative_weights`]).
    ///
    /// Fails when a boundary vertex of the tet mesh is farther than `1e-6` of the cage's
    /// diagonal from the cage (the mesh must fill the cage, as a tet mesh built from it
    /// does), when a point lies in no tetrahedron, and on `drop_below` as in
    /// [`HarmonicCageOptions`].
    pub fn from_tet_mesh(
        cage: &TriMesh,
        tets: &TetMesh,
        points: &[DVec3],
        drop_below: f64,
    ) -> Result<Self> {
        validate_cage(cage)?;
        validate_options(&HarmonicCageOptions {
            drop_below,
            ..HarmonicCageOptions::default()
        })?;
        tets.check_finite()?;
        if let Some(index) = points.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "points",
                index,
            });
        }
        if tets.tet_count() == 0 {
            return Err(Error::invalid_parameter(
                "tets",
                "the tet mesh has no tetrahedra",
            ));
        }
        let m = cage.vertex_count();
        let nv = tets.vertex_count();
        let diagonal = cage.bounds().map_or(0.0, |b| b.diagonal());

        // Boundary vertices and their closest cage points.
        let mut on_boundary = vec![false; nv];
        for t in tets.boundary_triangles() {
            for v in t {
                on_boundary[v as usize] = true;
            }
        }
        let mut used = vec![false; nv];
        for t in tets.tets() {
            for &v in t {
                used[v as usize] = true;
            }
        }
        let boundary: Vec<usize> = (0..nv).filter(|&v| on_boundary[v]).collect();
        let cage_p = cage.positions();
        let closest: Vec<(f64, u32, [f64; 3])> = boundary
            .par_iter()
            .map(|&v| {
                let x = tets.positions()[v];
                cage.triangles()
                    .iter()
                    .enumerate()
                    .map(|(t, tri)| {
                        let (q, bary) = closest_on_triangle(x, tri.map(|i| cage_p[i as usize]));
                        ((q - x).length(), t as u32, bary)
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .unwrap_or((f64::INFINITY, 0, [0.0; 3]))
            })
            .collect();
        let mut max_offset = 0.0f64;
        for (&v, &(d, _, _)) in boundary.iter().zip(&closest) {
            if d.is_nan() || d > 1e-6 * diagonal {
                return Err(Error::invalid_parameter(
                    "tets",
                    format!(
                        "boundary vertex {v} of the tet mesh is {d:.3e} from the cage: the tet mesh must fill the cage"
                    ),
                ));
            }
            max_offset = max_offset.max(d);
        }
        // Boundary value rows (sparse hats) by tet vertex; unknown numbers for the rest.
        let mut hat: Vec<Option<(u32, [f64; 3])>> = vec![None; nv];
        for (&v, &(_, t, bary)) in boundary.iter().zip(&closest) {
            hat[v] = Some((t, bary));
        }
        let mut unknown = vec![u32::MAX; nv];
        let mut n = 0u32;
        for v in 0..nv {
            if used[v] && !on_boundary[v] {
                unknown[v] = n;
                n += 1;
            }
        }
        let n = n as usize;

        // (-L)_II and the right-hand side terms L_IB f_B.
        let l = sinew_geometry::operators::tet_cotangent_laplacian(tets)?;
        let (l_offsets, l_columns, l_values) = l.csr_data();
        let mut offsets = Vec::with_capacity(n + 1);
        let mut columns = Vec::new();
        let mut values = Vec::new();
        let mut terms = Vec::new();
        let mut negative_weights = 0;
        // Zero weights (right dihedral angles) may round to tiny negatives.
        let scale = l_values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        offsets.push(0);
        for v in 0..nv {
            let k = unknown[v];
            if k == u32::MAX {
                continue;
            }
            for e in l_offsets[v]..l_offsets[v + 1] {
                let (c, value) = (l_columns[e], l_values[e]);
                if c != v && value < -1e-12 * scale {
                    negative_weights += 1;
                }
                if unknown[c] != u32::MAX {
                    columns.push(unknown[c] as usize);
                    values.push(-value);
                } else if let Some((t, bary)) = hat[c] {
                    let tri = cage.triangles()[t as usize];
                    for (&corner, &b) in tri.iter().zip(&bary) {
                        if b != 0.0 {
                            terms.push((k, corner, value * b));
                        }
                    }
                }
            }
            offsets.push(columns.len());
        }
        terms.sort_unstable_by_key(|&(k, v, _)| (v, k));
        let a = CsrMatrix::try_from_csr_data(n, n, offsets, columns, values)
            .map_err(|e| Error::LinearAlgebra(format!("tet Laplacian: {e}")))?;

        // Point location: tets bucketed by their boxes on a coarse grid.
        let locator = TetLocator::new(tets);
        let mut dense = vec![0.0; points.len() * m];
        let mut corner_offsets = Vec::with_capacity(points.len() + 1);
        let mut corners: Vec<(u32, f64)> = Vec::with_capacity(4 * points.len());
        corner_offsets.push(0);
        for (i, &x) in points.iter().enumerate() {
            let (tet, lambda) = locator.locate(tets, x).ok_or_else(|| outside(i, x))?;
            let row = &mut dense[i * m..(i + 1) * m];
            for (&v, &w) in tets.tets()[tet].iter().zip(&lambda) {
                let v = v as usize;
                if unknown[v] != u32::MAX {
                    corners.push((unknown[v], w));
                } else if let Some((t, bary)) = hat[v] {
                    let tri = cage.triangles()[t as usize];
                    for (&c, &b) in tri.iter().zip(&bary) {
                        row[c as usize] += w * b;
                    }
                }
            }
            corner_offsets.push(corners.len());
        }
        let factor_nonzeros = solve_into_rows(
            &a,
            &terms,
            || {
                (0..nv)
                    .filter(|&v| unknown[v] != u32::MAX)
                    .map(|v| tets.positions()[v])
                    .collect()
            },
            &Interpolation {
                corners: &corners,
                offsets: &corner_offsets,
            },
            m,
            &mut dense,
        )?;
        let (offsets, columns, values) = compress(&dense, m, points.len(), drop_below)?;
        Ok(HarmonicCage {
            cage_vertices: m,
            offsets,
            columns,
            values,
            domain: Domain::Tets(HarmonicCageTets {
                tets: tets.tet_count(),
                interior_vertices: n,
                boundary_vertices: boundary.len(),
                factor_nonzeros,
                max_boundary_offset: max_offset,
                negative_weights,
            }),
        })
    }

    /// Number of points.
    pub fn point_count(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of cage vertices.
    pub fn cage_vertex_count(&self) -> usize {
        self.cage_vertices
    }

    /// The grid the coordinates were solved on; `None` for [`HarmonicCage::from_tet_mesh`].
    pub fn grid(&self) -> Option<&HarmonicCageGrid> {
        match &self.domain {
            Domain::Grid(g) => Some(g),
            Domain::Tets(_) => None,
        }
    }

    /// The tet mesh the coordinates were solved on; `None` for [`HarmonicCage::new`].
    pub fn tet_mesh(&self) -> Option<&HarmonicCageTets> {
        match &self.domain {
            Domain::Tets(t) => Some(t),
            Domain::Grid(_) => None,
        }
    }

    /// Number of stored (kept) coordinates over all points.
    pub fn stored_count(&self) -> usize {
        self.values.len()
    }

    /// The kept coordinates of point `i`: cage vertex indices and values (summing to
    /// one); `None` out of range.
    pub fn point_entries(&self, i: usize) -> Option<(&[u32], &[f64])> {
        (i < self.point_count()).then(|| {
            let range = self.offsets[i]..self.offsets[i + 1];
            (&self.columns[range.clone()], &self.values[range])
        })
    }

    /// Point `i`'s coordinates as a dense row of `cage_vertex_count()` values.
    pub fn point_weights_into(&self, i: usize, out: &mut [f64]) -> Result<()> {
        let (columns, values) = self.point_entries(i).ok_or_else(|| {
            Error::invalid_parameter(
                "point",
                format!(
                    "point {i} is out of range: there are {} points",
                    self.point_count()
                ),
            )
        })?;
        if out.len() != self.cage_vertices {
            return Err(Error::DimensionMismatch {
                what: "point weights output",
                expected: self.cage_vertices,
                got: out.len(),
            });
        }
        out.fill(0.0);
        for (&j, &w) in columns.iter().zip(values) {
            out[j as usize] = w;
        }
        Ok(())
    }

    /// `out_i = sum_j h_j(x_i) c_j` for new cage vertex positions `c`. Allocation-free;
    /// touches only the kept coordinates (rows that kept all of them are read as dense
    /// rows, without their column indices).
    pub fn deform(&self, cage_positions: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        if cage_positions.len() != self.cage_vertices {
            return Err(Error::DimensionMismatch {
                what: "cage positions",
                expected: self.cage_vertices,
                got: cage_positions.len(),
            });
        }
        if out.len() != self.point_count() {
            return Err(Error::DimensionMismatch {
                what: "deformed points output",
                expected: self.point_count(),
                got: out.len(),
            });
        }
        if let Some(index) = cage_positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "cage positions",
                index,
            });
        }
        let m = self.cage_vertices;
        out.par_iter_mut().enumerate().for_each(|(i, o)| {
            let range = self.offsets[i]..self.offsets[i + 1];
            let values = &self.values[range.clone()];
            *o = if values.len() == m {
                // A full row (columns 0..m in order): no index gather.
                values
                    .iter()
                    .zip(cage_positions)
                    .fold(DVec3::ZERO, |s, (&w, &c)| s + w * c)
            } else {
                self.columns[range]
                    .iter()
                    .zip(values)
                    .fold(DVec3::ZERO, |s, (&j, &w)| {
                        s + w * cage_positions[j as usize]
                    })
            };
        });
        Ok(())
    }
}

/// Tetrahedra bucketed by their bounding boxes on a coarse grid, for point location.
struct TetLocator {
    bounds: Aabb,
    cell: f64,
    dims: [usize; 3],
    /// CSR: the tets overlapping bucket `b` are `entries[offsets[b]..offsets[b + 1]]`.
    offsets: Vec<usize>,
    entries: Vec<u32>,
}

impl TetLocator {
    fn new(tets: &TetMesh) -> Self {
        let bounds = tets.bounds().unwrap_or(Aabb {
            min: DVec3::ZERO,
            max: DVec3::ZERO,
        });
        let extent = (bounds.max - bounds.min).max(DVec3::splat(f64::MIN_POSITIVE));
        let volume = extent.x * extent.y * extent.z;
        // About two tets per bucket, at most 64 buckets a side.
        let cell = (2.0 * volume / tets.tet_count().max(1) as f64)
            .cbrt()
            .max(extent.max_element() / 64.0);
        let dims = [0, 1, 2].map(|a| ((extent[a] / cell).ceil() as usize).clamp(1, 64));
        let bucket = |p: DVec3| -> [usize; 3] {
            std::array::from_fn(|a| {
                (((p[a] - bounds.min[a]) / cell).floor().max(0.0) as usize).min(dims[a] - 1)
            })
        };
        let ranges: Vec<([usize; 3], [usize; 3])> = (0..tets.tet_count())
            .map(|t| {
                let c = tets.corners(t);
                let lo = c.iter().fold(c[0], |a, &b| a.min(b));
                let hi = c.iter().fold(c[0], |a, &b| a.max(b));
                (bucket(lo), bucket(hi))
            })
            .collect();
        let index = |b: [usize; 3]| b[0] + dims[0] * (b[1] + dims[1] * b[2]);
        let mut counts = vec![0usize; dims[0] * dims[1] * dims[2] + 1];
        let each = |lo: [usize; 3], hi: [usize; 3], f: &mut dyn FnMut(usize)| {
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        f(index([x, y, z]));
                    }
                }
            }
        };
        for &(lo, hi) in &ranges {
            each(lo, hi, &mut |b| counts[b + 1] += 1);
        }
        for b in 1..counts.len() {
            counts[b] += counts[b - 1];
        }
        let mut fill = counts.clone();
        let mut entries = vec![0u32; counts[counts.len() - 1]];
        for (t, &(lo, hi)) in ranges.iter().enumerate() {
            each(lo, hi, &mut |b| {
                entries[fill[b]] = t as u32;
                fill[b] += 1;
            });
        }
        TetLocator {
            bounds,
            cell,
            dims,
            offsets: counts,
            entries,
        }
    }

    /// The tetrahedron holding `x` (the one with the largest least barycentric
    /// coordinate, accepted down to `-1e-9`) and its barycentric coordinates.
    fn locate(&self, tets: &TetMesh, x: DVec3) -> Option<(usize, [f64; 4])> {
        let inside = |a: usize| {
            x[a] >= self.bounds.min[a] - 1e-9 * self.cell
                && x[a] <= self.bounds.max[a] + 1e-9 * self.cell
        };
        if !(inside(0) && inside(1) && inside(2)) {
            return None;
        }
        let b: [usize; 3] = std::array::from_fn(|a| {
            (((x[a] - self.bounds.min[a]) / self.cell).floor().max(0.0) as usize)
                .min(self.dims[a] - 1)
        });
        let bucket = b[0] + self.dims[0] * (b[1] + self.dims[1] * b[2]);
        let mut best: Option<(usize, [f64; 4], f64)> = None;
        for &t in &self.entries[self.offsets[bucket]..self.offsets[bucket + 1]] {
            let [p0, p1, p2, p3] = tets.corners(t as usize);
            let matrix = glam::DMat3::from_cols(p1 - p0, p2 - p0, p3 - p0);
            let det = matrix.determinant();
            if det == 0.0 || !det.is_finite() {
                continue;
            }
            let l = matrix.inverse() * (x - p0);
            let lambda = [1.0 - l.x - l.y - l.z, l.x, l.y, l.z];
            let least = lambda.iter().copied().fold(f64::INFINITY, f64::min);
            if least >= -1e-9 && best.is_none_or(|(_, _, b)| least > b) {
                best = Some((t as usize, lambda, least));
            }
        }
        best.map(|(t, lambda, _)| (t, lambda))
    }
}

/// The interior part of each point's interpolation: `(unknown, weight)` pairs, point
/// `i`'s at `offsets[i]..offsets[i + 1]`.
struct Interpolation<'a> {
    corners: &'a [(u32, f64)],
    offsets: &'a [usize],
}

/// Unknowns from which the fill-reducing ordering is geometric (nested dissection on
/// their positions) rather than AMD.
const GEOMETRIC_ORDERING_FROM: usize = 1000;

/// Factorizes `a` once and solves `a u_j = b_j` for every cage vertex `j` (the
/// right-hand sides from `terms`, `(unknown, cage vertex, value)` sorted by cage vertex),
/// a block of columns at a time, adding each point's interpolation of `u_j` to column
/// `j` of its row of `dense` (`m` columns). The ordering is geometric, from
/// `unknown_positions()`, from [`GEOMETRIC_ORDERING_FROM`] unknowns on, else AMD. Returns
/// the factor's nonzeros (0 when there is nothing to solve).
fn solve_into_rows(
    a: &CsrMatrix<f64>,
    terms: &[(u32, u32, f64)],
    unknown_positions: impl FnOnce() -> Vec<DVec3>,
    interpolation: &Interpolation,
    m: usize,
    dense: &mut [f64],
) -> Result<usize> {
    let n = a.nrows();
    if n == 0 || interpolation.corners.is_empty() || m == 0 {
        return Ok(0);
    }
    let ordering = if n >= GEOMETRIC_ORDERING_FROM {
        Ordering::Geometric(unknown_positions())
    } else {
        Ordering::Amd
    };
    let mut cholesky = SparseCholesky::with_options(
        a,
        &CholeskyOptions {
            ordering,
            ..CholeskyOptions::default()
        },
    )?;
    let block = block_columns(n, m);
    let mut rhs = vec![0.0; n * block];
    let mut rows = vec![0.0; n * block];
    for first in (0..m).step_by(block) {
        let cols = block.min(m - first);
        let rhs = &mut rhs[..n * cols];
        rhs.fill(0.0);
        let start = terms.partition_point(|&(_, v, _)| (v as usize) < first);
        let end = terms.partition_point(|&(_, v, _)| (v as usize) < first + cols);
        for &(k, v, b) in &terms[start..end] {
            rhs[k as usize + (v as usize - first) * n] += b;
        }
        cholesky.solve_in_place(rhs, cols)?;
        // Row-major copy, so each interior corner reads one contiguous run.
        let rows = &mut rows[..n * cols];
        for c in 0..cols {
            for k in 0..n {
                rows[k * cols + c] = rhs[k + c * n];
            }
        }
        let rows = &*rows;
        let (corners, offsets) = (interpolation.corners, interpolation.offsets);
        dense.par_chunks_mut(m).enumerate().for_each(|(i, row)| {
            let out = &mut row[first..first + cols];
            for &(k, w) in &corners[offsets[i]..offsets[i + 1]] {
                let values = &rows[k as usize * cols..(k as usize + 1) * cols];
                for (o, &v) in out.iter_mut().zip(values) {
                    *o += w * v;
                }
            }
        });
    }
    Ok(cholesky.factor_nnz())
}

/// Compressed rows of `dense` (`points x m`): entries of magnitude at most `drop_below`
/// dropped, each row rescaled to sum to one.
fn compress(
    dense: &[f64],
    m: usize,
    points: usize,
    drop_below: f64,
) -> Result<(Vec<usize>, Vec<u32>, Vec<f64>)> {
    let mut offsets = Vec::with_capacity(points + 1);
    let mut columns = Vec::new();
    let mut values = Vec::new();
    offsets.push(0);
    for (i, row) in dense.chunks(m.max(1)).enumerate().take(points) {
        let start = columns.len();
        for (j, &w) in row.iter().enumerate() {
            if w.abs() > drop_below && w != 0.0 {
                columns.push(j as u32);
                values.push(w);
            }
        }
        let total: f64 = values[start..].iter().sum();
        if !(total.is_finite() && total > 0.0) {
            return Err(Error::invalid_parameter(
                "points",
                format!("the harmonic coordinates of point {i} sum to {total}"),
            ));
        }
        values[start..].iter_mut().for_each(|w| *w /= total);
        offsets.push(columns.len());
    }
    Ok((offsets, columns, values))
}

fn outside(i: usize, x: DVec3) -> Error {
    Error::invalid_parameter(
        "points",
        format!(
            "point {i} at ({}, {}, {}) lies outside the cage: harmonic coordinates are defined inside it (and within about one grid cell of it)",
            x.x, x.y, x.z
        ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solid_angles_of_a_closed_surface_sum_to_4pi_inside_and_0_outside() {
        let cube = sinew_geometry::generate::icosphere(1.0, 1).expect("sphere");
        assert!((winding_number(&cube, DVec3::new(0.1, 0.2, -0.3)) - 1.0).abs() < 1e-12);
        assert!(winding_number(&cube, DVec3::new(1.5, 0.2, -0.3)).abs() < 1e-12);
    }
}
