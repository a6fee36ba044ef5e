//! The defects of a triangle mesh as scanned: what [`defects`] finds, with the culprits.
//!
//! Real meshes are rarely clean. The full Stanford bunny has unreferenced vertices and
//! holes; others have coincident (duplicate) vertices, zero-area faces, faces listed
//! twice, edges shared by more than two faces, "bowtie" vertices where two fans of
//! faces touch at a point, several connected components and faces whose orientation
//! disagrees with their neighbours'. [`defects`] lists every one of them so that a user
//! can find them in their own data; the operators and solvers give each a defined
//! result (see [`crate::operators`] and the solver crate's deformers).
//!
//! Definitions used here:
//!
//! - **unreferenced vertex**: no triangle uses it;
//! - **duplicate vertices**: two or more vertices at exactly the same position (bitwise
//!   equal coordinates, `-0.0 == 0.0`), grouped;
//! - **degenerate face**: twice its area is at most `1e-14` times its longest squared
//!   edge, the test of [`crate::operators::degenerate_triangles`] under which the
//!   operators give it no weight (zero-area faces, needles and caps alike);
//! - **duplicate face**: the same three vertices as an earlier face, in any order;
//! - **non-manifold edge**: used by more than two faces;
//! - **non-manifold vertex**: a referenced vertex whose faces form more than one fan
//!   (faces around it joined through the edges at it), e.g. two cones touching tip to tip;
//! - **boundary loop** (hole or outer rim): a closed walk of edges used by one face each;
//! - **connected component**: a maximal set of referenced vertices joined by edges
//!   (unreferenced vertices are not counted as components);
//! - **inconsistently oriented edge**: an edge used by exactly two faces that both
//!   traverse it in the same direction.

use crate::error::Result;
use crate::mesh::TriMesh;
use crate::topology::{self, EdgeMap};

/// An edge used by more than two faces.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NonManifoldEdge {
    /// The edge's vertices, smaller first.
    pub edge: [u32; 2],
    /// The faces that use it (more than two), ascending.
    pub faces: Vec<usize>,
}

/// A face that repeats an earlier face's vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DuplicateFace {
    /// The repeating face.
    pub face: usize,
    /// The first face with the same vertices.
    pub first: usize,
}

/// A connected component of the referenced vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Component {
    /// Its lowest-numbered vertex (components are listed in the order of this vertex).
    pub first_vertex: u32,
    /// Number of vertices.
    pub vertices: usize,
    /// Number of faces.
    pub faces: usize,
}

/// Everything [`defects`] found. Index lists are ascending unless said otherwise.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeshDefects {
    /// Number of vertices of the mesh.
    pub vertex_count: usize,
    /// Number of faces of the mesh.
    pub face_count: usize,
    /// Vertices no face uses.
    pub unreferenced_vertices: Vec<u32>,
    /// Groups of two or more vertices at exactly the same position, each ascending, the
    /// groups in the order of their lowest vertex.
    pub duplicate_vertices: Vec<Vec<u32>>,
    /// Degenerate (zero-area, needle or cap) faces.
    pub degenerate_faces: Vec<usize>,
    /// Faces that repeat an earlier face's vertices.
    pub duplicate_faces: Vec<DuplicateFace>,
    /// Edges used by more than two faces.
    pub non_manifold_edges: Vec<NonManifoldEdge>,
    /// Referenced vertices whose faces form more than one fan.
    pub non_manifold_vertices: Vec<u32>,
    /// Boundary loops (holes and outer rims) as vertex sequences following the faces'
    /// orientation; see [`topology::boundary_loops`].
    pub boundary_loops: Vec<Vec<u32>>,
    /// Connected components of the referenced vertices.
    pub components: Vec<Component>,
    /// Edges used by two faces that traverse them in the same direction.
    pub inconsistent_edges: Vec<[u32; 2]>,
}

impl MeshDefects {
    /// True when nothing was found: no unreferenced, duplicate or non-manifold vertex,
    /// no degenerate, duplicate or inconsistently oriented face, no non-manifold edge, no
    /// boundary and at most one component (a closed, clean, consistently oriented
    /// surface, or an empty mesh).
    pub fn is_clean(&self) -> bool {
        self.unreferenced_vertices.is_empty()
            && self.duplicate_vertices.is_empty()
            && self.degenerate_faces.is_empty()
            && self.duplicate_faces.is_empty()
            && self.non_manifold_edges.is_empty()
            && self.non_manifold_vertices.is_empty()
            && self.boundary_loops.is_empty()
            && self.components.len() <= 1
            && self.inconsistent_edges.is_empty()
    }

    /// The sizes (vertex counts) of the boundary loops, in the order of
    /// [`MeshDefects::boundary_loops`].
    pub fn boundary_loop_sizes(&self) -> Vec<usize> {
        self.boundary_loops.iter().map(Vec::len).collect()
    }

    /// The vertices that repeat another's position: every member of
    /// [`MeshDefects::duplicate_vertices`] but the first of its group.
    pub fn duplicate_vertex_count(&self) -> usize {
        self.duplicate_vertices.iter().map(|g| g.len() - 1).sum()
    }

    /// Whether every edge used by two faces is traversed in opposite directions.
    pub fn is_consistently_oriented(&self) -> bool {
        self.inconsistent_edges.is_empty()
    }

    /// One human-readable line per kind of defect found, each with its count and the
    /// first few culprits (at most `shown` of them).
    pub fn lines(&self, shown: usize) -> Vec<String> {
        fn list<T: std::fmt::Debug>(items: &[T], shown: usize) -> String {
            list_with(items, shown, |i| format!("{i:?}"))
        }
        fn list_with<T>(items: &[T], shown: usize, show: impl Fn(&T) -> String) -> String {
            let head: Vec<String> = items.iter().take(shown).map(show).collect();
            let more = if items.len() > shown { ", ..." } else { "" };
            format!("{}{more}", head.join(", "))
        }
        let mut out = Vec::new();
        if !self.unreferenced_vertices.is_empty() {
            out.push(format!(
                "{} unreferenced vertices: {}",
                self.unreferenced_vertices.len(),
                list(&self.unreferenced_vertices, shown)
            ));
        }
        if !self.duplicate_vertices.is_empty() {
            out.push(format!(
                "{} duplicate vertices (coincident positions) in {} groups: {}",
                self.duplicate_vertex_count(),
                self.duplicate_vertices.len(),
                list(&self.duplicate_vertices, shown)
            ));
        }
        if !self.degenerate_faces.is_empty() {
            out.push(format!(
                "{} degenerate (zero-area) faces: {}",
                self.degenerate_faces.len(),
                list(&self.degenerate_faces, shown)
            ));
        }
        if !self.duplicate_faces.is_empty() {
            out.push(format!(
                "{} duplicate faces: {}",
                self.duplicate_faces.len(),
                list_with(&self.duplicate_faces, shown, |d| format!(
                    "{} repeats {}",
                    d.face, d.first
                ))
            ));
        }
        if !self.non_manifold_edges.is_empty() {
            out.push(format!(
                "{} non-manifold edges (more than two faces): {}",
                self.non_manifold_edges.len(),
                list_with(&self.non_manifold_edges, shown, |e| format!(
                    "{:?} ({} faces)",
                    e.edge,
                    e.faces.len()
                ))
            ));
        }
        if !self.non_manifold_vertices.is_empty() {
            out.push(format!(
                "{} non-manifold vertices (several fans of faces): {}",
                self.non_manifold_vertices.len(),
                list(&self.non_manifold_vertices, shown)
            ));
        }
        if !self.boundary_loops.is_empty() {
            out.push(format!(
                "{} boundary loops (holes), sizes: {}",
                self.boundary_loops.len(),
                list(&self.boundary_loop_sizes(), shown)
            ));
        }
        if self.components.len() > 1 {
            let sizes: Vec<usize> = self.components.iter().map(|c| c.vertices).collect();
            out.push(format!(
                "{} connected components, vertex counts: {}",
                self.components.len(),
                list(&sizes, shown)
            ));
        }
        if !self.inconsistent_edges.is_empty() {
            out.push(format!(
                "inconsistent orientation: {} edges traversed the same way by both faces: {}",
                self.inconsistent_edges.len(),
                list(&self.inconsistent_edges, shown)
            ));
        }
        out
    }
}

/// Finds every defect of `mesh` listed in the [module documentation](self).
///
/// Errors: [`crate::Error::NonFinite`] when a position was made non-finite after
/// construction. Linear in the mesh size up to the sorts (`O(n log n)`).
pub fn defects(mesh: &TriMesh) -> Result<MeshDefects> {
    let n = mesh.vertex_count();
    let tris = mesh.triangles();
    let degenerate = crate::operators::degenerate_triangles(mesh)?;

    let mut referenced = vec![false; n];
    for tri in tris {
        for &v in tri {
            referenced[v as usize] = true;
        }
    }
    let unreferenced_vertices: Vec<u32> =
        (0..n as u32).filter(|&v| !referenced[v as usize]).collect();

    // Coincident positions: sort by the coordinates' bit patterns (with -0.0 as 0.0).
    let key = |v: u32| exact_key(mesh.positions()[v as usize]);
    let mut order: Vec<u32> = (0..n as u32).collect();
    order.sort_unstable_by_key(|&v| (key(v), v));
    let mut duplicate_vertices = Vec::new();
    let mut i = 0;
    while i < order.len() {
        let mut j = i + 1;
        while j < order.len() && key(order[j]) == key(order[i]) {
            j += 1;
        }
        if j - i > 1 {
            duplicate_vertices.push(order[i..j].to_vec());
        }
        i = j;
    }
    duplicate_vertices.sort_unstable_by_key(|g| g[0]);

    let degenerate_faces: Vec<usize> = (0..tris.len()).filter(|&t| degenerate[t]).collect();

    // Duplicate faces: equal sorted vertex triples.
    let mut sorted: Vec<([u32; 3], usize)> = tris
        .iter()
        .enumerate()
        .map(|(t, tri)| {
            let mut s = *tri;
            s.sort_unstable();
            (s, t)
        })
        .collect();
    sorted.sort_unstable();
    let mut duplicate_faces = Vec::new();
    let mut group = 0;
    for w in 1..sorted.len() {
        if sorted[w].0 != sorted[w - 1].0 {
            group = w;
        } else {
            duplicate_faces.push(DuplicateFace {
                face: sorted[w].1,
                first: sorted[group].1,
            });
        }
    }
    duplicate_faces.sort_unstable_by_key(|d| d.face);

    // Edges: non-manifold ones and orientation of the manifold interior ones.
    let edges = EdgeMap::new(mesh);
    let mut faces_of_edge: Vec<Vec<(usize, bool)>> = vec![Vec::new(); edges.edges().len()];
    for (t, tri) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[(k + 1) % 3], tri[(k + 2) % 3]);
            faces_of_edge[edges.opposite_edge(t, k)].push((t, a < b));
        }
    }
    let mut non_manifold_edges = Vec::new();
    let mut inconsistent_edges = Vec::new();
    for (e, faces) in faces_of_edge.iter().enumerate() {
        if faces.len() > 2 {
            let mut list: Vec<usize> = faces.iter().map(|f| f.0).collect();
            list.sort_unstable();
            non_manifold_edges.push(NonManifoldEdge {
                edge: edges.edges()[e],
                faces: list,
            });
        } else if faces.len() == 2 && faces[0].1 == faces[1].1 {
            inconsistent_edges.push(edges.edges()[e]);
        }
    }

    // Non-manifold vertices: the faces around a vertex joined through shared edges at it.
    let vertex_faces = topology::vertex_faces(mesh);
    let mut non_manifold_vertices = Vec::new();
    let mut parent: Vec<usize> = Vec::new();
    for v in 0..n {
        let around = vertex_faces.row(v);
        if around.len() < 2 {
            continue;
        }
        parent.clear();
        parent.extend(0..around.len());
        fn find(parent: &mut [usize], mut x: usize) -> usize {
            while parent[x] != x {
                parent[x] = parent[parent[x]];
                x = parent[x];
            }
            x
        }
        for a in 0..around.len() {
            let ta = tris[around[a] as usize];
            for b in a + 1..around.len() {
                let tb = tris[around[b] as usize];
                let shares = ta.iter().any(|&w| w as usize != v && tb.contains(&w));
                if shares {
                    let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
                    parent[ra] = rb;
                }
            }
        }
        let root = find(&mut parent, 0);
        if (1..around.len()).any(|a| find(&mut parent, a) != root) {
            non_manifold_vertices.push(v as u32);
        }
    }

    let boundary_loops = topology::boundary_loops(mesh);

    let (label, count) = topology::connected_components(n, edges.edges());
    let mut first_of_label = vec![u32::MAX; count];
    let mut vertices_of_label = vec![0usize; count];
    let mut faces_of_label = vec![0usize; count];
    for v in 0..n {
        if referenced[v] {
            let l = label[v] as usize;
            if first_of_label[l] == u32::MAX {
                first_of_label[l] = v as u32;
            }
            vertices_of_label[l] += 1;
        }
    }
    for tri in tris {
        faces_of_label[label[tri[0] as usize] as usize] += 1;
    }
    // `connected_components` numbers components by their lowest vertex, so this keeps
    // them in the order of `first_vertex`.
    let components: Vec<Component> = (0..count)
        .filter(|&l| first_of_label[l] != u32::MAX)
        .map(|l| Component {
            first_vertex: first_of_label[l],
            vertices: vertices_of_label[l],
            faces: faces_of_label[l],
        })
        .collect();

    Ok(MeshDefects {
        vertex_count: n,
        face_count: tris.len(),
        unreferenced_vertices,
        duplicate_vertices,
        degenerate_faces,
        duplicate_faces,
        non_manifold_edges,
        non_manifold_vertices,
        boundary_loops,
        components,
        inconsistent_edges,
    })
}

/// The key of a position for exact coincidence: its coordinates' bits, with `-0.0` as
/// `0.0` (shared with the STL reader's exact weld).
pub(crate) fn exact_key(p: glam::DVec3) -> [u64; 3] {
    p.to_array().map(|c| (c + 0.0).to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn a_closed_tetrahedron_is_clean() {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let d = defects(&TriMesh::new(p, t).unwrap()).unwrap();
        assert!(d.is_clean(), "{d:?}");
        assert!(d.lines(5).is_empty());
    }

    #[test]
    fn a_bowtie_and_a_flipped_face() {
        // Two triangles touching at vertex 0 only, the second listed clockwise.
        let p = vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::Y,
            -DVec3::X,
            -DVec3::Y,
            DVec3::new(1.0, 1.0, 0.0),
        ];
        let t = vec![[0, 1, 2], [0, 3, 4], [1, 5, 2], [2, 1, 5]];
        let d = defects(&TriMesh::new(p, t).unwrap()).unwrap();
        assert_eq!(d.non_manifold_vertices, vec![0]);
        assert_eq!(d.duplicate_faces, vec![DuplicateFace { face: 3, first: 2 }]);
        // Edge (1, 2) is used by faces 0, 2 and 3.
        assert_eq!(d.non_manifold_edges.len(), 1);
        assert_eq!(d.non_manifold_edges[0].edge, [1, 2]);
        assert_eq!(d.non_manifold_edges[0].faces, vec![0, 2, 3]);
        // Faces 2 and 3 both traverse (1, 5) and (5, 2) in opposite senses: consistent?
        // [1, 5, 2] has 1->5, [2, 1, 5] has 1->5 too: inconsistent.
        assert!(d.inconsistent_edges.contains(&[1, 5]));
        assert_eq!(d.components.len(), 1);
    }
}
