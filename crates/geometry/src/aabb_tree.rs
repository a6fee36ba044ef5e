//! An axis-aligned bounding box tree (a bounding volume hierarchy of boxes) over a
//! triangle mesh, for segment and ray queries (visibility tests of automatic skin weights,
//! picking). Named for what it is: in Sinew `bvh` is the Biovision motion format
//! ([`crate::io::bvh`]).
//!
//! Built top-down: each node's triangles are split at the median of their centroids
//! along the longest axis of the centroid bounds, down to `LEAF_SIZE` (4) triangles per
//! leaf; nodes are stored depth-first with the left child next to its parent. A segment
//! query walks the tree with the slab test against each box and runs the
//! Moller-Trumbore ray-triangle test (Moller and Trumbore 1997) in the leaves.

use glam::DVec3;

/// Triangles per leaf at most.
pub(crate) const LEAF_SIZE: usize = 4;

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// Leaf: first triangle in `order`; inner node: index of the right child.
    index: u32,
    /// Leaf: number of triangles; inner node: 0.
    count: u32,
}

/// An axis-aligned bounding box tree of triangles (see the module documentation).
#[derive(Clone, Debug)]
pub struct TriangleAabbTree {
    corners: Vec<[DVec3; 3]>,
    vertices: Vec<[u32; 3]>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

fn bounds(points: impl Iterator<Item = DVec3>) -> (DVec3, DVec3) {
    points.fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(p), hi.max(p)),
    )
}

impl TriangleAabbTree {
    /// Builds the hierarchy over `triangles` of `positions` (indices are not checked
    /// here beyond being in range: out-of-range triangles are left out).
    pub fn new(positions: &[DVec3], triangles: &[[u32; 3]]) -> Self {
        let mut corners = Vec::with_capacity(triangles.len());
        let mut vertices = Vec::with_capacity(triangles.len());
        for t in triangles {
            if let (Some(a), Some(b), Some(c)) = (
                positions.get(t[0] as usize),
                positions.get(t[1] as usize),
                positions.get(t[2] as usize),
            ) {
                corners.push([*a, *b, *c]);
                vertices.push(*t);
            }
        }
        let mut bvh = TriangleAabbTree {
            order: (0..corners.len() as u32).collect(),
            corners,
            vertices,
            nodes: Vec::new(),
        };
        if !bvh.order.is_empty() {
            let centroids: Vec<DVec3> = bvh
                .corners
                .iter()
                .map(|c| (c[0] + c[1] + c[2]) / 3.0)
                .collect();
            let n = bvh.order.len();
            bvh.build(&centroids, 0, n);
        }
        bvh
    }

    fn build(&mut self, centroids: &[DVec3], first: usize, end: usize) -> usize {
        let triangles = &self.order[first..end];
        let (lo, hi) = bounds(
            triangles
                .iter()
                .flat_map(|&t| self.corners[t as usize].into_iter()),
        );
        let me = self.nodes.len();
        self.nodes.push(Node {
            lo,
            hi,
            index: first as u32,
            count: (end - first) as u32,
        });
        if end - first <= LEAF_SIZE {
            return me;
        }
        let (clo, chi) = bounds(triangles.iter().map(|&t| centroids[t as usize]));
        let extent = chi - clo;
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        let mid = first + (end - first) / 2;
        self.order[first..end].select_nth_unstable_by(mid - first, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        self.build(centroids, first, mid);
        let right = self.build(centroids, mid, end);
        self.nodes[me].index = right as u32;
        self.nodes[me].count = 0;
        me
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.corners.len()
    }

    /// Whether the open segment from `a` to `b` (end points excluded by a relative
    /// margin `1e-9`) crosses a triangle, ignoring triangles that use vertex `skip`
    /// (the surface vertex a visibility ray starts from).
    pub fn segment_hits(&self, a: DVec3, b: DVec3, skip: Option<u32>) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let dir = b - a;
        let inv = dir.recip();
        let (t_min, t_max) = (1e-9, 1.0 - 1e-9);
        let mut stack = [0u32; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let i = stack[top] as usize;
            let node = self.nodes[i];
            // Slab test. A NaN (0 * inf, the origin on a slab plane of an axis-parallel
            // segment) fails both comparisons and keeps the box, which is conservative.
            let t0 = (node.lo - a) * inv;
            let t1 = (node.hi - a) * inv;
            let near = t0.min(t1).max_element();
            let far = t0.max(t1).min_element();
            if near.max(t_min) > far.min(t_max) {
                continue;
            }
            if node.count > 0 {
                let first = node.index as usize;
                for &t in &self.order[first..first + node.count as usize] {
                    if skip.is_some_and(|s| self.vertices[t as usize].contains(&s)) {
                        continue;
                    }
                    if let Some(s) = ray_triangle(a, dir, &self.corners[t as usize])
                        && s > t_min
                        && s < t_max
                    {
                        return true;
                    }
                }
            } else {
                // Median splits halve the triangles, so the depth (and the stack) stays
                // below log2(2^32) + 1 entries.
                stack[top] = node.index;
                stack[top + 1] = (i + 1) as u32;
                top += 2;
            }
        }
        false
    }
}

/// Moller-Trumbore: the ray parameter `s` with `origin + s dir` on the triangle, if any.
fn ray_triangle(origin: DVec3, dir: DVec3, tri: &[DVec3; 3]) -> Option<f64> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - tri[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(e2.dot(q) * inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate;

    /// Segments against an icosphere: through it hits, beside it misses, from a surface
    /// vertex to the centre is free (the vertex's own triangles are skipped), and the
    /// tree agrees with testing every triangle.
    #[test]
    fn segments_against_a_sphere() {
        let sphere = generate::icosphere(1.0, 2).unwrap();
        let bvh = TriangleAabbTree::new(sphere.positions(), sphere.triangles());
        assert_eq!(bvh.triangle_count(), sphere.triangle_count());
        assert!(bvh.segment_hits(
            DVec3::new(-2.0, 0.1, 0.05),
            DVec3::new(2.0, 0.1, 0.05),
            None
        ));
        assert!(!bvh.segment_hits(DVec3::new(-2.0, 1.5, 0.0), DVec3::new(2.0, 1.5, 0.0), None));
        for v in 0..sphere.vertex_count() {
            let p = sphere.positions()[v];
            assert!(
                !bvh.segment_hits(p, DVec3::ZERO, Some(v as u32)),
                "vertex {v}"
            );
            // Past the antipode (off the antipodal vertex) the segment leaves the far side.
            assert!(bvh.segment_hits(
                p,
                -1.5 * p + DVec3::new(0.013, 0.021, -0.017),
                Some(v as u32)
            ));
        }
        let brute = |a: DVec3, b: DVec3| {
            sphere.triangles().iter().any(|t| {
                let c = t.map(|i| sphere.positions()[i as usize]);
                ray_triangle(a, b - a, &c).is_some_and(|s| s > 1e-9 && s < 1.0 - 1e-9)
            })
        };
        let mut state = 1u64;
        let mut rnd = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        for _ in 0..300 {
            let a = DVec3::new(rnd(), rnd(), rnd());
            let b = DVec3::new(rnd(), rnd(), rnd());
            assert_eq!(bvh.segment_hits(a, b, None), brute(a, b));
        }
    }
}
