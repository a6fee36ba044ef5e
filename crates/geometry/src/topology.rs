//! Mesh connectivity: unique edges, vertex one-rings (CSR), face adjacency, boundary loops
//! and connected components.

use crate::mesh::TriMesh;

/// Compressed sparse rows: `neighbors(i) = indices[offsets[i]..offsets[i + 1]]`.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Csr {
    /// `offsets.len() == rows + 1`.
    pub offsets: Vec<usize>,
    /// Concatenated rows.
    pub indices: Vec<u32>,
}

impl Csr {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[u32] {
        &self.indices[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Builds a CSR from (row, value) pairs; rows keep the order in which pairs come.
    pub fn from_pairs(rows: usize, pairs: &[(u32, u32)]) -> Self {
        let mut offsets = vec![0usize; rows + 1];
        for &(r, _) in pairs {
            offsets[r as usize + 1] += 1;
        }
        for i in 0..rows {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut indices = vec![0u32; pairs.len()];
        for &(r, v) in pairs {
            indices[fill[r as usize]] = v;
            fill[r as usize] += 1;
        }
        Csr { offsets, indices }
    }
}

/// The unique undirected edges of a triangle mesh and the triangles that use each.
#[derive(Clone, Debug)]
pub struct EdgeMap {
    edges: Vec<[u32; 2]>,
    face_counts: Vec<u32>,
    /// For every triangle corner `3 t + k`, the edge opposite that corner, i.e. the edge
    /// `(tri[(k + 1) % 3], tri[(k + 2) % 3])`.
    corner_edge: Vec<u32>,
}

impl EdgeMap {
    /// Collects the edges (`[min, max]`, sorted) of `mesh`.
    pub fn new(mesh: &TriMesh) -> Self {
        let tris = mesh.triangles();
        let mut half: Vec<(u32, u32, u32)> = Vec::with_capacity(tris.len() * 3);
        for (t, tri) in tris.iter().enumerate() {
            for k in 0..3 {
                let a = tri[(k + 1) % 3];
                let b = tri[(k + 2) % 3];
                half.push((a.min(b), a.max(b), (3 * t + k) as u32));
            }
        }
        half.sort_unstable();
        let mut edges = Vec::new();
        let mut face_counts = Vec::new();
        let mut corner_edge = vec![0u32; half.len()];
        let mut i = 0;
        while i < half.len() {
            let key = (half[i].0, half[i].1);
            let id = edges.len() as u32;
            let mut j = i;
            while j < half.len() && (half[j].0, half[j].1) == key {
                corner_edge[half[j].2 as usize] = id;
                j += 1;
            }
            edges.push([key.0, key.1]);
            face_counts.push((j - i) as u32);
            i = j;
        }
        EdgeMap {
            edges,
            face_counts,
            corner_edge,
        }
    }

    /// Sorted unique edges.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// How many triangles use each edge (1 = boundary, 2 = interior, more = non-manifold).
    pub fn face_counts(&self) -> &[u32] {
        &self.face_counts
    }

    /// Edge index opposite corner `k` of triangle `t`.
    pub fn opposite_edge(&self, t: usize, k: usize) -> usize {
        self.corner_edge[3 * t + k] as usize
    }

    /// Edges used by exactly one triangle.
    pub fn boundary_edges(&self) -> Vec<[u32; 2]> {
        self.edges
            .iter()
            .zip(&self.face_counts)
            .filter_map(|(e, &c)| (c == 1).then_some(*e))
            .collect()
    }
}

/// Vertex one-rings: the sorted neighbours of every vertex, as CSR.
pub fn vertex_neighbors(mesh: &TriMesh) -> Csr {
    let mut pairs = Vec::with_capacity(mesh.triangle_count() * 6);
    for tri in mesh.triangles() {
        for k in 0..3 {
            let a = tri[k];
            let b = tri[(k + 1) % 3];
            pairs.push((a, b));
            pairs.push((b, a));
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    Csr::from_pairs(mesh.vertex_count(), &pairs)
}

/// The triangles incident to every vertex, as CSR.
pub fn vertex_faces(mesh: &TriMesh) -> Csr {
    let mut pairs = Vec::with_capacity(mesh.triangle_count() * 3);
    for (t, tri) in mesh.triangles().iter().enumerate() {
        for &v in tri {
            pairs.push((v, t as u32));
        }
    }
    Csr::from_pairs(mesh.vertex_count(), &pairs)
}

/// For every triangle and corner `k`, the triangle across the edge opposite corner `k`
/// (`None` on a boundary edge; on a non-manifold edge, one of the other triangles).
pub fn face_adjacency(mesh: &TriMesh) -> Vec<[Option<u32>; 3]> {
    let edges = EdgeMap::new(mesh);
    let mut first: Vec<Option<u32>> = vec![None; edges.edges().len()];
    let mut second: Vec<Option<u32>> = vec![None; edges.edges().len()];
    for t in 0..mesh.triangle_count() {
        for k in 0..3 {
            let e = edges.opposite_edge(t, k);
            if first[e].is_none() {
                first[e] = Some(t as u32);
            } else if second[e].is_none() {
                second[e] = Some(t as u32);
            }
        }
    }
    (0..mesh.triangle_count())
        .map(|t| {
            std::array::from_fn(|k| {
                let e = edges.opposite_edge(t, k);
                if first[e] == Some(t as u32) {
                    second[e]
                } else {
                    first[e]
                }
            })
        })
        .collect()
}

/// Boundary loops as vertex sequences, each following the triangles' orientation.
///
/// Loops are found by walking directed boundary half-edges; at a vertex where several
/// boundary loops touch, the walk takes the first unused outgoing half-edge.
pub fn boundary_loops(mesh: &TriMesh) -> Vec<Vec<u32>> {
    let edges = EdgeMap::new(mesh);
    // Directed boundary half-edges, oriented as they appear in their triangle.
    let mut outgoing: Vec<(u32, u32)> = Vec::new();
    for (t, tri) in mesh.triangles().iter().enumerate() {
        for k in 0..3 {
            if edges.face_counts()[edges.opposite_edge(t, k)] == 1 {
                outgoing.push((tri[(k + 1) % 3], tri[(k + 2) % 3]));
            }
        }
    }
    outgoing.sort_unstable();
    let next = Csr::from_pairs(mesh.vertex_count(), &outgoing);
    let mut used = vec![false; outgoing.len()];
    let mut loops = Vec::new();
    for start in 0..outgoing.len() {
        if used[start] {
            continue;
        }
        let mut lp = Vec::new();
        let mut h = start;
        loop {
            used[h] = true;
            let (a, b) = outgoing[h];
            lp.push(a);
            let range = next.offsets[b as usize]..next.offsets[b as usize + 1];
            match range.clone().find(|&i| !used[i]) {
                Some(i) => h = i,
                None => break,
            }
        }
        loops.push(lp);
    }
    loops
}

/// Connected components of the vertex graph: a component id per vertex (isolated vertices
/// get a component of their own) and the number of components.
pub fn connected_components(vertex_count: usize, edges: &[[u32; 2]]) -> (Vec<u32>, usize) {
    // Union-find with path halving and union by size.
    let mut parent: Vec<u32> = (0..vertex_count as u32).collect();
    let mut size = vec![1u32; vertex_count];
    fn find(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for &[a, b] in edges {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra != rb {
            let (big, small) = if size[ra as usize] >= size[rb as usize] {
                (ra, rb)
            } else {
                (rb, ra)
            };
            parent[small as usize] = big;
            size[big as usize] += size[small as usize];
        }
    }
    let mut label = vec![u32::MAX; vertex_count];
    let mut component = vec![0u32; vertex_count];
    let mut count = 0usize;
    for (v, c) in component.iter_mut().enumerate() {
        let r = find(&mut parent, v as u32) as usize;
        if label[r] == u32::MAX {
            label[r] = count as u32;
            count += 1;
        }
        *c = label[r];
    }
    (component, count)
}

/// Connected components of a triangle mesh's vertices.
pub fn mesh_components(mesh: &TriMesh) -> (Vec<u32>, usize) {
    connected_components(mesh.vertex_count(), EdgeMap::new(mesh).edges())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn two_triangles() -> TriMesh {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::new(1.0, 1.0, 0.0), DVec3::Y];
        TriMesh::new(p, vec![[0, 1, 2], [0, 2, 3]]).unwrap()
    }

    #[test]
    fn edges_rings_and_adjacency() {
        let m = two_triangles();
        let e = EdgeMap::new(&m);
        assert_eq!(e.edges().len(), 5);
        assert_eq!(e.boundary_edges().len(), 4);
        let n = vertex_neighbors(&m);
        assert_eq!(n.row(0), &[1, 2, 3]);
        assert_eq!(n.row(1), &[0, 2]);
        let adj = face_adjacency(&m);
        // Corner 1 of triangle 0 is vertex 1, opposite edge (2, 0), shared with triangle 1.
        assert_eq!(adj[0][1], Some(1));
        assert_eq!(adj[0][0], None);
        assert_eq!(vertex_faces(&m).row(0), &[0, 1]);
    }

    #[test]
    fn boundary_loop_follows_orientation() {
        let loops = boundary_loops(&two_triangles());
        assert_eq!(loops.len(), 1);
        let lp = &loops[0];
        assert_eq!(lp.len(), 4);
        let start = lp.iter().position(|&v| v == 0).unwrap();
        let rotated: Vec<u32> = (0..4).map(|i| lp[(start + i) % 4]).collect();
        assert_eq!(rotated, vec![0, 1, 2, 3]);
    }

    #[test]
    fn components_count_islands() {
        let (c, n) = connected_components(5, &[[0, 1], [1, 2], [3, 4]]);
        assert_eq!(n, 2);
        assert_eq!(c[0], c[2]);
        assert_ne!(c[0], c[3]);
        let (_, n) = connected_components(3, &[]);
        assert_eq!(n, 3);
    }
}
