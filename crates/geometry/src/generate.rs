//! Procedural meshes: grids, spheres, cylinders, polygon prisms, a capsule arm with a bone
//! chain and its tet volume, tet boxes and beams. All are right-handed, Y up, in metres, with
//! counter-clockwise (outward-facing) triangles and positively oriented tetrahedra.

use std::collections::HashMap;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::mesh::{TetMesh, TriMesh};

fn at_least(name: &'static str, value: usize, min: usize) -> Result<()> {
    if value < min {
        return Err(Error::invalid_parameter(
            name,
            format!("must be at least {min}, got {value}"),
        ));
    }
    Ok(())
}

fn positive(name: &'static str, value: f64) -> Result<()> {
    if !(value.is_finite() && value > 0.0) {
        return Err(Error::invalid_parameter(
            name,
            format!("must be positive and finite, got {value}"),
        ));
    }
    Ok(())
}

/// A grid of `columns x rows` vertices in the x-y plane, starting at the origin, columns
/// along +x and rows along -y, spanning `width x height`; vertex index
/// `row * columns + column`. Triangles face +z. This is the cloth layout of the
/// simulation scenes (`top-left` = vertex 0).
pub fn grid(columns: usize, rows: usize, width: f64, height: f64) -> Result<TriMesh> {
    at_least("columns", columns, 2)?;
    at_least("rows", rows, 2)?;
    positive("width", width)?;
    positive("height", height)?;
    let mut positions = Vec::with_capacity(columns * rows);
    for r in 0..rows {
        for c in 0..columns {
            positions.push(DVec3::new(
                width * c as f64 / (columns - 1) as f64,
                -height * r as f64 / (rows - 1) as f64,
                0.0,
            ));
        }
    }
    let mut triangles = Vec::with_capacity(2 * (columns - 1) * (rows - 1));
    for r in 0..rows - 1 {
        for c in 0..columns - 1 {
            let i = (r * columns + c) as u32;
            let right = i + 1;
            let below = i + columns as u32;
            let diag = below + 1;
            // Alternate the diagonal so the grid has no preferred shear direction.
            if (r + c) % 2 == 0 {
                triangles.push([i, below, diag]);
                triangles.push([i, diag, right]);
            } else {
                triangles.push([i, below, right]);
                triangles.push([right, below, diag]);
            }
        }
    }
    TriMesh::new(positions, triangles)
}

/// A UV sphere of `radius` with `segments` around the Y axis and `rings` from pole to pole
/// (two pole vertices, `segments * (rings - 1)` others).
pub fn uv_sphere(radius: f64, segments: usize, rings: usize) -> Result<TriMesh> {
    positive("radius", radius)?;
    at_least("segments", segments, 3)?;
    at_least("rings", rings, 2)?;
    let mut positions = vec![DVec3::new(0.0, radius, 0.0)];
    for r in 1..rings {
        let theta = std::f64::consts::PI * r as f64 / rings as f64;
        for s in 0..segments {
            let phi = std::f64::consts::TAU * s as f64 / segments as f64;
            positions.push(
                radius
                    * DVec3::new(
                        theta.sin() * phi.cos(),
                        theta.cos(),
                        -theta.sin() * phi.sin(),
                    ),
            );
        }
    }
    positions.push(DVec3::new(0.0, -radius, 0.0));
    let south = (positions.len() - 1) as u32;
    let ring = |r: usize, s: usize| (1 + (r - 1) * segments + s % segments) as u32;
    let mut triangles = Vec::new();
    for s in 0..segments {
        triangles.push([0, ring(1, s), ring(1, s + 1)]);
        triangles.push([south, ring(rings - 1, s + 1), ring(rings - 1, s)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segments {
            let (a, b) = (ring(r, s), ring(r, s + 1));
            let (c, d) = (ring(r + 1, s), ring(r + 1, s + 1));
            triangles.push([a, c, d]);
            triangles.push([a, d, b]);
        }
    }
    TriMesh::new(positions, triangles)
}

/// An icosphere: the icosahedron subdivided `subdivisions` times (each triangle into four,
/// new vertices projected onto the sphere). It has `10 * 4^k + 2` vertices: k = 5 gives
/// 10,242, k = 7 gives 163,842 and k = 8 gives 655,362.
pub fn icosphere(radius: f64, subdivisions: u32) -> Result<TriMesh> {
    positive("radius", radius)?;
    if subdivisions > 10 {
        return Err(Error::invalid_parameter(
            "subdivisions",
            format!("at most 10 (10.5M vertices), got {subdivisions}"),
        ));
    }
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut positions: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut triangles: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut midpoint: HashMap<(u32, u32), u32> =
            HashMap::with_capacity(triangles.len() * 3 / 2);
        let mut next = Vec::with_capacity(triangles.len() * 4);
        let mut mid = |a: u32, b: u32, positions: &mut Vec<DVec3>| {
            let key = (a.min(b), a.max(b));
            *midpoint.entry(key).or_insert_with(|| {
                let p = (positions[a as usize] + positions[b as usize]).normalize();
                positions.push(p);
                (positions.len() - 1) as u32
            })
        };
        for &[a, b, c] in &triangles {
            let ab = mid(a, b, &mut positions);
            let bc = mid(b, c, &mut positions);
            let ca = mid(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        triangles = next;
    }
    for p in &mut positions {
        *p *= radius;
    }
    TriMesh::new(positions, triangles)
}

/// An open or capped cylinder around the Y axis from `y = 0` to `y = height`, with
/// `segments` around and `stacks` bands along its length.
pub fn cylinder(
    radius: f64,
    height: f64,
    segments: usize,
    stacks: usize,
    capped: bool,
) -> Result<TriMesh> {
    positive("radius", radius)?;
    positive("height", height)?;
    at_least("segments", segments, 3)?;
    at_least("stacks", stacks, 1)?;
    let mut positions = Vec::with_capacity(segments * (stacks + 1) + 2);
    for k in 0..=stacks {
        let y = height * k as f64 / stacks as f64;
        for s in 0..segments {
            let phi = std::f64::consts::TAU * s as f64 / segments as f64;
            positions.push(DVec3::new(radius * phi.cos(), y, -radius * phi.sin()));
        }
    }
    let at = |k: usize, s: usize| (k * segments + s % segments) as u32;
    let mut triangles = Vec::new();
    for k in 0..stacks {
        for s in 0..segments {
            triangles.push([at(k, s), at(k, s + 1), at(k + 1, s + 1)]);
            triangles.push([at(k, s), at(k + 1, s + 1), at(k + 1, s)]);
        }
    }
    if capped {
        let bottom = positions.len() as u32;
        positions.push(DVec3::ZERO);
        let top = positions.len() as u32;
        positions.push(DVec3::new(0.0, height, 0.0));
        for s in 0..segments {
            triangles.push([bottom, at(0, s + 1), at(0, s)]);
            triangles.push([top, at(stacks, s), at(stacks, s + 1)]);
        }
    }
    TriMesh::new(positions, triangles)
}

/// The triangles of an open tube of `rings` rings of `sides` vertices each, vertex
/// `r * sides + k` being vertex `k` of ring `r` (the layout [`tube_positions`] writes),
/// facing outwards when the rings turn as [`tube_positions`] turns them.
pub fn tube_triangles(rings: usize, sides: usize) -> Vec<[u32; 3]> {
    let at = |r: usize, k: usize| (r * sides + k % sides) as u32;
    let mut triangles = Vec::with_capacity(2 * sides * rings.saturating_sub(1));
    for r in 1..rings {
        for k in 0..sides {
            triangles.push([at(r - 1, k), at(r - 1, k + 1), at(r, k + 1)]);
            triangles.push([at(r - 1, k), at(r, k + 1), at(r, k)]);
        }
    }
    triangles
}

/// The vertices of a tube of radius `radius` around the polyline `points` (a rope, a
/// hair strand), `sides` per point, written into `out` (cleared first; no allocation
/// once `out` has room for `points.len() * sides`).
///
/// Ring `r` lies in the plane through `points[r]` normal to the tangent
/// `t_r = normalize(p_{r+1} - p_{r-1})` (one-sided at the ends), its vertex `k` at
/// `p_r + radius (cos(phi_k) n_r + sin(phi_k) b_r)`, `phi_k = 2 pi k / sides`,
/// `b_r = t_r x n_r`. The normals follow the curve by parallel transport, the rotation
/// minimizing frame (Bishop 1975; Hanson and Ma 1995, "Parallel transport approach to
/// curve framing"): `n_r` is `n_{r-1}` turned by the smallest rotation taking `t_{r-1}`
/// onto `t_r`, so the tube does not twist where the curve does not. Coincident points
/// keep the previous tangent; a polyline of fewer than two distinct points gives rings
/// about +Y.
pub fn tube_positions(points: &[glam::Vec3], radius: f32, sides: usize, out: &mut Vec<glam::Vec3>) {
    use glam::{Quat, Vec3};
    out.clear();
    let n = points.len();
    let mut tangent = Vec3::Y;
    let mut normal = Vec3::X;
    for r in 0..n {
        let ahead = points[(r + 1).min(n - 1)] - points[r.saturating_sub(1)];
        let next = ahead.normalize_or_zero();
        if next != Vec3::ZERO {
            if r == 0 || tangent == Vec3::ZERO {
                // The first frame: any normal orthogonal to the tangent.
                normal = next.any_orthonormal_vector();
            } else {
                normal = (Quat::from_rotation_arc(tangent, next) * normal)
                    .reject_from_normalized(next)
                    .normalize_or(next.any_orthonormal_vector());
            }
            tangent = next;
        }
        let binormal = tangent.cross(normal);
        for k in 0..sides {
            let phi = std::f32::consts::TAU * k as f32 / sides as f32;
            out.push(points[r] + radius * (phi.cos() * normal + phi.sin() * binormal));
        }
    }
}

/// A torus around the Y axis: `ring_segments` around the ring of radius `major_radius`
/// and `tube_segments` around the tube of radius `minor_radius < major_radius`; vertex
/// `i * tube_segments + j` sits at ring angle `i` and tube angle `j`.
pub fn torus(
    major_radius: f64,
    minor_radius: f64,
    ring_segments: usize,
    tube_segments: usize,
) -> Result<TriMesh> {
    positive("major_radius", major_radius)?;
    positive("minor_radius", minor_radius)?;
    if minor_radius >= major_radius {
        return Err(Error::invalid_parameter(
            "minor_radius",
            format!("must be below major_radius ({major_radius}), got {minor_radius}"),
        ));
    }
    at_least("ring_segments", ring_segments, 3)?;
    at_least("tube_segments", tube_segments, 3)?;
    let mut positions = Vec::with_capacity(ring_segments * tube_segments);
    for i in 0..ring_segments {
        let (sin_u, cos_u) = (std::f64::consts::TAU * i as f64 / ring_segments as f64).sin_cos();
        for j in 0..tube_segments {
            let (sin_v, cos_v) =
                (std::f64::consts::TAU * j as f64 / tube_segments as f64).sin_cos();
            let radial = major_radius + minor_radius * cos_v;
            positions.push(DVec3::new(
                radial * cos_u,
                minor_radius * sin_v,
                -radial * sin_u,
            ));
        }
    }
    let index =
        |i: usize, j: usize| ((i % ring_segments) * tube_segments + j % tube_segments) as u32;
    let mut triangles = Vec::with_capacity(2 * ring_segments * tube_segments);
    for i in 0..ring_segments {
        for j in 0..tube_segments {
            let (a, b, c, d) = (
                index(i, j),
                index(i + 1, j),
                index(i + 1, j + 1),
                index(i, j + 1),
            );
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    TriMesh::new(positions, triangles)
}

/// A capsule-shaped arm along +x with a chain of bones, for skinning demos.
#[derive(Clone, Debug)]
pub struct Arm {
    /// The skin: a capsule of the arm's length and radius.
    pub mesh: TriMesh,
    /// Joint positions along the x axis, from the shoulder (`x = 0`) to the tip.
    pub joints: Vec<DVec3>,
    /// Bones as `[parent joint, child joint]`, a chain `0 -> 1 -> ... -> n`.
    pub bones: Vec<[usize; 2]>,
}

/// A capsule arm of `length` and `radius` along +x, with `bones` equal bones and
/// `rings_per_bone` rings of `segments` vertices along each bone (fine rings make the
/// candy-wrapper artefact of linear blend skinning visible), plus hemispherical caps.
pub fn capsule_arm(
    length: f64,
    radius: f64,
    bones: usize,
    rings_per_bone: usize,
    segments: usize,
) -> Result<Arm> {
    positive("length", length)?;
    positive("radius", radius)?;
    at_least("bones", bones, 1)?;
    at_least("rings_per_bone", rings_per_bone, 1)?;
    at_least("segments", segments, 3)?;
    let cap_rings = (segments / 4).max(2);
    // Profile: (x, r) pairs from the left pole to the right pole.
    let mut profile = Vec::new();
    for i in 1..cap_rings {
        let a = std::f64::consts::FRAC_PI_2 * (1.0 - i as f64 / cap_rings as f64);
        profile.push((-radius * a.sin(), radius * a.cos()));
    }
    let rings = bones * rings_per_bone;
    for i in 0..=rings {
        profile.push((length * i as f64 / rings as f64, radius));
    }
    for i in 1..cap_rings {
        let a = std::f64::consts::FRAC_PI_2 * i as f64 / cap_rings as f64;
        profile.push((length + radius * a.sin(), radius * a.cos()));
    }
    let mut positions = vec![DVec3::new(-radius, 0.0, 0.0)];
    for &(x, r) in &profile {
        for s in 0..segments {
            let phi = std::f64::consts::TAU * s as f64 / segments as f64;
            positions.push(DVec3::new(x, r * phi.cos(), r * phi.sin()));
        }
    }
    positions.push(DVec3::new(length + radius, 0.0, 0.0));
    let last = (positions.len() - 1) as u32;
    let at = |k: usize, s: usize| (1 + k * segments + s % segments) as u32;
    let n = profile.len();
    let mut triangles = Vec::new();
    for s in 0..segments {
        triangles.push([0, at(0, s + 1), at(0, s)]);
        triangles.push([last, at(n - 1, s), at(n - 1, s + 1)]);
    }
    for k in 0..n - 1 {
        for s in 0..segments {
            triangles.push([at(k, s), at(k, s + 1), at(k + 1, s + 1)]);
            triangles.push([at(k, s), at(k + 1, s + 1), at(k + 1, s)]);
        }
    }
    let mesh = TriMesh::new(positions, triangles)?;
    let joints = (0..=bones)
        .map(|j| DVec3::new(length * j as f64 / bones as f64, 0.0, 0.0))
        .collect();
    let bones = (0..bones).map(|b| [b, b + 1]).collect();
    Ok(Arm {
        mesh,
        joints,
        bones,
    })
}

/// The capsule arm's volume as tets: the skin's vertices keep their indices, and each
/// ring of the skin gets an axis vertex at its centre (on the bones' axis, appended after the
/// skin's vertices). Between two rings, each pair of neighbouring skin vertices and the
/// two axis vertices make a prism, split into three tets by the smallest-index rule
/// (Dompierre et al. 1999, "How to subdivide pyramids, prisms and hexahedra into
/// tetrahedra"), which makes neighbouring prisms agree on their shared faces; the end
/// rings close on the poles. `segments` is the number of vertices per ring, as given to
/// [`capsule_arm`]. The axis vertices between the caps lie on the bones, as bounded
/// biharmonic weights need.
pub fn capsule_arm_volume(arm: &Arm, segments: usize) -> Result<TetMesh> {
    let skin = arm.mesh.positions();
    let n = skin.len();
    at_least("segments", segments, 3)?;
    let rings = n.saturating_sub(2) / segments;
    if rings < 2 || rings * segments + 2 != n {
        return Err(Error::invalid_parameter(
            "segments",
            format!(
                "the skin's {n} vertices are not two poles and rings of {segments}: not a \
                 capsule_arm skin of {segments} segments"
            ),
        ));
    }
    let ring = |k: usize, s: usize| (1 + k * segments + s % segments) as u32;
    let mut positions = skin.to_vec();
    for k in 0..rings {
        let x = skin[ring(k, 0) as usize].x;
        positions.push(DVec3::new(x, 0.0, 0.0));
    }
    let axis = |k: usize| (n + k) as u32;
    let mut tets = Vec::new();
    let mut push = |t: [u32; 4], positions: &[DVec3]| {
        let p = |i: u32| positions[i as usize];
        let volume = (p(t[1]) - p(t[0])).dot((p(t[2]) - p(t[0])).cross(p(t[3]) - p(t[0])));
        tets.push(if volume < 0.0 {
            [t[0], t[1], t[3], t[2]]
        } else {
            t
        });
    };
    for k in 0..rings - 1 {
        for s in 0..segments {
            let prism = [
                axis(k),
                ring(k, s),
                ring(k, s + 1),
                axis(k + 1),
                ring(k + 1, s),
                ring(k + 1, s + 1),
            ];
            for t in split_prism(prism) {
                push(t, &positions);
            }
        }
    }
    let last = (n - 1) as u32;
    for s in 0..segments {
        push([0, axis(0), ring(0, s), ring(0, s + 1)], &positions);
        push(
            [
                last,
                axis(rings - 1),
                ring(rings - 1, s),
                ring(rings - 1, s + 1),
            ],
            &positions,
        );
    }
    TetMesh::new(positions, tets)
}

/// Three tets of the prism `[a, b, c]` (bottom) x `[d, e, f]` (top, `d` over `a`) by the
/// smallest-index rule: each quad face is cut along the diagonal from its smallest vertex.
fn split_prism(v: [u32; 6]) -> [[u32; 4]; 3] {
    // The rotations and reflections of the prism that bring each vertex to place 0.
    const MAP: [[usize; 6]; 6] = [
        [0, 1, 2, 3, 4, 5],
        [1, 2, 0, 4, 5, 3],
        [2, 0, 1, 5, 3, 4],
        [3, 5, 4, 0, 2, 1],
        [4, 3, 5, 1, 0, 2],
        [5, 4, 3, 2, 1, 0],
    ];
    let smallest = (0..6).min_by_key(|&i| v[i]).unwrap_or(0);
    let w = MAP[smallest].map(|i| v[i]);
    if w[1].min(w[5]) < w[2].min(w[4]) {
        [
            [w[0], w[1], w[2], w[5]],
            [w[0], w[1], w[5], w[4]],
            [w[0], w[4], w[5], w[3]],
        ]
    } else {
        [
            [w[0], w[1], w[2], w[4]],
            [w[0], w[4], w[2], w[5]],
            [w[0], w[4], w[5], w[3]],
        ]
    }
}

/// The surface of the box from `lo` to `hi`: corner `i` takes `hi` on the axes of the set
/// bits of `i` (x = bit 0, y = bit 1, z = bit 2) and `lo` on the others; two outward
/// triangles per face, cut along the diagonals through corner 0 or 7, the ones the Kuhn
/// subdivision of [`tet_box`] puts on its boundary (so the box is the boundary of a
/// `tet_box` of one cell, and a cage whose faces its tet mesh conforms to).
///
/// Errors: non-finite corners, or `hi` not above `lo` on every axis.
pub fn box_surface(lo: DVec3, hi: DVec3) -> Result<TriMesh> {
    if !(lo.is_finite() && hi.is_finite() && hi.cmpgt(lo).all()) {
        return Err(Error::invalid_parameter(
            "hi",
            format!("the box needs finite corners with hi > lo on every axis, got {lo} and {hi}"),
        ));
    }
    let corners = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    // Counter-clockwise seen from outside: -z, +z, -y, +y, -x, +x.
    let triangles = vec![
        [0, 2, 3],
        [0, 3, 1],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 6, 7],
        [2, 7, 3],
        [0, 4, 6],
        [0, 6, 2],
        [1, 3, 7],
        [1, 7, 5],
    ];
    TriMesh::new(corners, triangles)
}

/// A closed prism over `polygon` (counter-clockwise in the xy plane) from `z = 0` to
/// `z = height`, with a cap vertex at `centre` on each end, triangles facing outwards:
/// vertices `0..k` the bottom ring, `k..2k` the top ring, then the bottom and top
/// centres. The caps are fans from the centres, so the polygon must be star-shaped from
/// `centre` (an L or a star around a point of its kernel), the usual concave cages.
///
/// Errors: fewer than 3 corners, non-finite input, or a non-positive height.
pub fn polygon_prism(polygon: &[(f64, f64)], centre: (f64, f64), height: f64) -> Result<TriMesh> {
    at_least("polygon", polygon.len(), 3)?;
    positive("height", height)?;
    let k = polygon.len() as u32;
    let mut positions: Vec<DVec3> = polygon
        .iter()
        .map(|&(x, y)| DVec3::new(x, y, 0.0))
        .collect();
    positions.extend(polygon.iter().map(|&(x, y)| DVec3::new(x, y, height)));
    positions.push(DVec3::new(centre.0, centre.1, 0.0));
    positions.push(DVec3::new(centre.0, centre.1, height));
    if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
        return Err(Error::invalid_parameter(
            "polygon",
            format!("corner {} is not finite", i % polygon.len()),
        ));
    }
    let (bottom, top) = (2 * k, 2 * k + 1);
    let mut triangles = Vec::with_capacity(4 * polygon.len());
    for i in 0..k {
        let j = (i + 1) % k;
        triangles.extend([
            [bottom, j, i],
            [top, k + i, k + j],
            [i, j, k + j],
            [i, k + j, k + i],
        ]);
    }
    TriMesh::new(positions, triangles)
}

/// A box `[0, size.x] x [0, size.y] x [0, size.z]` cut into `resolution` cubes per axis,
/// each split into six positively oriented tetrahedra along its main diagonal (the Kuhn
/// subdivision, which is conforming: neighbouring cubes share face diagonals).
pub fn tet_box(size: DVec3, resolution: [usize; 3]) -> Result<TetMesh> {
    positive("size.x", size.x)?;
    positive("size.y", size.y)?;
    positive("size.z", size.z)?;
    for (name, r) in ["resolution.x", "resolution.y", "resolution.z"]
        .into_iter()
        .zip(resolution)
    {
        at_least(name, r, 1)?;
    }
    let [nx, ny, nz] = resolution;
    let index = |i: usize, j: usize, k: usize| (i + (nx + 1) * (j + (ny + 1) * k)) as u32;
    let mut positions = Vec::with_capacity((nx + 1) * (ny + 1) * (nz + 1));
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                positions.push(DVec3::new(
                    size.x * i as f64 / nx as f64,
                    size.y * j as f64 / ny as f64,
                    size.z * k as f64 / nz as f64,
                ));
            }
        }
    }
    // The six monotone paths from corner 000 to 111, one tet each.
    const PATHS: [[usize; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut tets = Vec::with_capacity(6 * nx * ny * nz);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                for path in PATHS {
                    let mut corner = [i, j, k];
                    let mut tet = [index(i, j, k); 4];
                    for (step, &axis) in path.iter().enumerate() {
                        corner[axis] += 1;
                        tet[step + 1] = index(corner[0], corner[1], corner[2]);
                    }
                    let p = |v: u32| positions[v as usize];
                    let volume = (p(tet[1]) - p(tet[0]))
                        .dot((p(tet[2]) - p(tet[0])).cross(p(tet[3]) - p(tet[0])));
                    if volume < 0.0 {
                        tet.swap(2, 3);
                    }
                    tets.push(tet);
                }
            }
        }
    }
    TetMesh::new(positions, tets)
}

/// A cantilever beam along +x: `tet_box` of `length x height x depth` with `cells_along`
/// cubes along the length and as many across as keeps the cells about cubic.
pub fn tet_beam(length: f64, height: f64, depth: f64, cells_along: usize) -> Result<TetMesh> {
    positive("length", length)?;
    at_least("cells_along", cells_along, 1)?;
    let h = length / cells_along as f64;
    let across = |d: f64| ((d / h).round() as usize).max(1);
    tet_box(
        DVec3::new(length, height, depth),
        [cells_along, across(height), across(depth)],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tube_rings_sit_around_the_polyline_without_twist() {
        use glam::Vec3;
        // A quarter circle in the x-y plane, then a straight piece.
        let mut points: Vec<Vec3> = (0..=16)
            .map(|i| {
                let a = std::f32::consts::FRAC_PI_2 * i as f32 / 16.0;
                Vec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        points.extend((1..=4).map(|i| Vec3::new(-0.25 * i as f32, 1.0, 0.0)));
        let (radius, sides) = (0.05, 6);
        let mut out = Vec::new();
        tube_positions(&points, radius, sides, &mut out);
        assert_eq!(out.len(), points.len() * sides);
        for (r, p) in points.iter().enumerate() {
            let n = points.len() - 1;
            let t = (points[(r + 1).min(n)] - points[r.saturating_sub(1)]).normalize();
            for k in 0..sides {
                let d = out[r * sides + k] - *p;
                assert!((d.length() - radius).abs() < 1e-6, "ring {r} vertex {k}");
                assert!(d.dot(t).abs() < 1e-5, "ring {r} is normal to the tangent");
            }
        }
        // A planar curve transports its normal within the plane's normal direction: the
        // first normal turns with the curve, so vertex 0's offset keeps its angle to +z.
        let first = (out[0] - points[0]).normalize().dot(Vec3::Z);
        for r in 0..points.len() {
            let d = (out[r * sides] - points[r]).normalize();
            assert!((d.dot(Vec3::Z) - first).abs() < 1e-4, "ring {r} twisted");
        }
        let triangles = tube_triangles(points.len(), sides);
        assert_eq!(triangles.len(), 2 * sides * (points.len() - 1));
        let mesh = TriMesh::new(out.iter().map(|p| p.as_dvec3()).collect(), triangles).unwrap();
        // Outward: every face normal points away from its ring's centre.
        for (f, normal) in mesh.triangles().iter().zip(mesh.face_normals()) {
            let r = f[0] as usize / sides;
            let c = mesh.positions()[f[0] as usize] - points[r].as_dvec3();
            assert!(normal.dot(c) > 0.0);
        }
    }
    use crate::topology::{boundary_loops, mesh_components};

    fn closed_and_outward(mesh: &TriMesh) {
        assert!(boundary_loops(mesh).is_empty(), "mesh has a boundary");
        assert!(
            mesh.validate().is_clean(),
            "{:?}",
            mesh.validate().warnings()
        );
        // Divergence theorem: volume = (1/3) sum (centroid . n) area > 0 for outward normals.
        let mut volume = 0.0;
        for t in 0..mesh.triangle_count() {
            let [a, b, c] = mesh.corners(t);
            volume += a.dot(b.cross(c)) / 6.0;
        }
        assert!(volume > 0.0, "normals point inwards");
    }

    #[test]
    fn icosphere_counts_and_shape() {
        for k in 0..4 {
            let m = icosphere(2.0, k).unwrap();
            assert_eq!(m.vertex_count(), 10 * 4usize.pow(k) + 2);
            assert_eq!(m.triangle_count(), 20 * 4usize.pow(k));
            closed_and_outward(&m);
            for p in m.positions() {
                assert!((p.length() - 2.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn spheres_cylinders_and_arm_are_closed() {
        closed_and_outward(&uv_sphere(1.0, 16, 8).unwrap());
        closed_and_outward(&cylinder(0.5, 2.0, 12, 3, true).unwrap());
        let t = torus(1.0, 0.3, 24, 12).unwrap();
        assert_eq!(
            (t.vertex_count(), t.triangle_count()),
            (24 * 12, 2 * 24 * 12)
        );
        assert!(boundary_loops(&t).is_empty() && t.validate().is_clean());
        // Every face normal points away from the tube's centre line.
        for (f, normal) in t.face_normals().iter().enumerate() {
            let c = t.corners(f);
            let centroid = (c[0] + c[1] + c[2]) / 3.0;
            let on_ring = DVec3::new(centroid.x, 0.0, centroid.z).normalize();
            assert!(
                normal.dot(centroid - on_ring) > 0.0,
                "face {f} points inwards"
            );
        }
        assert!(torus(1.0, 1.5, 8, 8).is_err());
        let arm = capsule_arm(2.0, 0.25, 3, 6, 16).unwrap();
        closed_and_outward(&arm.mesh);
        assert_eq!(arm.joints.len(), 4);
        assert_eq!(arm.bones, vec![[0, 1], [1, 2], [2, 3]]);
        assert_eq!(mesh_components(&arm.mesh).1, 1);
    }

    /// The arm's volume is a valid, conforming tet mesh whose boundary is the skin, with
    /// the axis vertices on the bones; a skin of another ring size is refused.
    #[test]
    fn the_capsule_arm_volume_is_bounded_by_the_skin() {
        for (rings, segments) in [(14, 28), (4, 9)] {
            let arm = capsule_arm(2.0, 0.22, 2, rings, segments).unwrap();
            let volume = capsule_arm_volume(&arm, segments).unwrap();
            let report = volume.validate();
            assert!(report.inverted_elements.is_empty() && report.degenerate_elements.is_empty());
            assert!(report.unreferenced_vertices.is_empty());
            // The tets fill the skin: their volume is the one the skin encloses.
            let tets: f64 = volume.signed_volumes().iter().sum();
            let skin: f64 = (0..arm.mesh.triangle_count())
                .map(|t| {
                    let [a, b, c] = arm.mesh.corners(t);
                    a.dot(b.cross(c)) / 6.0
                })
                .sum();
            assert!((tets - skin).abs() < 1e-9 * skin, "{tets} vs {skin}");
            // Conforming: every interior face is shared by exactly two tets, so the
            // boundary faces are the skin's triangles.
            assert_eq!(volume.boundary_triangles().len(), arm.mesh.triangle_count());
            // The skin keeps its indices; the axis vertices follow, on the x axis.
            let n = arm.mesh.vertex_count();
            assert_eq!(&volume.positions()[..n], arm.mesh.positions());
            assert!(
                volume.positions()[n..]
                    .iter()
                    .all(|p| p.y == 0.0 && p.z == 0.0)
            );
            assert!(capsule_arm_volume(&arm, segments + 1).is_err());
        }
        let arm = capsule_arm(2.0, 0.22, 2, 4, 8).unwrap();
        assert!(capsule_arm_volume(&arm, 2).is_err());
    }

    /// The box is closed, outward, of its volume, and is the boundary of a one-cell
    /// `tet_box` (the same diagonals).
    #[test]
    fn box_surfaces_are_closed_outward_and_conform_to_tet_box() {
        let size = DVec3::new(2.0, 1.0, 0.5);
        let b = box_surface(DVec3::ZERO, size).unwrap();
        closed_and_outward(&b);
        let volume: f64 = (0..b.triangle_count())
            .map(|t| {
                let [p, q, r] = b.corners(t);
                p.dot(q.cross(r)) / 6.0
            })
            .sum();
        assert!((volume - 1.0).abs() < 1e-12);
        let tets = tet_box(size, [1, 1, 1]).unwrap();
        let key = |t: [u32; 3], pos: &[DVec3]| {
            let mut c: Vec<[i64; 3]> = t
                .iter()
                .map(|&i| (pos[i as usize] * 4.0).round().as_i64vec3().to_array())
                .collect();
            c.sort();
            c
        };
        let mut ours: Vec<_> = b
            .triangles()
            .iter()
            .map(|&t| key(t, b.positions()))
            .collect();
        let mut theirs: Vec<_> = tets
            .boundary_triangles()
            .iter()
            .map(|&t| key(t, tets.positions()))
            .collect();
        ours.sort();
        theirs.sort();
        assert_eq!(ours, theirs);
        assert!(box_surface(DVec3::ONE, DVec3::ONE).is_err());
        assert!(box_surface(DVec3::ZERO, DVec3::new(1.0, f64::NAN, 1.0)).is_err());
    }

    /// An L prism is closed, outward and of the L's area times its height.
    #[test]
    fn polygon_prisms_are_closed_and_outward() {
        let l = [
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (1.0, 1.0),
            (1.0, 2.0),
            (0.0, 2.0),
        ];
        let prism = polygon_prism(&l, (0.5, 0.5), 0.5).unwrap();
        assert_eq!(prism.vertex_count(), 14);
        let volume: f64 = (0..prism.triangle_count())
            .map(|t| {
                let [a, b, c] = prism.corners(t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum();
        assert!((volume - 1.5).abs() < 1e-12, "{volume}");
        assert_eq!(mesh_components(&prism).1, 1);
        assert!(polygon_prism(&l[..2], (0.5, 0.5), 0.5).is_err());
        assert!(polygon_prism(&l, (0.5, 0.5), 0.0).is_err());
        assert!(polygon_prism(&l, (f64::NAN, 0.5), 1.0).is_err());
    }

    #[test]
    fn grid_layout_matches_cloth_convention() {
        let g = grid(4, 3, 3.0, 2.0).unwrap();
        assert_eq!(g.vertex_count(), 12);
        assert_eq!(g.positions()[0], DVec3::ZERO);
        assert_eq!(g.positions()[3], DVec3::new(3.0, 0.0, 0.0));
        assert_eq!(g.positions()[11], DVec3::new(3.0, -2.0, 0.0));
        for n in g.face_normals() {
            assert!((n - DVec3::Z).length() < 1e-12);
        }
        assert!((g.area() - 6.0).abs() < 1e-12);
        assert!(grid(1, 3, 1.0, 1.0).is_err());
    }

    #[test]
    fn tet_box_is_conforming_and_positive() {
        let t = tet_box(DVec3::new(2.0, 1.0, 1.0), [4, 2, 3]).unwrap();
        assert_eq!(t.tet_count(), 6 * 24);
        let report = t.validate();
        assert!(report.is_clean(), "{:?}", report.warnings());
        let volume: f64 = t.signed_volumes().iter().sum();
        assert!((volume - 2.0).abs() < 1e-12);
        // A conforming mesh's boundary is exactly the box surface: 2 triangles per face cell.
        assert_eq!(
            t.boundary_triangles().len(),
            2 * 2 * (4 * 2 + 2 * 3 + 4 * 3)
        );
        let b = tet_beam(10.0, 1.0, 1.0, 20).unwrap();
        assert_eq!(b.tet_count(), 6 * 20 * 2 * 2);
    }
}

/// A jointed mannequin: a humanoid skeleton with the CMU motion-capture joint names
/// (`Hips`, `Spine`, `Spine1`, `Neck`, `Head`, `LeftShoulder`, `LeftArm`, `LeftForeArm`,
/// `LeftHand`, `LeftUpLeg`, `LeftLeg`, `LeftFoot`, `LeftToeBase` and the right side), and a
/// body of rigid segments, one capped cylinder per bone and a ball for the head, each
/// vertex moving with one joint. It stands on `y = 0`, `+Y` up, facing `+Z` (its left on
/// `+X`), in a T-pose, 1.75 m tall; every joint's rest rotation is the identity.
#[derive(Clone, Debug)]
pub struct Mannequin {
    /// The joints (root `Hips`).
    pub skeleton: crate::skeleton::Skeleton,
    /// The body at the rest pose (world coordinates).
    pub mesh: TriMesh,
    /// The joint every vertex follows.
    pub joint_of_vertex: Vec<u32>,
}

/// The mannequin of [`Mannequin`].
pub fn mannequin() -> Result<Mannequin> {
    use crate::transform::Transform;
    let mut names: Vec<String> = Vec::new();
    let mut parents: Vec<Option<usize>> = Vec::new();
    let mut offsets: Vec<DVec3> = Vec::new();
    let mut add = |name: &str, parent: Option<usize>, offset: DVec3| {
        names.push(name.to_owned());
        parents.push(parent);
        offsets.push(offset);
        names.len() - 1
    };
    let v = DVec3::new;
    let hips = add("Hips", None, v(0.0, 0.95, 0.0));
    let spine = add("Spine", Some(hips), v(0.0, 0.12, 0.0));
    let chest = add("Spine1", Some(spine), v(0.0, 0.2, 0.0));
    let neck = add("Neck", Some(chest), v(0.0, 0.2, 0.0));
    let head = add("Head", Some(neck), v(0.0, 0.1, 0.0));
    // (joint, end of its segment relative to it, radius): the body's segments.
    let mut segments: Vec<(usize, DVec3, f64)> = vec![
        (hips, v(0.0, 0.12, 0.0), 0.13),
        (spine, v(0.0, 0.2, 0.0), 0.14),
        (chest, v(0.0, 0.2, 0.0), 0.15),
        (neck, v(0.0, 0.1, 0.0), 0.05),
    ];
    for (side, x) in [("Left", 1.0), ("Right", -1.0)] {
        let shoulder = add(
            &format!("{side}Shoulder"),
            Some(chest),
            v(0.04 * x, 0.15, 0.0),
        );
        let arm = add(&format!("{side}Arm"), Some(shoulder), v(0.14 * x, 0.0, 0.0));
        let forearm = add(&format!("{side}ForeArm"), Some(arm), v(0.28 * x, 0.0, 0.0));
        let hand = add(&format!("{side}Hand"), Some(forearm), v(0.26 * x, 0.0, 0.0));
        let up_leg = add(&format!("{side}UpLeg"), Some(hips), v(0.1 * x, -0.05, 0.0));
        let leg = add(&format!("{side}Leg"), Some(up_leg), v(0.0, -0.42, 0.0));
        let foot = add(&format!("{side}Foot"), Some(leg), v(0.0, -0.41, 0.0));
        let toe = add(&format!("{side}ToeBase"), Some(foot), v(0.0, -0.05, 0.13));
        segments.extend([
            (shoulder, v(0.14 * x, 0.0, 0.0), 0.055),
            (arm, v(0.28 * x, 0.0, 0.0), 0.045),
            (forearm, v(0.26 * x, 0.0, 0.0), 0.038),
            (hand, v(0.1 * x, 0.0, 0.0), 0.035),
            (up_leg, v(0.0, -0.42, 0.0), 0.075),
            (leg, v(0.0, -0.41, 0.0), 0.055),
            (foot, v(0.0, -0.04, 0.13), 0.04),
            (toe, v(0.0, 0.0, 0.06), 0.035),
        ]);
    }
    let rest: Vec<Transform> = offsets
        .iter()
        .map(|o| Transform::from_translation(o.as_vec3()))
        .collect();
    let skeleton = crate::skeleton::Skeleton::new(names, parents, rest)?;
    let world = skeleton.rest_world();
    let at = |j: usize| world[j].w_axis.truncate().as_dvec3();
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut joint_of_vertex = Vec::new();
    let mut push = |part: TriMesh, place: &dyn Fn(DVec3) -> DVec3, joint: usize| {
        let first = positions.len() as u32;
        positions.extend(part.positions().iter().map(|&p| place(p)));
        triangles.extend(part.triangles().iter().map(|t| t.map(|i| i + first)));
        joint_of_vertex.extend(std::iter::repeat_n(joint as u32, part.vertex_count()));
    };
    for &(joint, end, radius) in &segments {
        let length = end.length();
        let part = cylinder(radius, length, 16, 2, true)?;
        let rotation = glam::DQuat::from_rotation_arc(DVec3::Y, end / length);
        let origin = at(joint);
        push(part, &|p| origin + rotation * p, joint);
    }
    let ball = uv_sphere(0.11, 16, 10)?;
    let centre = at(head) + v(0.0, 0.1, 0.0);
    push(ball, &|p| centre + p, head);
    Ok(Mannequin {
        skeleton,
        mesh: TriMesh::new(positions, triangles)?,
        joint_of_vertex,
    })
}
