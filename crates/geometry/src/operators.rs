//! Discrete differential operators on triangle and tetrahedral meshes.
//!
//! Conventions follow libigl so that results can be compared entry by entry: Laplacians
//! are **negative semi-definite** (`L_ii = -sum_{j != i} L_ij`, so `L 1 = 0`), returned as
//! `nalgebra_sparse::CsrMatrix<f64>` with sorted column indices and an explicit diagonal.
//! Mass matrices are lumped (diagonal).
//!
//! - Uniform (graph) Laplacian: `L_ij = 1` for every edge `ij`, `L_ii = -deg(i)`.
//! - Cotangent Laplacian of a triangle mesh (Pinkall and Polthier 1993; Meyer et al. 2003):
//!   `L_ij = (cot a_ij + cot b_ij) / 2`, where `a_ij`, `b_ij` are the angles opposite the
//!   edge in its two triangles (one on a boundary edge). It is the linear-FEM stiffness
//!   matrix `-int grad phi_i . grad phi_j`, and so is exactly invariant under uniform
//!   scaling.
//! - Cotangent Laplacian of a tet mesh: `L_ij = (1/6) sum_t l_kl cot theta_kl`, with `l_kl`
//!   the length of the edge opposite `ij` in tet `t` and `theta_kl` the dihedral angle at
//!   it; computed in its FEM form `L_ij = -sum_t V_t grad phi_i . grad phi_j`, which is the
//!   same number (Crane et al., "Digital geometry processing with discrete exterior
//!   calculus", 2013) and linearly precise: `(L f)_i = 0` at interior vertices for linear f.
//! - Barycentric mass: each element gives a third (triangles) or a quarter (tets) of its
//!   area or volume to each of its vertices.
//! - Mixed-Voronoi mass (Meyer et al. 2003): a non-obtuse triangle gives each corner its
//!   Voronoi area `(|e_ij|^2 cot k + |e_ik|^2 cot j) / 8`; an obtuse triangle gives half its
//!   area to the obtuse corner and a quarter to the others. For tets, the Voronoi volume
//!   of vertex i inside tet t is the sum over its three edges of the pyramids
//!   `(1/3) (|e_ij| / 2) area(D_ij)` over the dual faces `D_ij` (edge midpoint, the two face
//!   circumcentres and the tet circumcentre); a tet whose circumcentre lies outside it, or
//!   outside one of its faces, falls back to barycentric quarters (the 3D analogue of
//!   Meyer's rule). Both mass matrices sum to the total area or volume.
//! - Per-face gradient `G` (3F x n, libigl's row layout) and integrated divergence
//!   `Div = -G^T diag(A)`, with `Div G = L` (see [`gradient`], [`divergence`]).
//!
//! Degenerate elements (area below `1e-14 l_max^2`, volume below `1e-14 l_max^3`)
//! contribute nothing, so a zero-area triangle never produces an infinite or NaN weight;
//! near-degenerate elements give their exact, finite cotangents.
//!
//! # Meshes as scanned
//!
//! Every operator here gives a defined, finite result on the defects that
//! [`crate::defects::defects`] reports; none of them is an error:
//!
//! - **unreferenced vertices** keep their rows and columns, which are empty (the
//!   Laplacians' diagonal entry is an explicit zero), and get zero mass and no gradient
//!   column entries: restricted to the referenced vertices, each operator is exactly the
//!   operator of the compacted mesh;
//! - **zero-area (degenerate) triangles** give no cotangent weight, no mass and an empty
//!   gradient row (no 0/0 cotangent): the cotangent Laplacian, the Voronoi mass, the
//!   gradient's other rows and the divergence are those of the mesh without them. The
//!   uniform Laplacian is the graph Laplacian of every edge, so a zero-area triangle's
//!   edges count there like any other; the barycentric mass adds a third of its (zero or
//!   round-off) area;
//! - **holes** (boundary loops) are boundary edges with one triangle's cotangent;
//! - **non-manifold edges** sum the weights of all their triangles (the uniform
//!   Laplacian counts the edge once);
//! - **duplicate (coincident) vertices** are separate vertices: merged back, their rows
//!   sum to the row of the merged vertex;
//! - **several components** give block-diagonal Laplacians and mass matrices.

use glam::DVec3;
use nalgebra_sparse::CsrMatrix;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::mesh::{TetMesh, TriMesh};

/// Which lumped mass matrix to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MassKind {
    /// A third of each triangle's area (a quarter of each tet's volume) per vertex.
    Barycentric,
    /// Mixed Voronoi areas (Meyer et al. 2003), see the module documentation.
    Voronoi,
}

/// Rows per parallel task when sorting and merging assembled rows.
const ROWS_PER_TASK: usize = 8192;

/// Relative threshold under which an element counts as degenerate.
const DEGENERATE: f64 = 1e-14;

/// The cotangent of the angle at each corner of each triangle: `cot[t][k]` is the
/// cotangent at corner `k`, which weighs the opposite edge `(tri[k+1], tri[k+2])`.
/// Degenerate triangles get `[0, 0, 0]`.
pub fn corner_cotangents(mesh: &TriMesh) -> Result<Vec<[f64; 3]>> {
    mesh.check_finite()?;
    Ok((0..mesh.triangle_count())
        .into_par_iter()
        .map(|t| triangle_cotangents(mesh.corners(t)))
        .collect())
}

fn triangle_cotangents(p: [DVec3; 3]) -> [f64; 3] {
    let e = [p[2] - p[1], p[0] - p[2], p[1] - p[0]]; // e[k] is opposite corner k
    let double_area = e[1].cross(e[2]).length();
    let longest = e.iter().map(|v| v.length_squared()).fold(0.0, f64::max);
    // `partial_cmp` so that a NaN area also counts as degenerate.
    if double_area.partial_cmp(&(DEGENERATE * longest)) != Some(std::cmp::Ordering::Greater) {
        return [0.0; 3];
    }
    // cot at corner k = (u . v) / |u x v|, with u, v the edges leaving corner k.
    std::array::from_fn(|k| {
        let u = -e[(k + 2) % 3];
        let v = e[(k + 1) % 3];
        u.dot(v) / double_area
    })
}

/// Assembles the `n x n` symmetric Laplacian-like matrix
/// `L_ij = sum_{elements e containing i, j} w_e(i, j)` for `i != j`, `L_ii = -sum_j L_ij`,
/// from elements of `N` vertices and a weight per element edge: `weights[e][k]` is the
/// weight of the `k`-th pair `(a, b)`, `a < b`, of local corners in [`local_pairs`] order.
///
/// Each row is gathered independently from the elements around its vertex (a
/// counting-sort incidence list), merged after a sort of its few columns, in parallel
/// over blocks of rows: linear in the mesh size, no hashing and no large scatter.
/// With `unit_weights` every off-diagonal entry is 1 (the graph Laplacian).
fn assemble_laplacian<const N: usize, const P: usize>(
    n: usize,
    elements: &[[u32; N]],
    weights: &[[f64; P]],
    unit_weights: bool,
) -> CsrMatrix<f64> {
    let pairs = local_pairs::<N, P>();
    // Incidence: for every vertex, the (element, local corner) slots touching it.
    let mut start = vec![0u32; n + 1];
    for e in elements {
        for &v in e {
            start[v as usize + 1] += 1;
        }
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    let mut fill = start.clone();
    let mut slots = vec![0u32; elements.len() * N];
    for (e, element) in elements.iter().enumerate() {
        for (k, &v) in element.iter().enumerate() {
            slots[fill[v as usize] as usize] = (e * N + k) as u32;
            fill[v as usize] += 1;
        }
    }
    drop(fill);
    let rows: Vec<(Vec<usize>, Vec<f64>, Vec<usize>)> = (0..n.div_ceil(ROWS_PER_TASK))
        .into_par_iter()
        .map(|block| {
            let rows = block * ROWS_PER_TASK..((block + 1) * ROWS_PER_TASK).min(n);
            let mut columns = Vec::with_capacity(rows.len() * 8);
            let mut values = Vec::with_capacity(rows.len() * 8);
            let mut lengths = Vec::with_capacity(rows.len());
            let mut row: Vec<(u32, f64)> = Vec::with_capacity(64);
            for i in rows {
                row.clear();
                row.push((i as u32, 0.0));
                for &slot in &slots[start[i] as usize..start[i + 1] as usize] {
                    let (e, k) = (slot as usize / N, slot as usize % N);
                    for (p, &(a, b)) in pairs.iter().enumerate() {
                        if a == k {
                            row.push((elements[e][b], weights[e][p]));
                        } else if b == k {
                            row.push((elements[e][a], weights[e][p]));
                        }
                    }
                }
                row.sort_unstable_by_key(|&(c, _)| c);
                let first = columns.len();
                let (mut diagonal_at, mut off_sum) = (first, 0.0);
                let mut k = 0;
                while k < row.len() {
                    let c = row[k].0;
                    let mut w = 0.0;
                    while k < row.len() && row[k].0 == c {
                        w += row[k].1;
                        k += 1;
                    }
                    if c as usize == i {
                        diagonal_at = columns.len();
                    } else {
                        if unit_weights {
                            w = 1.0;
                        }
                        off_sum += w;
                    }
                    columns.push(c as usize);
                    values.push(w);
                }
                values[diagonal_at] = -off_sum;
                lengths.push(columns.len() - first);
            }
            (columns, values, lengths)
        })
        .collect();
    let nnz = rows.iter().map(|(c, _, _)| c.len()).sum();
    let mut offsets = Vec::with_capacity(n + 1);
    let mut columns = Vec::with_capacity(nnz);
    let mut values = Vec::with_capacity(nnz);
    offsets.push(0);
    for (c, v, lengths) in rows {
        columns.extend_from_slice(&c);
        values.extend_from_slice(&v);
        for len in lengths {
            offsets.push(offsets[offsets.len() - 1] + len);
        }
    }
    CsrMatrix::try_from_csr_data(n, n, offsets, columns, values)
        .expect("internal invariant: assembled CSR data is consistent")
}

/// The `P = N (N - 1) / 2` pairs `(a, b)`, `a < b`, of an element's local corners, in
/// lexicographic order: for a triangle `(0,1), (0,2), (1,2)`; for a tet six pairs.
const fn local_pairs<const N: usize, const P: usize>() -> [(usize, usize); P] {
    assert!(P == N * (N - 1) / 2, "P must be N (N - 1) / 2");
    let mut out = [(0, 0); P];
    let (mut a, mut p) = (0, 0);
    while a < N {
        let mut b = a + 1;
        while b < N {
            out[p] = (a, b);
            p += 1;
            b += 1;
        }
        a += 1;
    }
    out
}

/// The uniform (graph) Laplacian of a triangle mesh: `L_ij = 1` per edge, `L_ii = -deg(i)`.
pub fn uniform_laplacian(mesh: &TriMesh) -> CsrMatrix<f64> {
    let weights = vec![[1.0; 3]; mesh.triangle_count()];
    assemble_laplacian(mesh.vertex_count(), mesh.triangles(), &weights, true)
}

/// The uniform (graph) Laplacian of a tet mesh's edge graph.
pub fn tet_uniform_laplacian(mesh: &TetMesh) -> CsrMatrix<f64> {
    let weights = vec![[1.0; 6]; mesh.tet_count()];
    assemble_laplacian(mesh.vertex_count(), mesh.tets(), &weights, true)
}

/// The cotangent Laplacian of a triangle mesh, `L_ij = (cot a_ij + cot b_ij) / 2`.
pub fn cotangent_laplacian(mesh: &TriMesh) -> Result<CsrMatrix<f64>> {
    // Local pairs (0,1), (0,2), (1,2) are opposite corners 2, 1, 0.
    let weights: Vec<[f64; 3]> = corner_cotangents(mesh)?
        .iter()
        .map(|c| [0.5 * c[2], 0.5 * c[1], 0.5 * c[0]])
        .collect();
    Ok(assemble_laplacian(
        mesh.vertex_count(),
        mesh.triangles(),
        &weights,
        false,
    ))
}

/// Gradients of the four linear shape functions of a tet and its (unsigned) volume;
/// `None` for a degenerate tet.
fn tet_gradients(p: [DVec3; 4]) -> Option<([DVec3; 4], f64)> {
    let (e1, e2, e3) = (p[1] - p[0], p[2] - p[0], p[3] - p[0]);
    let det = e1.dot(e2.cross(e3));
    let longest = [e1, e2, e3, p[2] - p[1], p[3] - p[1], p[3] - p[2]]
        .iter()
        .map(|v| v.length())
        .fold(0.0, f64::max);
    if det.abs().partial_cmp(&(DEGENERATE * longest.powi(3))) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    // Rows of the inverse of [e1 e2 e3] are the gradients of phi_1..phi_3.
    let g1 = e2.cross(e3) / det;
    let g2 = e3.cross(e1) / det;
    let g3 = e1.cross(e2) / det;
    Some(([-(g1 + g2 + g3), g1, g2, g3], det.abs() / 6.0))
}

/// The cotangent Laplacian of a tet mesh, `L_ij = -sum_t V_t grad phi_i . grad phi_j`.
pub fn tet_cotangent_laplacian(mesh: &TetMesh) -> Result<CsrMatrix<f64>> {
    mesh.check_finite()?;
    let pairs = local_pairs::<4, 6>();
    let weights: Vec<[f64; 6]> = (0..mesh.tet_count())
        .into_par_iter()
        .map(|t| match tet_gradients(mesh.corners(t)) {
            Some((g, volume)) => pairs.map(|(a, b)| -volume * g[a].dot(g[b])),
            None => [0.0; 6],
        })
        .collect();
    Ok(assemble_laplacian(
        mesh.vertex_count(),
        mesh.tets(),
        &weights,
        false,
    ))
}

/// Per-corner Voronoi areas of one triangle with Meyer's obtuse-triangle rule.
fn triangle_voronoi_areas(p: [DVec3; 3]) -> [f64; 3] {
    let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
    let cot = triangle_cotangents(p);
    if cot == [0.0; 3] {
        return [0.0; 3];
    }
    // cos < 0 exactly when cot < 0.
    if let Some(obtuse) = (0..3).find(|&k| cot[k] < 0.0) {
        return std::array::from_fn(|k| if k == obtuse { area / 2.0 } else { area / 4.0 });
    }
    std::array::from_fn(|k| {
        let (j, l) = ((k + 1) % 3, (k + 2) % 3);
        // Edge k-j is opposite corner l, edge k-l is opposite corner j.
        ((p[j] - p[k]).length_squared() * cot[l] + (p[l] - p[k]).length_squared() * cot[j]) / 8.0
    })
}

/// Diagonal of the lumped mass matrix of a triangle mesh.
pub fn mass_diagonal(mesh: &TriMesh, kind: MassKind) -> Result<Vec<f64>> {
    mesh.check_finite()?;
    let mut mass = vec![0.0; mesh.vertex_count()];
    for (t, tri) in mesh.triangles().iter().enumerate() {
        let p = mesh.corners(t);
        let share = match kind {
            MassKind::Barycentric => {
                let a = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
                [a / 3.0; 3]
            }
            MassKind::Voronoi => triangle_voronoi_areas(p),
        };
        for k in 0..3 {
            mass[tri[k] as usize] += share[k];
        }
    }
    Ok(mass)
}

/// Circumcentre of a triangle.
fn circumcenter3(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (u, v) = (b - a, c - a);
    let n = u.cross(v);
    a + (u.length_squared() * v.cross(n) + v.length_squared() * n.cross(u))
        / (2.0 * n.length_squared())
}

/// Barycentric coordinates of `x` in triangle `abc` (projected onto its plane).
fn triangle_barycentric(x: DVec3, a: DVec3, b: DVec3, c: DVec3) -> [f64; 3] {
    let n = (b - a).cross(c - a);
    let nn = n.length_squared();
    let la = (c - b).cross(x - b).dot(n) / nn;
    let lb = (a - c).cross(x - c).dot(n) / nn;
    [la, lb, 1.0 - la - lb]
}

/// Per-vertex Voronoi volumes of one tet, or `None` when the barycentric fallback applies.
fn tet_voronoi_volumes(p: [DVec3; 4], gradients: &[DVec3; 4]) -> Option<[f64; 4]> {
    // Tet circumcentre: solves 2 (p_i - p_0) . c = |p_i|^2 - |p_0|^2; via the gradients,
    // c = p0 + sum_i (|p_i - p0|^2 / 2) grad phi_i  (grad phi_i . (p_j - p0) = delta_ij).
    let c = p[0]
        + (1..4)
            .map(|i| 0.5 * (p[i] - p[0]).length_squared() * gradients[i])
            .sum::<DVec3>();
    // Inside the tet: every barycentric coordinate phi_i(c) >= 0.
    for i in 0..4 {
        let phi = if i == 0 {
            1.0 - (1..4).map(|j| gradients[j].dot(c - p[0])).sum::<f64>()
        } else {
            gradients[i].dot(c - p[0])
        };
        if phi < 0.0 {
            return None;
        }
    }
    // Face circumcentres, faces named by the vertex they omit.
    let mut face_center = [DVec3::ZERO; 4];
    for (omit, center) in face_center.iter_mut().enumerate() {
        let f: Vec<usize> = (0..4).filter(|&k| k != omit).collect();
        let cc = circumcenter3(p[f[0]], p[f[1]], p[f[2]]);
        if triangle_barycentric(cc, p[f[0]], p[f[1]], p[f[2]])
            .iter()
            .any(|&l| l < 0.0)
        {
            return None;
        }
        *center = cc;
    }
    let mut volume = [0.0; 4];
    for i in 0..4 {
        for j in i + 1..4 {
            // The two faces holding edge ij omit the other two vertices k and l.
            let others: Vec<usize> = (0..4).filter(|&k| k != i && k != j).collect();
            let m = 0.5 * (p[i] + p[j]);
            let (f1, f2) = (face_center[others[0]], face_center[others[1]]);
            let quad_area = 0.5 * (c - m).cross(f2 - f1).length();
            let pyramid = quad_area * (p[j] - p[i]).length() / 6.0;
            volume[i] += pyramid;
            volume[j] += pyramid;
        }
    }
    Some(volume)
}

/// Diagonal of the lumped mass matrix of a tet mesh.
pub fn tet_mass_diagonal(mesh: &TetMesh, kind: MassKind) -> Result<Vec<f64>> {
    mesh.check_finite()?;
    let mut mass = vec![0.0; mesh.vertex_count()];
    for (t, tet) in mesh.tets().iter().enumerate() {
        let p = mesh.corners(t);
        let Some((g, volume)) = tet_gradients(p) else {
            continue;
        };
        let share = match kind {
            MassKind::Barycentric => None,
            MassKind::Voronoi => tet_voronoi_volumes(p, &g),
        }
        .unwrap_or([volume / 4.0; 4]);
        for k in 0..4 {
            mass[tet[k] as usize] += share[k];
        }
    }
    Ok(mass)
}

/// A diagonal matrix as CSR.
pub fn diagonal_matrix(diagonal: &[f64]) -> CsrMatrix<f64> {
    let n = diagonal.len();
    CsrMatrix::try_from_csr_data(n, n, (0..=n).collect(), (0..n).collect(), diagonal.to_vec())
        .expect("internal invariant: a diagonal is valid CSR")
}

/// The lumped mass matrix of a triangle mesh as a diagonal CSR matrix.
pub fn mass_matrix(mesh: &TriMesh, kind: MassKind) -> Result<CsrMatrix<f64>> {
    Ok(diagonal_matrix(&mass_diagonal(mesh, kind)?))
}

/// The lumped mass matrix of a tet mesh as a diagonal CSR matrix.
pub fn tet_mass_matrix(mesh: &TetMesh, kind: MassKind) -> Result<CsrMatrix<f64>> {
    Ok(diagonal_matrix(&tet_mass_diagonal(mesh, kind)?))
}

/// `y = A x` for a CSR matrix and a dense vector.
pub fn multiply(a: &CsrMatrix<f64>, x: &[f64]) -> Result<Vec<f64>> {
    if x.len() != a.ncols() {
        return Err(Error::invalid_parameter(
            "x",
            format!("length {} does not match {} columns", x.len(), a.ncols()),
        ));
    }
    Ok(a.row_iter()
        .map(|row| {
            row.col_indices()
                .iter()
                .zip(row.values())
                .map(|(&j, &v)| v * x[j])
                .sum()
        })
        .collect())
}

/// True when a triangle counts as degenerate for the operators of this module: twice its
/// area is at most `1e-14` times its longest squared edge (a NaN area counts too). This is
/// the test under which the cotangent Laplacian and the mass matrices give a triangle no
/// weight.
fn triangle_is_degenerate(p: [DVec3; 3]) -> bool {
    let e = [p[2] - p[1], p[0] - p[2], p[1] - p[0]];
    let double_area = e[1].cross(e[2]).length();
    let longest = e.iter().map(|v| v.length_squared()).fold(0.0, f64::max);
    double_area.partial_cmp(&(DEGENERATE * longest)) != Some(std::cmp::Ordering::Greater)
}

/// For every triangle, whether it is degenerate in the sense the Laplacian, the mass
/// matrices and [`gradient`] use (twice its area at most `1e-14` times its longest squared
/// edge). Degenerate triangles contribute nothing to any of these operators.
pub fn degenerate_triangles(mesh: &TriMesh) -> Result<Vec<bool>> {
    mesh.check_finite()?;
    Ok((0..mesh.triangle_count())
        .into_par_iter()
        .map(|t| triangle_is_degenerate(mesh.corners(t)))
        .collect())
}

/// Gradients of the three hat functions of a triangle: `grad phi_k = N x e_k / |N|^2`,
/// with `N = (x_1 - x_0) x (x_2 - x_0)` (`|N|` is twice the area) and `e_k` the edge
/// opposite corner `k`, oriented `x_{k+1} -> x_{k+2}`. `None` for a degenerate triangle.
fn hat_gradients(p: [DVec3; 3]) -> Option<[DVec3; 3]> {
    if triangle_is_degenerate(p) {
        return None;
    }
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    let nn = n.length_squared();
    Some(std::array::from_fn(|k| {
        n.cross(p[(k + 2) % 3] - p[(k + 1) % 3]) / nn
    }))
}

/// The per-face gradient of piecewise-linear functions on a triangle mesh: a
/// `3F x n` matrix `G` with `(G f)` the constant gradient of `f` on each face.
///
/// **Layout** (libigl's `grad`): row `d * F + t` holds component `d` (0 = x, 1 = y,
/// 2 = z) of the gradient on triangle `t`, so the x components of all faces come first,
/// then the y, then the z components. On triangle `t = (i, j, k)`,
/// `grad phi_i = N x (x_k - x_j) / |N|^2` (cyclically), `N = (x_j - x_i) x (x_k - x_i)`:
/// the in-plane perpendicular of the opposite edge, of length `1 / height`. Each row has
/// the three vertex columns of its face, sorted, and sums to zero (`G 1 = 0`).
/// Degenerate triangles (see [`degenerate_triangles`]) get empty rows: a zero gradient,
/// never an infinite or NaN one.
///
/// With `A` the face areas, `-G^T diag(A, A, A) G` is the cotangent Laplacian (the
/// linear-FEM stiffness matrix); see [`divergence`].
pub fn gradient(mesh: &TriMesh) -> Result<CsrMatrix<f64>> {
    mesh.check_finite()?;
    let f = mesh.triangle_count();
    let per_face: Vec<Option<[DVec3; 3]>> = (0..f)
        .into_par_iter()
        .map(|t| hat_gradients(mesh.corners(t)))
        .collect();
    let mut offsets = Vec::with_capacity(3 * f + 1);
    let mut columns = Vec::with_capacity(9 * f);
    let mut values = Vec::with_capacity(9 * f);
    offsets.push(0);
    for d in 0..3 {
        for (t, g) in per_face.iter().enumerate() {
            if let Some(g) = g {
                let tri = mesh.triangles()[t];
                let mut entries: [(u32, f64); 3] = std::array::from_fn(|k| (tri[k], g[k][d]));
                entries.sort_unstable_by_key(|e| e.0);
                for (c, v) in entries {
                    columns.push(c as usize);
                    values.push(v);
                }
            }
            offsets.push(columns.len());
        }
    }
    Ok(
        CsrMatrix::try_from_csr_data(3 * f, mesh.vertex_count(), offsets, columns, values)
            .expect("internal invariant: gradient CSR data is consistent"),
    )
}

/// The integrated divergence of per-face vector fields: the `n x 3F` matrix
/// `Div = -G^T diag(A, A, A)`, with `G` the [`gradient`] (same row layout for the field)
/// and `A` the face areas, i.e. `(Div X)_i = -sum_t A_t grad phi_i|_t . X_t`.
///
/// This is the divergence of Crane, Weischedel and Wardetzky 2013 (eq. 7,
/// `(1/2) sum_j cot th_1 (e_1 . X_j) + cot th_2 (e_2 . X_j)`), the adjoint of the gradient
/// under the L2 inner products, and it makes `Div G` exactly the cotangent Laplacian of
/// [`cotangent_laplacian`] (negative semi-definite). libigl's `heat_geodesics` stores
/// half of this matrix as its `Div` (and halves `L` to match).
pub fn divergence(mesh: &TriMesh) -> Result<CsrMatrix<f64>> {
    let g = gradient(mesh)?;
    let f = mesh.triangle_count();
    let areas = mesh.triangle_areas();
    let mut div = g.transpose();
    let (_, columns, values) = div.csr_data_mut();
    for (c, v) in columns.iter().zip(values.iter_mut()) {
        *v *= -areas[c % f];
    }
    Ok(div)
}

/// The mean length of the mesh's unique (undirected) edges. On a closed mesh every edge
/// is shared by two triangles, so this equals the mean over triangle sides that libigl's
/// `avg_edge_length` takes; with a boundary, libigl counts interior edges twice.
pub fn mean_edge_length(mesh: &TriMesh) -> Result<f64> {
    mesh.check_finite()?;
    let edges = crate::topology::EdgeMap::new(mesh);
    let edges = edges.edges();
    if edges.is_empty() {
        return Err(Error::Empty(
            "the mean edge length needs at least one triangle",
        ));
    }
    let p = mesh.positions();
    let total: f64 = edges
        .iter()
        .map(|&[a, b]| (p[a as usize] - p[b as usize]).length())
        .sum();
    Ok(total / edges.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate;

    fn max_abs(v: &[f64]) -> f64 {
        v.iter().fold(0.0, |m, x| m.max(x.abs()))
    }

    fn is_symmetric(a: &CsrMatrix<f64>, tol: f64) -> bool {
        let t = a.transpose();
        a.triplet_iter()
            .zip(t.triplet_iter())
            .all(|((i, j, v), (ti, tj, tv))| i == ti && j == tj && (v - tv).abs() <= tol)
            && a.nnz() == t.nnz()
    }

    #[test]
    fn single_right_triangle_by_hand() {
        // Right angle at vertex 0, 45 degrees at 1 and 2: cot = 0, 1, 1.
        let m = TriMesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]).unwrap();
        let l = cotangent_laplacian(&m).unwrap();
        let dense = |i: usize, j: usize| l.get_entry(i, j).map_or(0.0, |e| e.into_value());
        assert!((dense(1, 2) - 0.0).abs() < 1e-15); // opposite the right angle
        assert!((dense(0, 1) - 0.5).abs() < 1e-15);
        assert!((dense(0, 2) - 0.5).abs() < 1e-15);
        assert!((dense(0, 0) + 1.0).abs() < 1e-15);
        let voronoi = mass_diagonal(&m, MassKind::Voronoi).unwrap();
        // Right triangle: circumcentre at the hypotenuse midpoint. Vertex 0 gets 1/4,
        // vertices 1 and 2 get 1/8 each.
        assert!((voronoi[0] - 0.25).abs() < 1e-15);
        assert!((voronoi[1] - 0.125).abs() < 1e-15);
        let bary = mass_diagonal(&m, MassKind::Barycentric).unwrap();
        assert!((bary[2] - 1.0 / 6.0).abs() < 1e-15);
    }

    #[test]
    fn laplacian_properties_on_generated_meshes() {
        for mesh in [
            generate::icosphere(1.0, 3).unwrap(),
            generate::grid(9, 7, 2.0, 1.0).unwrap(),
            generate::capsule_arm(2.0, 0.3, 2, 4, 12).unwrap().mesh,
        ] {
            let ones = vec![1.0; mesh.vertex_count()];
            for l in [
                cotangent_laplacian(&mesh).unwrap(),
                uniform_laplacian(&mesh),
            ] {
                let scale = max_abs(l.values());
                assert!(max_abs(&multiply(&l, &ones).unwrap()) <= 1e-13 * scale);
                assert!(is_symmetric(&l, 1e-14 * scale));
                // Negative semi-definite: x^T L x <= 0 for a few vectors.
                for f in [|p: DVec3| p.x * p.y, |p: DVec3| (3.0 * p.z).sin() + p.x] {
                    let x: Vec<f64> = mesh.positions().iter().map(|&p| f(p)).collect();
                    let lx = multiply(&l, &x).unwrap();
                    let q: f64 = x.iter().zip(&lx).map(|(a, b)| a * b).sum();
                    assert!(q <= 1e-12 * scale);
                }
            }
            for kind in [MassKind::Barycentric, MassKind::Voronoi] {
                let total: f64 = mass_diagonal(&mesh, kind).unwrap().iter().sum();
                assert!((total - mesh.area()).abs() < 1e-12 * mesh.area());
            }
        }
    }

    #[test]
    fn cotangent_laplacian_is_scale_invariant() {
        let mesh = generate::icosphere(1.0, 2).unwrap();
        let reference = cotangent_laplacian(&mesh).unwrap();
        let scale = max_abs(reference.values());
        for s in [1e8, 1e-8] {
            let mut scaled = mesh.clone();
            scaled.map_positions(|p| s * p).unwrap();
            let l = cotangent_laplacian(&scaled).unwrap();
            assert_eq!(l.col_indices(), reference.col_indices());
            let diff = l
                .values()
                .iter()
                .zip(reference.values())
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(diff <= 1e-12 * scale, "scale {s}: {diff}");
            let mass: f64 = mass_diagonal(&scaled, MassKind::Voronoi)
                .unwrap()
                .iter()
                .sum();
            assert!((mass / (s * s) - mesh.area()).abs() < 1e-10 * mesh.area());
        }
    }

    #[test]
    fn degenerate_and_obtuse_triangles_stay_finite() {
        let p = vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.5, 1e-9, 0.0), // extremely obtuse sliver
            DVec3::new(2.0, 0.0, 0.0),  // collinear with 0 and 1: zero area
            DVec3::new(0.5, 2.0, 0.0),
        ];
        let m = TriMesh::new(p, vec![[0, 1, 2], [0, 3, 1], [0, 1, 4]]).unwrap();
        let l = cotangent_laplacian(&m).unwrap();
        assert!(l.values().iter().all(|v| v.is_finite()));
        for kind in [MassKind::Barycentric, MassKind::Voronoi] {
            assert!(
                mass_diagonal(&m, kind)
                    .unwrap()
                    .iter()
                    .all(|v| v.is_finite())
            );
        }
    }

    #[test]
    fn tet_laplacian_properties_and_linear_precision() {
        let mesh = generate::tet_box(DVec3::new(1.0, 2.0, 1.5), [3, 4, 3]).unwrap();
        let mut jittered = mesh.clone();
        for (i, p) in jittered.positions_mut().iter_mut().enumerate() {
            let h = (i as f64 * 12.9898).sin() * 43758.5453;
            *p += 0.05 * DVec3::new(h.fract(), (h * 1.3).fract(), (h * 1.7).fract());
        }
        for m in [mesh, jittered] {
            let l = tet_cotangent_laplacian(&m).unwrap();
            let scale = max_abs(l.values());
            let ones = vec![1.0; m.vertex_count()];
            assert!(max_abs(&multiply(&l, &ones).unwrap()) <= 1e-13 * scale);
            assert!(is_symmetric(&l, 1e-14 * scale));
            let boundary: std::collections::HashSet<u32> =
                m.boundary_triangles().into_iter().flatten().collect();
            let f: Vec<f64> = m
                .positions()
                .iter()
                .map(|p| 0.3 * p.x - 1.2 * p.y + 2.0 * p.z + 0.7)
                .collect();
            let lf = multiply(&l, &f).unwrap();
            let mut interior = 0;
            for (i, v) in lf.iter().enumerate() {
                if !boundary.contains(&(i as u32)) {
                    interior += 1;
                    assert!(v.abs() <= 1e-12 * scale, "vertex {i}: {v}");
                }
            }
            assert!(interior > 0);
            let volume: f64 = m.signed_volumes().iter().sum();
            for kind in [MassKind::Barycentric, MassKind::Voronoi] {
                let total: f64 = tet_mass_diagonal(&m, kind).unwrap().iter().sum();
                assert!((total - volume).abs() < 1e-12 * volume, "{kind:?}");
            }
        }
    }

    #[test]
    fn regular_tet_voronoi_mass_is_a_quarter() {
        let p = vec![
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(1.0, -1.0, -1.0),
            DVec3::new(-1.0, 1.0, -1.0),
            DVec3::new(-1.0, -1.0, 1.0),
        ];
        let m = TetMesh::new(p, vec![[0, 1, 2, 3]]).unwrap();
        let v = m.signed_volumes()[0].abs();
        for mass in tet_mass_diagonal(&m, MassKind::Voronoi).unwrap() {
            assert!((mass - v / 4.0).abs() < 1e-14);
        }
        // Entry check: L_ij = (1/6) l_kl cot(theta_kl) with the regular dihedral angle.
        let l = tet_cotangent_laplacian(&m).unwrap();
        let edge = 8f64.sqrt();
        let cot_dihedral = 1.0 / 8f64.sqrt(); // cos = 1/3, sin = sqrt(8)/3
        let expected = edge * cot_dihedral / 6.0;
        assert!((l.get_entry(0, 1).unwrap().into_value() - expected).abs() < 1e-14);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(32))]

        /// On randomly jittered, randomly scaled spheres: `L 1 = 0`, symmetry, and
        /// `L(s x) = L(x)` for any uniform scale s.
        #[test]
        fn cotangent_laplacian_properties_hold_on_random_meshes(
            seed in 0u64..1_000_000,
            jitter in 0.0f64..0.3,
            log_scale in -8.0f64..8.0,
        ) {
            let mut mesh = generate::icosphere(1.0, 2).unwrap();
            let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let mut next = || {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            for p in mesh.positions_mut() {
                *p += jitter * DVec3::new(next(), next(), next());
            }
            let l = cotangent_laplacian(&mesh).unwrap();
            let scale = max_abs(l.values());
            let ones = vec![1.0; mesh.vertex_count()];
            proptest::prop_assert!(max_abs(&multiply(&l, &ones).unwrap()) <= 1e-12 * scale);
            proptest::prop_assert!(is_symmetric(&l, 1e-13 * scale));
            let s = 10f64.powf(log_scale);
            mesh.map_positions(|p| s * p).unwrap();
            let scaled = cotangent_laplacian(&mesh).unwrap();
            let diff = scaled
                .values()
                .iter()
                .zip(l.values())
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            proptest::prop_assert!(diff <= 1e-11 * scale, "scale {}: {}", s, diff);
        }
    }
}
