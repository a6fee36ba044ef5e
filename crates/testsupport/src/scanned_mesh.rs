//! Defective meshes as scanners and exporters leave them, built from a clean mesh:
//! unreferenced vertices, holes, split (duplicate) vertices, zero-area faces, a
//! non-manifold fin and a second component. Shared by the geometry and solver crates'
//! `mesh_defects` tests.

use sinew_geometry::TriMesh;
use sinew_geometry::glam::DVec3;
use sinew_geometry::topology;

/// Inserts `count` unreferenced vertices between the original ones (and after them);
/// returns the mesh, the new index of every original vertex and the unreferenced ones.
pub fn with_unreferenced(m: &TriMesh, count: usize) -> (TriMesh, Vec<usize>, Vec<usize>) {
    let n = m.vertex_count();
    let step = (n / count).max(1);
    let mut positions = Vec::new();
    let mut new_index = vec![0usize; n];
    let mut loose = Vec::new();
    let far = |k: usize| DVec3::new(10.0 + k as f64, -3.0 - 0.25 * k as f64, 0.5);
    for (v, &p) in m.positions().iter().enumerate() {
        if v % step == 0 && loose.len() < count {
            loose.push(positions.len());
            positions.push(far(loose.len()));
        }
        new_index[v] = positions.len();
        positions.push(p);
    }
    while loose.len() < count {
        loose.push(positions.len());
        positions.push(far(loose.len()));
    }
    let triangles = m
        .triangles()
        .iter()
        .map(|t| t.map(|v| new_index[v as usize] as u32))
        .collect();
    (
        TriMesh::new(positions, triangles).unwrap(),
        new_index,
        loose,
    )
}

/// Removes `holes` faces that share no vertex with each other: `holes` holes of three
/// edges each. Returns the mesh and the removed faces (indices into `m`).
pub fn punch_holes(m: &TriMesh, holes: usize) -> (TriMesh, Vec<usize>) {
    let rings = topology::vertex_neighbors(m);
    let mut blocked = vec![false; m.vertex_count()];
    let mut removed = Vec::new();
    let stride = m.triangle_count() / holes;
    let mut t = 0;
    while removed.len() < holes && t < m.triangle_count() {
        let tri = m.triangles()[t];
        if tri.iter().all(|&v| !blocked[v as usize]) {
            removed.push(t);
            for &v in &tri {
                blocked[v as usize] = true;
                for &w in rings.row(v as usize) {
                    blocked[w as usize] = true;
                }
            }
            t += stride;
        } else {
            t += 1;
        }
    }
    assert_eq!(removed.len(), holes);
    let triangles = m
        .triangles()
        .iter()
        .enumerate()
        .filter_map(|(t, tri)| (!removed.contains(&t)).then_some(*tri))
        .collect();
    (
        TriMesh::new(m.positions().to_vec(), triangles).unwrap(),
        removed,
    )
}

/// The faces around `v` in fan order, when they form one closed, consistently oriented
/// fan (`None` otherwise).
pub fn ordered_fan(m: &TriMesh, v: u32) -> Option<Vec<usize>> {
    let faces = topology::vertex_faces(m);
    let around: Vec<usize> = faces.row(v as usize).iter().map(|&t| t as usize).collect();
    let rotated = |t: usize| {
        let tri = m.triangles()[t];
        let k = tri.iter().position(|&x| x == v).unwrap();
        [tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]]
    };
    let mut fan = vec![*around.first()?];
    while fan.len() < around.len() {
        let last = rotated(*fan.last()?);
        let next = around
            .iter()
            .copied()
            .find(|&t| rotated(t)[1] == last[2] && !fan.contains(&t))?;
        fan.push(next);
    }
    let (first, last) = (rotated(fan[0]), rotated(*fan.last()?));
    (fan.len() >= 4 && last[2] == first[1]).then_some(fan)
}

/// Splits `count` vertices, far apart, in two: a copy at the same position takes half of
/// the fan. Returns the mesh and the (original, copy) pairs.
pub fn split_vertices(m: &TriMesh, count: usize) -> (TriMesh, Vec<(usize, usize)>) {
    let rings = topology::vertex_neighbors(m);
    let mut blocked = vec![false; m.vertex_count()];
    let mut positions = m.positions().to_vec();
    let mut triangles = m.triangles().to_vec();
    let mut pairs = Vec::new();
    let stride = m.vertex_count() / count;
    let mut v = 1;
    while pairs.len() < count && v < m.vertex_count() {
        let near = |u: usize| rings.row(u).iter().any(|&w| blocked[w as usize]);
        let fan = (!blocked[v] && !near(v))
            .then(|| ordered_fan(m, v as u32))
            .flatten();
        let Some(fan) = fan else {
            v += 1;
            continue;
        };
        let copy = positions.len();
        positions.push(positions[v]);
        for &t in &fan[..fan.len() / 2] {
            for x in triangles[t].iter_mut() {
                if *x as usize == v {
                    *x = copy as u32;
                }
            }
        }
        blocked[v] = true;
        for &w in rings.row(v) {
            blocked[w as usize] = true;
        }
        pairs.push((v, copy));
        v += stride;
    }
    assert_eq!(pairs.len(), count);
    (TriMesh::new(positions, triangles).unwrap(), pairs)
}

/// Adds `count` zero-area faces `[a, b, m]` on edges `(a, b)`, `m` a new vertex at the
/// edge's midpoint. Returns the mesh and the new faces.
pub fn add_zero_area(m: &TriMesh, count: usize) -> (TriMesh, Vec<usize>) {
    let mut positions = m.positions().to_vec();
    let mut triangles = m.triangles().to_vec();
    let mut added = Vec::new();
    for k in 0..count {
        let [a, b, _] = m.triangles()[k * m.triangle_count() / count];
        positions.push(0.5 * (positions[a as usize] + positions[b as usize]));
        added.push(triangles.len());
        triangles.push([a, b, positions.len() as u32 - 1]);
    }
    (TriMesh::new(positions, triangles).unwrap(), added)
}

/// Adds a fin: a third face `[a, b, f]` on the edge of face 0 opposite corner 2.
pub fn add_fin(m: &TriMesh) -> (TriMesh, [u32; 2]) {
    let [a, b, _] = m.triangles()[0];
    let mut positions = m.positions().to_vec();
    let (pa, pb) = (positions[a as usize], positions[b as usize]);
    let normal = m.face_normals()[0];
    positions.push(0.5 * (pa + pb) + (pb - pa).length() * normal);
    let mut triangles = m.triangles().to_vec();
    triangles.push([a, b, positions.len() as u32 - 1]);
    (
        TriMesh::new(positions, triangles).unwrap(),
        [a.min(b), a.max(b)],
    )
}

/// The mesh and a copy of it moved by `shift`, as one mesh of two components.
pub fn two_components(m: &TriMesh, shift: DVec3) -> (TriMesh, TriMesh) {
    let mut moved = m.clone();
    moved.map_positions(|p| p + shift).unwrap();
    let n = m.vertex_count() as u32;
    let mut positions = m.positions().to_vec();
    positions.extend_from_slice(moved.positions());
    let mut triangles = m.triangles().to_vec();
    triangles.extend(moved.triangles().iter().map(|t| t.map(|v| v + n)));
    (TriMesh::new(positions, triangles).unwrap(), moved)
}
