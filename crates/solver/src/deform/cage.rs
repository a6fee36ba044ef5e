//! Cage deformation with mean value coordinates (Ju, Schaefer and Warren 2005, "Mean
//! value coordinates for closed triangular meshes").
//!
//! For a point `x` and a closed, consistently oriented triangle cage with vertices `p_j`,
//! the (unnormalized) mean value weights come from projecting every cage triangle onto
//! the unit sphere around `x`. With `a_i = p_i - x` for the corners of a triangle `T`,
//!
//! - `k_i = a_{i+1} x a_{i+2}` (the normal of the wedge face opposite corner `i`) and
//!   `theta_i = atan2(|k_i|, a_{i+1} . a_{i+2})` (the arc length of that spherical edge),
//! - `m_T = (1/2) sum_i theta_i k_i / |k_i|`, the integral of the unit normal over the
//!   spherical triangle (divergence theorem on the wedge, Ju et al. eq. 5-6; its sign
//!   follows the orientation of `T` as seen from `x`),
//! - `m_T = sum_i lambda_i u_i` with `u_i = a_i / |a_i|`, solved by Cramer's rule; the
//!   weight of corner `i` is `lambda_i / |a_i| = (m_T . k_i) / det(a_1, a_2, a_3)`,
//!
//! summed over triangles, `w_j = sum_{T ni j} (m_T . k_j) / det_T`, and normalized,
//! `phi_j = w_j / sum_l w_l`. Since `sum_T m_T` is the integral of the unit normal over
//! the whole sphere (zero for a closed cage), `sum_j w_j (p_j - x) = 0`: the coordinates
//! reproduce linear functions, `sum_j phi_j p_j = x`, inside and outside the cage. The
//! determinant is evaluated as `a_1 . N_T` with `N_T = (p_2 - p_1) x (p_3 - p_1)` taken
//! from the cage alone, so it is as accurate as the distance from `x` to the plane of `T`.
//!
//! Special cases (the paper's): a point within `1e-14` (relative to the cage's diagonal)
//! of a cage vertex gets that vertex's unit weight; a point within `1e-14` of a cage
//! triangle gets the linear (barycentric) weights of its closest point on that triangle,
//! which covers points on edges; a triangle whose plane contains `x` up to
//! `sin(elevation) <= 1e-14` (seen from the nearest corner) while `x` is off the
//! triangle contributes nothing (its contribution vanishes linearly in that limit).
//!
//! Accuracy: the weights of triangles that `x` approaches grow like the inverse distance,
//! but the rounding error of the shared determinant scales all three alike, so the
//! normalized coordinates stay accurate. Measured on a cube cage (tests), linear
//! reproduction is within `1e-15` for points from `1e-2` down to `1e-13` from a face, an
//! edge, a vertex or the plane of a face; snapped points are off by at most their
//! distance to the cage (`1e-14` of the diagonal). Far outside the cage the round-off
//! grows like `eps (R / r)^3 r` at distance `R` from a cage of size `r` (the coordinates
//! extrapolate and the front and back faces nearly cancel): measured about `1e-12`,
//! `1e-9` and `1e-6` at 10, 100 and 1000 cage diagonals.
//!
//! [`MeanValueCage`] computes the dense `points x cage vertices` weight matrix once (in
//! parallel) and deforms with one matrix product per frame, without allocating.
//!
//! Harmonic coordinates (Joshi et al. 2007), which stay non-negative in concave cages
//! where mean value coordinates do not, are [`HarmonicCage`] (module
//! [`super::harmonic_cage`]). Both implement [`CageCoordinates`], and [`CageDeformer`]
//! holds either, built from a [`CageCoordinateKind`], so callers switch between them.

use glam::DVec3;
use rayon::prelude::*;
use sinew_geometry::{Aabb, TriMesh};

use crate::error::{Error, Result};

pub use super::harmonic_cage::{
    HarmonicCage, HarmonicCageGrid, HarmonicCageOptions, HarmonicCageTets,
};

/// Snap distance to cage vertices and triangles, relative to the cage's diagonal.
const SNAP: f64 = 1e-14;
/// `sin(elevation)` under which an off-triangle point counts as in the triangle's plane.
const PLANE: f64 = 1e-14;

/// A validated cage with what every point's evaluation shares: per-triangle normals
/// `N = (p2-p1) x (p3-p1)` and their lengths, the undirected edges, and for every
/// triangle corner the edge opposite it with the sign that orients it
/// `p_{i+1} -> p_{i+2}` (each edge's wedge terms are computed once per point and used
/// by both of its triangles).
struct Cage<'a> {
    positions: &'a [DVec3],
    triangles: &'a [[u32; 3]],
    normals: Vec<(DVec3, f64)>,
    /// `[low, high]` vertex pairs.
    edges: Vec<[usize; 2]>,
    /// Per triangle corner: (edge index, +1 if the edge runs low -> high as
    /// `p_{i+1} -> p_{i+2}`, else -1).
    corner_edges: Vec<[(usize, f64); 3]>,
    snap: f64,
}

/// Per point and edge `(a, b)`: `k = (p_a - x) x (p_b - x)` and `q = theta k / (2 |k|)`,
/// the edge's term of the wedge integral `m_T`.
#[derive(Clone, Copy, Default)]
struct EdgeTerms {
    k: DVec3,
    q: DVec3,
}

/// Per-thread scratch of one evaluation.
struct Scratch {
    offsets: Vec<(DVec3, f64)>,
    edges: Vec<EdgeTerms>,
}

/// Checks that `cage` is a closed, consistently oriented triangle mesh without degenerate
/// triangles: every directed edge `(a, b)` of a triangle is matched by exactly one
/// `(b, a)` of another, every vertex is used, and no triangle has an area below
/// `1e-14` times its longest squared edge, and no two triangles crossing each other
/// (a self-intersecting cage: the error names the first pair).
pub fn validate_cage(cage: &TriMesh) -> Result<()> {
    cage.check_finite()?;
    if cage.triangle_count() < 4 {
        return Err(Error::invalid_parameter(
            "cage",
            format!(
                "a closed cage needs at least 4 triangles, got {}",
                cage.triangle_count()
            ),
        ));
    }
    let degenerate = sinew_geometry::operators::degenerate_triangles(cage)?;
    if let Some(t) = degenerate.iter().position(|&d| d) {
        return Err(Error::invalid_parameter(
            "cage",
            format!("triangle {t} is degenerate (zero area)"),
        ));
    }
    let mut directed: Vec<(u32, u32)> = cage
        .triangles()
        .iter()
        .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
        .collect();
    directed.sort_unstable();
    if let Some(w) = directed.windows(2).find(|w| w[0] == w[1]) {
        return Err(Error::invalid_parameter(
            "cage",
            format!(
                "directed edge ({}, {}) is used by two triangles: the cage is not consistently oriented or not manifold",
                w[0].0, w[0].1
            ),
        ));
    }
    for &(a, b) in &directed {
        if directed.binary_search(&(b, a)).is_err() {
            return Err(Error::invalid_parameter(
                "cage",
                format!(
                    "edge ({a}, {b}) has no oppositely oriented twin: the cage is not closed (or not consistently oriented)"
                ),
            ));
        }
    }
    let mut used = vec![false; cage.vertex_count()];
    for t in cage.triangles() {
        for &v in t {
            used[v as usize] = true;
        }
    }
    if let Some(v) = used.iter().position(|&u| !u) {
        return Err(Error::invalid_parameter(
            "cage",
            format!("vertex {v} is used by no triangle"),
        ));
    }
    if let Some((a, b)) = self_intersection(cage) {
        return Err(Error::invalid_parameter(
            "cage",
            format!("triangles {a} and {b} intersect: the cage is self-intersecting"),
        ));
    }
    Ok(())
}

/// `(b - a) x (c - a) . (d - a)`: six times the signed volume of the tetrahedron `abcd`.
fn orient(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    (b - a).cross(c - a).dot(d - a)
}

/// Whether segment `pq` crosses the interior of triangle `t` properly: `p` and `q`
/// strictly on opposite sides of its plane, and the segment's line strictly inside its
/// three edges (touching contacts do not count).
fn segment_crosses_triangle(p: DVec3, q: DVec3, t: [DVec3; 3]) -> bool {
    let sp = orient(t[0], t[1], t[2], p);
    let sq = orient(t[0], t[1], t[2], q);
    if !(sp > 0.0 && sq < 0.0 || sp < 0.0 && sq > 0.0) {
        return false;
    }
    let e0 = orient(p, q, t[0], t[1]);
    let e1 = orient(p, q, t[1], t[2]);
    let e2 = orient(p, q, t[2], t[0]);
    e0 > 0.0 && e1 > 0.0 && e2 > 0.0 || e0 < 0.0 && e1 < 0.0 && e2 < 0.0
}

/// The first pair of cage triangles (by index) that cross each other, if any: two
/// triangles without a shared vertex cross when an edge of one crosses the other; two
/// with one shared vertex `v`, when the edge opposite `v` in one crosses the other (their
/// intersection is then more than `v`). Triangles sharing an edge are neighbours of a
/// closed manifold cage and are not tested; nor are coplanar overlaps. Candidate pairs
/// come from a sweep over the triangles' bounding boxes along x.
fn self_intersection(cage: &TriMesh) -> Option<(usize, usize)> {
    let p = cage.positions();
    let tris = cage.triangles();
    let boxes: Vec<(DVec3, DVec3)> = tris
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| p[i as usize]);
            (a.min(b).min(c), a.max(b).max(c))
        })
        .collect();
    let mut order: Vec<usize> = (0..tris.len()).collect();
    order.sort_unstable_by(|&a, &b| boxes[a].0.x.total_cmp(&boxes[b].0.x));
    let mut found: Option<(usize, usize)> = None;
    for (rank, &i) in order.iter().enumerate() {
        for &j in &order[rank + 1..] {
            if boxes[j].0.x > boxes[i].1.x {
                break;
            }
            let (lo_i, hi_i) = boxes[i];
            let (lo_j, hi_j) = boxes[j];
            if lo_i.cmpgt(hi_j).any() || lo_j.cmpgt(hi_i).any() {
                continue;
            }
            let (ti, tj) = (tris[i], tris[j]);
            let shared: Vec<u32> = ti.iter().copied().filter(|v| tj.contains(v)).collect();
            let (pi, pj) = (ti.map(|v| p[v as usize]), tj.map(|v| p[v as usize]));
            let crossing = match shared.len() {
                0 => (0..3).any(|k| {
                    segment_crosses_triangle(pi[k], pi[(k + 1) % 3], pj)
                        || segment_crosses_triangle(pj[k], pj[(k + 1) % 3], pi)
                }),
                1 => {
                    let opposite = |t: [u32; 3], q: [DVec3; 3]| {
                        let k = t.iter().position(|&v| v == shared[0]).unwrap_or(0);
                        (q[(k + 1) % 3], q[(k + 2) % 3])
                    };
                    let (a, b) = opposite(ti, pi);
                    let (c, d) = opposite(tj, pj);
                    segment_crosses_triangle(a, b, pj) || segment_crosses_triangle(c, d, pi)
                }
                _ => false,
            };
            if crossing {
                let pair = (i.min(j), i.max(j));
                if found.is_none_or(|f| pair < f) {
                    found = Some(pair);
                }
            }
        }
    }
    found
}

impl<'a> Cage<'a> {
    fn new(cage: &'a TriMesh) -> Result<Self> {
        validate_cage(cage)?;
        let positions = cage.positions();
        let normals = cage
            .triangles()
            .iter()
            .map(|t| {
                let [p1, p2, p3] = t.map(|i| positions[i as usize]);
                let n = (p2 - p1).cross(p3 - p1);
                (n, n.length())
            })
            .collect();
        let mut edges: Vec<[usize; 2]> = cage
            .triangles()
            .iter()
            .flat_map(|t| {
                let v = t.map(|i| i as usize);
                [0, 1, 2].map(|k| [v[k].min(v[(k + 1) % 3]), v[k].max(v[(k + 1) % 3])])
            })
            .collect();
        edges.sort_unstable();
        edges.dedup();
        let corner_edges = cage
            .triangles()
            .iter()
            .map(|t| {
                std::array::from_fn(|i| {
                    let (from, to) = (t[(i + 1) % 3] as usize, t[(i + 2) % 3] as usize);
                    let key = [from.min(to), from.max(to)];
                    let e = edges
                        .binary_search(&key)
                        .expect("internal invariant: every triangle side is an edge");
                    (e, if from < to { 1.0 } else { -1.0 })
                })
            })
            .collect();
        let diagonal = Aabb::from_points(positions).map_or(0.0, |b| b.diagonal());
        Ok(Cage {
            positions,
            triangles: cage.triangles(),
            normals,
            edges,
            corner_edges,
            snap: SNAP * diagonal,
        })
    }

    fn scratch(&self) -> Scratch {
        Scratch {
            offsets: vec![(DVec3::ZERO, 0.0); self.positions.len()],
            edges: vec![EdgeTerms::default(); self.edges.len()],
        }
    }

    /// The normalized coordinates of `x` into `out` (one per cage vertex). `false` if
    /// the weights sum to zero.
    fn coordinates(&self, x: DVec3, scratch: &mut Scratch, out: &mut [f64]) -> bool {
        let offsets = &mut scratch.offsets;
        for (o, &p) in offsets.iter_mut().zip(self.positions) {
            let a = p - x;
            *o = (a, a.length());
        }
        out.fill(0.0);
        if let Some(j) = offsets.iter().position(|o| o.1 <= self.snap) {
            out[j] = 1.0;
            return true;
        }
        for (terms, &[a, b]) in scratch.edges.iter_mut().zip(&self.edges) {
            let (a, b) = (offsets[a].0, offsets[b].0);
            let k = a.cross(b);
            let s = k.length();
            let q = if s > 0.0 {
                (0.5 * s.atan2(a.dot(b)) / s) * k
            } else {
                DVec3::ZERO // x on the edge's line: snapped above when on the edge
            };
            *terms = EdgeTerms { k, q };
        }
        for ((tri, &(normal, normal_length)), corners) in self
            .triangles
            .iter()
            .zip(&self.normals)
            .zip(&self.corner_edges)
        {
            let v = tri.map(|i| i as usize);
            let det = offsets[v[0]].0.dot(normal);
            let plane_distance = det.abs() / normal_length;
            if plane_distance <= self.snap {
                let (closest, barycentric) = closest_on_triangle(x, v.map(|i| self.positions[i]));
                if (closest - x).length() <= self.snap {
                    out.fill(0.0);
                    for k in 0..3 {
                        out[v[k]] = barycentric[k];
                    }
                    return true;
                }
            }
            let nearest = offsets[v[0]].1.min(offsets[v[1]].1).min(offsets[v[2]].1);
            if plane_distance <= PLANE * nearest {
                continue; // x in the triangle's plane, off the triangle
            }
            let mut m = DVec3::ZERO;
            for &(e, sign) in corners {
                m += sign * scratch.edges[e].q;
            }
            for (i, &(e, sign)) in corners.iter().enumerate() {
                out[v[i]] += sign * m.dot(scratch.edges[e].k) / det;
            }
        }
        let total: f64 = out.iter().sum();
        if !(total.is_finite() && total != 0.0) {
            return false;
        }
        for w in out.iter_mut() {
            *w /= total;
        }
        true
    }
}

/// The closest point to `x` on triangle `p` and its barycentric coordinates (all
/// non-negative, summing to one). Degenerate triangles are excluded by the cage check.
pub(crate) fn closest_on_triangle(x: DVec3, p: [DVec3; 3]) -> (DVec3, [f64; 3]) {
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    let nn = n.length_squared();
    // Barycentric coordinates of the projection: signed sub-areas over the area.
    let b: [f64; 3] =
        std::array::from_fn(|i| (p[(i + 1) % 3] - x).cross(p[(i + 2) % 3] - x).dot(n) / nn);
    if b.iter().all(|&l| l >= 0.0) {
        let total = b[0] + b[1] + b[2];
        let b = b.map(|l| l / total);
        return (b[0] * p[0] + b[1] * p[1] + b[2] * p[2], b);
    }
    // Outside: the closest point lies on one of the three edges.
    let mut best = (f64::INFINITY, DVec3::ZERO, [0.0; 3]);
    for i in 0..3 {
        let (s, e) = ((i + 1) % 3, (i + 2) % 3);
        let edge = p[e] - p[s];
        let t = ((x - p[s]).dot(edge) / edge.length_squared()).clamp(0.0, 1.0);
        let q = p[s] + t * edge;
        let dist = (q - x).length_squared();
        if dist < best.0 {
            let mut bary = [0.0; 3];
            bary[s] = 1.0 - t;
            bary[e] = t;
            best = (dist, q, bary);
        }
    }
    (best.1, best.2)
}

/// Mean value coordinates of a set of points with respect to a cage, precomputed; deforms
/// the points for any new cage vertex positions. See the module documentation.
#[derive(Clone, Debug)]
pub struct MeanValueCage {
    cage_vertices: usize,
    points: usize,
    /// Row-major `points x cage_vertices`.
    weights: Vec<f64>,
}

impl MeanValueCage {
    /// Validates the cage ([`validate_cage`]) and computes the coordinates of every point
    /// (in parallel). Fails on a non-finite point ([`Error::NonFinite`]) and on a point
    /// whose weights sum to zero.
    pub fn new(cage: &TriMesh, points: &[DVec3]) -> Result<Self> {
        let prepared = Cage::new(cage)?;
        if let Some(index) = points.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "points",
                index,
            });
        }
        let nc = cage.vertex_count();
        let mut weights = vec![0.0; points.len() * nc];
        let failed = weights
            .par_chunks_mut(nc)
            .zip(points.par_iter())
            .enumerate()
            .map_init(
                || prepared.scratch(),
                |scratch, (i, (row, &x))| {
                    if prepared.coordinates(x, scratch, row) {
                        usize::MAX
                    } else {
                        i
                    }
                },
            )
            .min()
            .unwrap_or(usize::MAX);
        if failed != usize::MAX {
            return Err(Error::invalid_parameter(
                "points",
                format!("the mean value weights of point {failed} sum to zero"),
            ));
        }
        Ok(MeanValueCage {
            cage_vertices: nc,
            points: points.len(),
            weights,
        })
    }

    /// Number of points.
    pub fn point_count(&self) -> usize {
        self.points
    }

    /// Number of cage vertices.
    pub fn cage_vertex_count(&self) -> usize {
        self.cage_vertices
    }

    /// All coordinates, row-major `point_count() x cage_vertex_count()`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The coordinates of point `i` (one per cage vertex, summing to one); `None` out of
    /// range.
    pub fn point_weights(&self, i: usize) -> Option<&[f64]> {
        (i < self.points)
            .then(|| &self.weights[i * self.cage_vertices..(i + 1) * self.cage_vertices])
    }

    /// `out_i = sum_j phi_ij c_j` for new cage vertex positions `c`. Allocation-free.
    pub fn deform(&self, cage_positions: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        if cage_positions.len() != self.cage_vertices {
            return Err(Error::DimensionMismatch {
                what: "cage positions",
                expected: self.cage_vertices,
                got: cage_positions.len(),
            });
        }
        if out.len() != self.points {
            return Err(Error::DimensionMismatch {
                what: "deformed points output",
                expected: self.points,
                got: out.len(),
            });
        }
        if let Some(index) = cage_positions.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "cage positions",
                index,
            });
        }
        if self.cage_vertices == 0 {
            return Ok(());
        }
        out.par_iter_mut()
            .zip(self.weights.par_chunks(self.cage_vertices))
            .for_each(|(o, row)| {
                *o = row
                    .iter()
                    .zip(cage_positions)
                    .fold(DVec3::ZERO, |s, (&w, &c)| s + w * c);
            });
        Ok(())
    }
}

/// What every cage deformer offers: coordinates `w_ij` of points `x_i` with respect to
/// the cage vertices `c_j`, and the deformation `x'_i = sum_j w_ij c'_j`. Implemented by
/// [`MeanValueCage`], [`HarmonicCage`] and [`CageDeformer`].
pub trait CageCoordinates {
    /// Number of points.
    fn point_count(&self) -> usize;
    /// Number of cage vertices.
    fn cage_vertex_count(&self) -> usize;
    /// Point `i`'s coordinates as a dense row of `cage_vertex_count()` values. Fails for
    /// `i` out of range or a wrongly sized `out`.
    fn point_weights_into(&self, i: usize, out: &mut [f64]) -> Result<()>;
    /// The least coordinate of point `i` (negative where the coordinates are not
    /// positive); `None` out of range.
    fn point_min_weight(&self, i: usize) -> Option<f64>;
    /// `out_i = sum_j w_ij c_j` for new cage vertex positions `c`. Allocation-free.
    fn deform(&self, cage_positions: &[DVec3], out: &mut [DVec3]) -> Result<()>;

    /// The least coordinate over all points and the point that has it; `None` without
    /// points.
    fn min_weight(&self) -> Option<(usize, f64)> {
        (0..self.point_count())
            .filter_map(|i| self.point_min_weight(i).map(|w| (i, w)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

impl CageCoordinates for MeanValueCage {
    fn point_count(&self) -> usize {
        self.points
    }

    fn cage_vertex_count(&self) -> usize {
        self.cage_vertices
    }

    fn point_weights_into(&self, i: usize, out: &mut [f64]) -> Result<()> {
        let row = self.point_weights(i).ok_or_else(|| {
            Error::invalid_parameter(
                "point",
                format!(
                    "point {i} is out of range: there are {} points",
                    self.points
                ),
            )
        })?;
        if out.len() != row.len() {
            return Err(Error::DimensionMismatch {
                what: "point weights output",
                expected: row.len(),
                got: out.len(),
            });
        }
        out.copy_from_slice(row);
        Ok(())
    }

    fn point_min_weight(&self, i: usize) -> Option<f64> {
        self.point_weights(i)
            .map(|row| row.iter().copied().fold(f64::INFINITY, f64::min))
    }

    fn deform(&self, cage_positions: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        MeanValueCage::deform(self, cage_positions, out)
    }
}

impl CageCoordinates for HarmonicCage {
    fn point_count(&self) -> usize {
        HarmonicCage::point_count(self)
    }

    fn cage_vertex_count(&self) -> usize {
        HarmonicCage::cage_vertex_count(self)
    }

    fn point_weights_into(&self, i: usize, out: &mut [f64]) -> Result<()> {
        HarmonicCage::point_weights_into(self, i, out)
    }

    fn point_min_weight(&self, i: usize) -> Option<f64> {
        // Dropped coordinates are zero.
        self.point_entries(i).map(|(columns, values)| {
            let kept = values.iter().copied().fold(f64::INFINITY, f64::min);
            if columns.len() < self.cage_vertex_count() {
                kept.min(0.0)
            } else {
                kept
            }
        })
    }

    fn deform(&self, cage_positions: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        HarmonicCage::deform(self, cage_positions, out)
    }
}

/// Which cage coordinates a [`CageDeformer`] computes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CageCoordinateKind {
    /// Mean value coordinates (Ju, Schaefer and Warren 2005): closed form, dense, exact
    /// linear precision, inside and outside the cage; negative in concave cages.
    MeanValue,
    /// Harmonic coordinates (Joshi et al. 2007) on a grid: non-negative, local, linear
    /// precision to the grid's accuracy, inside the cage only.
    Harmonic(HarmonicCageOptions),
}

/// A cage deformer of either kind, for callers that switch between them (the app, the
/// command line).
#[derive(Clone, Debug)]
pub enum CageDeformer {
    /// Mean value coordinates.
    MeanValue(MeanValueCage),
    /// Harmonic coordinates.
    Harmonic(HarmonicCage),
}

impl CageDeformer {
    /// Computes the coordinates of `points` with respect to `cage` ([`MeanValueCage::new`]
    /// or [`HarmonicCage::new`], with their errors).
    pub fn new(kind: &CageCoordinateKind, cage: &TriMesh, points: &[DVec3]) -> Result<Self> {
        Ok(match kind {
            CageCoordinateKind::MeanValue => {
                CageDeformer::MeanValue(MeanValueCage::new(cage, points)?)
            }
            CageCoordinateKind::Harmonic(options) => {
                CageDeformer::Harmonic(HarmonicCage::new(cage, points, options)?)
            }
        })
    }

    fn inner(&self) -> &dyn CageCoordinates {
        match self {
            CageDeformer::MeanValue(c) => c,
            CageDeformer::Harmonic(c) => c,
        }
    }
}

impl CageCoordinates for CageDeformer {
    fn point_count(&self) -> usize {
        self.inner().point_count()
    }

    fn cage_vertex_count(&self) -> usize {
        self.inner().cage_vertex_count()
    }

    fn point_weights_into(&self, i: usize, out: &mut [f64]) -> Result<()> {
        self.inner().point_weights_into(i, out)
    }

    fn point_min_weight(&self, i: usize) -> Option<f64> {
        self.inner().point_min_weight(i)
    }

    fn deform(&self, cage_positions: &[DVec3], out: &mut [DVec3]) -> Result<()> {
        self.inner().deform(cage_positions, out)
    }
}
