//! Triangle and tetrahedral meshes with validation.
//!
//! Positions are stored in f64 ([`DVec3`]): file formats such as OFF and TetGen carry
//! 15-16 significant digits, and the discrete operators must reproduce other libraries'
//! double-precision results to 1e-10. Real-time paths (skinning, cloth, GPU buffers)
//! convert to f32 at their own boundary with [`TriMesh::positions_f32`].
//!
//! A mesh is constructed through a fallible constructor that checks what every algorithm
//! relies on (indices in range, finite coordinates, no element repeating a vertex), so
//! downstream code may index without bounds surprises. Softer problems that algorithms
//! can live with (zero-area elements, unreferenced vertices, non-manifold edges) are
//! reported by [`TriMesh::validate`] as warnings; [`crate::defects::defects`] lists every
//! defect of a mesh as scanned (duplicate vertices and faces, non-manifold edges and
//! vertices, holes, components, orientation) with the culprits.

use glam::{DVec3, Vec3};

use crate::error::{Error, Result};

/// Axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Componentwise minimum.
    pub min: DVec3,
    /// Componentwise maximum.
    pub max: DVec3,
}

impl Aabb {
    /// The smallest box holding every point; `None` for an empty set.
    pub fn from_points(points: &[DVec3]) -> Option<Self> {
        let first = *points.first()?;
        let (min, max) = points
            .iter()
            .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        Some(Aabb { min, max })
    }

    /// Length of the box's diagonal.
    pub fn diagonal(&self) -> f64 {
        (self.max - self.min).length()
    }

    /// Centre of the box.
    pub fn center(&self) -> DVec3 {
        0.5 * (self.min + self.max)
    }
}

/// Problems that do not stop algorithms from running but that a user should hear about.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ValidationReport {
    /// Elements whose area (triangles) or volume (tets) is zero or below `1e-14 * diag^d`.
    pub degenerate_elements: Vec<usize>,
    /// Vertices that no element uses.
    pub unreferenced_vertices: Vec<usize>,
    /// Undirected edges shared by more than two triangles (triangle meshes only).
    pub non_manifold_edges: Vec<[u32; 2]>,
    /// Tetrahedra with negative signed volume (tet meshes only).
    pub inverted_elements: Vec<usize>,
}

impl ValidationReport {
    /// True when nothing was found.
    pub fn is_clean(&self) -> bool {
        self.degenerate_elements.is_empty()
            && self.unreferenced_vertices.is_empty()
            && self.non_manifold_edges.is_empty()
            && self.inverted_elements.is_empty()
    }

    /// One human-readable line per kind of problem found.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        let list = |v: &[usize]| {
            let shown: Vec<String> = v.iter().take(8).map(|i| i.to_string()).collect();
            let more = if v.len() > 8 { ", ..." } else { "" };
            format!("{}{}", shown.join(", "), more)
        };
        if !self.degenerate_elements.is_empty() {
            out.push(format!(
                "{} degenerate (zero-area or zero-volume) elements: {}",
                self.degenerate_elements.len(),
                list(&self.degenerate_elements)
            ));
        }
        if !self.unreferenced_vertices.is_empty() {
            out.push(format!(
                "{} unreferenced vertices: {}",
                self.unreferenced_vertices.len(),
                list(&self.unreferenced_vertices)
            ));
        }
        if !self.non_manifold_edges.is_empty() {
            out.push(format!(
                "{} non-manifold edges (shared by more than two triangles), first {:?}",
                self.non_manifold_edges.len(),
                self.non_manifold_edges[0]
            ));
        }
        if !self.inverted_elements.is_empty() {
            out.push(format!(
                "{} inverted (negative volume) tetrahedra: {}",
                self.inverted_elements.len(),
                list(&self.inverted_elements)
            ));
        }
        out
    }
}

fn check_positions(positions: &[DVec3]) -> Result<()> {
    match positions.iter().position(|p| !p.is_finite()) {
        Some(vertex) => Err(Error::NonFinite { vertex }),
        None => Ok(()),
    }
}

fn check_elements<const N: usize>(
    kind: &'static str,
    elements: &[[u32; N]],
    vertex_count: usize,
) -> Result<()> {
    for (element, e) in elements.iter().enumerate() {
        for (a, &index) in e.iter().enumerate() {
            if index as usize >= vertex_count {
                return Err(Error::InvalidIndex {
                    kind,
                    element,
                    index: index as u64,
                    vertex_count,
                });
            }
            if e[..a].contains(&index) {
                return Err(Error::RepeatedVertex {
                    kind,
                    element,
                    index,
                });
            }
        }
    }
    Ok(())
}

fn unreferenced<const N: usize>(elements: &[[u32; N]], vertex_count: usize) -> Vec<usize> {
    let mut used = vec![false; vertex_count];
    for e in elements {
        for &i in e {
            used[i as usize] = true;
        }
    }
    used.iter()
        .enumerate()
        .filter_map(|(i, &u)| (!u).then_some(i))
        .collect()
}

/// A triangle mesh: vertex positions and counter-clockwise triangles.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Builds a mesh, rejecting out-of-range indices, triangles that repeat a vertex and
    /// non-finite coordinates.
    pub fn new(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        check_positions(&positions)?;
        check_elements("triangle", &triangles, positions.len())?;
        Ok(TriMesh {
            positions,
            triangles,
        })
    }

    /// Vertex positions.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Vertex positions, to move vertices while keeping the connectivity.
    ///
    /// Writing a non-finite value is not prevented here; operators check for it and
    /// return [`Error::NonFinite`].
    pub fn positions_mut(&mut self) -> &mut [DVec3] {
        &mut self.positions
    }

    /// Replaces every position at once (same count required).
    pub fn set_positions(&mut self, positions: &[DVec3]) -> Result<()> {
        if positions.len() != self.positions.len() {
            return Err(Error::invalid_parameter(
                "positions",
                format!(
                    "expected {} positions, got {}",
                    self.positions.len(),
                    positions.len()
                ),
            ));
        }
        check_positions(positions)?;
        self.positions.copy_from_slice(positions);
        Ok(())
    }

    /// Triangles as vertex index triples.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Positions converted to f32 for rendering and real-time paths.
    pub fn positions_f32(&self) -> Vec<Vec3> {
        self.positions.iter().map(|p| p.as_vec3()).collect()
    }

    /// Fails with [`Error::NonFinite`] if a position was made non-finite after construction.
    pub fn check_finite(&self) -> Result<()> {
        check_positions(&self.positions)
    }

    /// The three corner positions of triangle `t`.
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Bounding box; `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::from_points(&self.positions)
    }

    /// Area of every triangle, `|(b - a) x (c - a)| / 2`.
    pub fn triangle_areas(&self) -> Vec<f64> {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                0.5 * (b - a).cross(c - a).length()
            })
            .collect()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        self.triangle_areas().iter().sum()
    }

    /// Unit face normals (zero for a degenerate triangle).
    pub fn face_normals(&self) -> Vec<DVec3> {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect()
    }

    /// Unit vertex normals, weighting each incident face normal by the face's corner angle
    /// at the vertex (Thürmer and Wüthrich 1998), which does not depend on how the
    /// surface is triangulated. Vertices with no non-degenerate face get a zero normal.
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut normals = vec![DVec3::ZERO; self.positions.len()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let p = self.corners(t);
            let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            for k in 0..3 {
                let e1 = (p[(k + 1) % 3] - p[k]).normalize_or_zero();
                let e2 = (p[(k + 2) % 3] - p[k]).normalize_or_zero();
                let angle = e1.dot(e2).clamp(-1.0, 1.0).acos();
                normals[tri[k] as usize] += angle * n;
            }
        }
        normals.iter().map(|n| n.normalize_or_zero()).collect()
    }

    /// Reports degenerate triangles, unreferenced vertices and non-manifold edges.
    pub fn validate(&self) -> ValidationReport {
        let scale = self.bounds().map_or(0.0, |b| b.diagonal());
        let threshold = 1e-14 * scale * scale;
        let degenerate_elements = self
            .triangle_areas()
            .iter()
            .enumerate()
            .filter_map(|(t, &a)| (a <= threshold).then_some(t))
            .collect();
        let edges = crate::topology::EdgeMap::new(self);
        let non_manifold_edges = edges
            .edges()
            .iter()
            .zip(edges.face_counts())
            .filter_map(|(e, &count)| (count > 2).then_some(*e))
            .collect();
        ValidationReport {
            degenerate_elements,
            unreferenced_vertices: unreferenced(&self.triangles, self.positions.len()),
            non_manifold_edges,
            inverted_elements: Vec::new(),
        }
    }

    /// Applies `f` to every position (e.g. a rigid transform or a scale).
    pub fn map_positions(&mut self, f: impl Fn(DVec3) -> DVec3) -> Result<()> {
        for p in &mut self.positions {
            *p = f(*p);
        }
        check_positions(&self.positions)
    }
}

/// A tetrahedral mesh. Positive orientation: `(b - a) . ((c - a) x (d - a)) > 0`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TetMesh {
    positions: Vec<DVec3>,
    tets: Vec<[u32; 4]>,
}

impl TetMesh {
    /// Builds a tet mesh, rejecting out-of-range indices, tets that repeat a vertex and
    /// non-finite coordinates. Orientation and volume are reported by [`TetMesh::validate`].
    pub fn new(positions: Vec<DVec3>, tets: Vec<[u32; 4]>) -> Result<Self> {
        check_positions(&positions)?;
        check_elements("tetrahedron", &tets, positions.len())?;
        Ok(TetMesh { positions, tets })
    }

    /// Vertex positions.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Vertex positions, to move nodes while keeping the connectivity.
    pub fn positions_mut(&mut self) -> &mut [DVec3] {
        &mut self.positions
    }

    /// Tetrahedra as vertex index quadruples.
    pub fn tets(&self) -> &[[u32; 4]] {
        &self.tets
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of tetrahedra.
    pub fn tet_count(&self) -> usize {
        self.tets.len()
    }

    /// Fails with [`Error::NonFinite`] if a position was made non-finite after construction.
    pub fn check_finite(&self) -> Result<()> {
        check_positions(&self.positions)
    }

    /// The four corner positions of tet `t`.
    pub fn corners(&self, t: usize) -> [DVec3; 4] {
        let [a, b, c, d] = self.tets[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
            self.positions[d as usize],
        ]
    }

    /// Signed volume of every tet, `(b - a) . ((c - a) x (d - a)) / 6`.
    pub fn signed_volumes(&self) -> Vec<f64> {
        (0..self.tets.len())
            .map(|t| {
                let [a, b, c, d] = self.corners(t);
                (b - a).dot((c - a).cross(d - a)) / 6.0
            })
            .collect()
    }

    /// Bounding box; `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::from_points(&self.positions)
    }

    /// Reports zero-volume and inverted tets and unreferenced vertices.
    pub fn validate(&self) -> ValidationReport {
        let scale = self.bounds().map_or(0.0, |b| b.diagonal());
        let threshold = 1e-14 * scale.powi(3);
        let volumes = self.signed_volumes();
        ValidationReport {
            degenerate_elements: volumes
                .iter()
                .enumerate()
                .filter_map(|(t, &v)| (v.abs() <= threshold).then_some(t))
                .collect(),
            inverted_elements: volumes
                .iter()
                .enumerate()
                .filter_map(|(t, &v)| (v < -threshold).then_some(t))
                .collect(),
            unreferenced_vertices: unreferenced(&self.tets, self.positions.len()),
            non_manifold_edges: Vec::new(),
        }
    }

    /// The boundary surface: every triangle face that belongs to exactly one tet, oriented
    /// outwards for positively oriented tets. Vertex indices are those of the tet mesh.
    pub fn boundary_triangles(&self) -> Vec<[u32; 3]> {
        // Faces opposite to each corner, ordered so that the normal points away from it.
        const FACES: [[usize; 3]; 4] = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];
        let mut faces: Vec<([u32; 3], [u32; 3])> = Vec::with_capacity(self.tets.len() * 4);
        for tet in &self.tets {
            for f in FACES {
                let tri = [tet[f[0]], tet[f[1]], tet[f[2]]];
                let mut key = tri;
                key.sort_unstable();
                faces.push((key, tri));
            }
        }
        faces.sort_unstable_by_key(|(key, _)| *key);
        let mut out = Vec::new();
        let mut i = 0;
        while i < faces.len() {
            let mut j = i + 1;
            while j < faces.len() && faces[j].0 == faces[i].0 {
                j += 1;
            }
            if j - i == 1 {
                out.push(faces[i].1);
            }
            i = j;
        }
        out
    }

    /// The boundary surface as a triangle mesh over all of the tet mesh's vertices
    /// (interior vertices are kept, unreferenced, so indices match).
    pub fn boundary_mesh(&self) -> TriMesh {
        TriMesh {
            positions: self.positions.clone(),
            triangles: self.boundary_triangles(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_tet() -> TetMesh {
        TetMesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
            vec![[0, 1, 2, 3]],
        )
        .unwrap()
    }

    #[test]
    fn rejects_bad_indices_and_nan() {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y];
        assert!(matches!(
            TriMesh::new(p.clone(), vec![[0, 1, 3]]),
            Err(Error::InvalidIndex {
                element: 0,
                index: 3,
                ..
            })
        ));
        assert!(matches!(
            TriMesh::new(p.clone(), vec![[0, 1, 1]]),
            Err(Error::RepeatedVertex { index: 1, .. })
        ));
        let mut q = p;
        q[2].y = f64::NAN;
        assert!(matches!(
            TriMesh::new(q, vec![[0, 1, 2]]),
            Err(Error::NonFinite { vertex: 2 })
        ));
    }

    #[test]
    fn reports_degenerate_and_unreferenced() {
        let p = vec![DVec3::ZERO, DVec3::X, 2.0 * DVec3::X, DVec3::Y];
        let m = TriMesh::new(p, vec![[0, 1, 2]]).unwrap();
        let r = m.validate();
        assert_eq!(r.degenerate_elements, vec![0]);
        assert_eq!(r.unreferenced_vertices, vec![3]);
        assert_eq!(r.warnings().len(), 2);
    }

    #[test]
    fn tet_volume_orientation_and_boundary() {
        let t = unit_tet();
        assert!((t.signed_volumes()[0] - 1.0 / 6.0).abs() < 1e-15);
        assert!(t.validate().is_clean());
        let b = t.boundary_mesh();
        assert_eq!(b.triangle_count(), 4);
        // Outward normals: each face normal points away from the tet's centroid.
        let centroid = DVec3::splat(0.25);
        for (f, n) in b.face_normals().iter().enumerate() {
            let c = b.corners(f);
            let fc = (c[0] + c[1] + c[2]) / 3.0;
            assert!(n.dot(fc - centroid) > 0.0, "face {f} points inwards");
        }
        let inverted = TetMesh::new(t.positions().to_vec(), vec![[0, 2, 1, 3]]).unwrap();
        assert_eq!(inverted.validate().inverted_elements, vec![0]);
    }

    #[test]
    fn vertex_normals_of_a_flat_patch_point_up() {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y];
        let m = TriMesh::new(p, vec![[0, 1, 2], [0, 2, 3]]).unwrap();
        for n in m.vertex_normals() {
            assert!((n - DVec3::Z).length() < 1e-12);
        }
    }
}
