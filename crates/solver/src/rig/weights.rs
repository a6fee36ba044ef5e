//! Automatic skin weights from a mesh and its bones.
//!
//! Bones are segments from a joint to its child ([`BoneSegment`]); every method gives
//! non-negative weights that sum to 1 at each vertex, kept to the `influences` largest
//! per vertex (renormalized), as [`SkinWeights`].
//!
//! - [`inverse_distance_weights`]: `w_b ∝ 1 / d_b^p` with `d_b` the distance from the
//!   vertex to bone `b`'s segment. Cheap and smooth, but blind to the mesh: a hand's
//!   fingers pull on each other's vertices.
//! - [`bone_heat_weights`]: Baran and Popovic 2007 ("Automatic rigging and animation of
//!   3D characters"), heat equilibrium over the surface. For each bone `b` solve
//!
//!   `(-L + M H) w_b = M H p_b`,  `H_jj = c / d_j^2`,
//!
//!   with `L` the cotangent Laplacian, `M` the Voronoi mass (the paper writes
//!   `-Delta + H` with `Delta = M^-1 L`; multiplying by `M` makes the system symmetric),
//!   `d_j` the distance from vertex `j` to its nearest *visible* bone (the segment from
//!   the vertex to the bone's closest point crosses no triangle), `p_j^b = 1` when `b`
//!   is that bone (shared equally by bones within 1% of the nearest distance) and
//!   `H_jj = 0` when no bone is visible. One factorization serves every bone. Because
//!   `sum_b p_b = 1` wherever `H_jj > 0` and `L 1 = 0`, the weights sum to exactly 1
//!   before sparsification (the summed system is solved by the constant 1).

use glam::DVec3;
use sinew_geometry::TriMesh;
use sinew_geometry::aabb_tree::TriangleAabbTree;
use sinew_geometry::nalgebra_sparse::{CooMatrix, CsrMatrix};
use sinew_geometry::operators::{self, MassKind};
use sinew_geometry::topology;

use super::SkinWeights;
use crate::error::{Error, Result};
use crate::linalg::SparseCholesky;

/// A bone as the segment from its joint (`head`) to its child joint (`tail`); a bone
/// without a child may be a point (`head == tail`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneSegment {
    /// Start of the bone.
    pub head: DVec3,
    /// End of the bone.
    pub tail: DVec3,
}

impl BoneSegment {
    /// The point of the segment closest to `p`.
    pub fn closest_point(&self, p: DVec3) -> DVec3 {
        let axis = self.tail - self.head;
        let length2 = axis.length_squared();
        if length2 == 0.0 {
            return self.head;
        }
        let s = ((p - self.head).dot(axis) / length2).clamp(0.0, 1.0);
        self.head + s * axis
    }

    /// Distance from `p` to the segment.
    pub fn distance(&self, p: DVec3) -> f64 {
        (p - self.closest_point(p)).length()
    }
}

/// Options of [`inverse_distance_weights`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseDistanceOptions {
    /// The exponent `p` of `1 / d^p` (default 2; larger is more local).
    pub power: f64,
    /// Influences kept per vertex (default 4).
    pub influences: usize,
}

impl Default for InverseDistanceOptions {
    fn default() -> Self {
        InverseDistanceOptions {
            power: 2.0,
            influences: 4,
        }
    }
}

/// Options of [`bone_heat_weights`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneHeatOptions {
    /// The heat constant `c` of `H_jj = c / d_j^2` (Baran and Popovic use 1).
    pub strength: f64,
    /// Influences kept per vertex (default 4).
    pub influences: usize,
    /// Whether bones must be visible from a vertex to heat it (default true; false
    /// takes the nearest bone regardless, which is faster).
    pub visibility: bool,
}

impl Default for BoneHeatOptions {
    fn default() -> Self {
        BoneHeatOptions {
            strength: 1.0,
            influences: 4,
            visibility: true,
        }
    }
}

/// What [`bone_heat_weights`] found besides the weights.
#[derive(Clone, Debug, PartialEq)]
pub struct BoneHeatReport {
    /// Vertices from which no bone is visible (not heated; their weights come from
    /// their neighbours by diffusion).
    pub unheated: usize,
    /// Largest `|sum_b w_b - 1|` before sparsification (round-off of the solve).
    pub partition_error: f64,
}

fn check_bones(bones: &[BoneSegment], influences: usize) -> Result<()> {
    if bones.is_empty() {
        return Err(Error::invalid_parameter(
            "bones",
            "at least one bone is needed",
        ));
    }
    if let Some(b) = bones
        .iter()
        .position(|b| !b.head.is_finite() || !b.tail.is_finite())
    {
        return Err(Error::NonFinite {
            what: "bone segments",
            index: b,
        });
    }
    if influences == 0 {
        return Err(Error::invalid_parameter("influences", "must be at least 1"));
    }
    Ok(())
}

/// Keeps the `k` largest non-negative entries of each row of the dense row-major
/// `n x m` matrix, renormalized to sum to 1, as sparse weights.
pub(super) fn sparsify(n: usize, m: usize, dense: &mut [f64], k: usize) -> Result<SkinWeights> {
    let mut order: Vec<usize> = Vec::with_capacity(m);
    for row in dense.chunks_exact_mut(m) {
        row.iter_mut().for_each(|w| *w = w.max(0.0));
        order.clear();
        order.extend(0..m);
        order.sort_by(|&a, &b| row[b].total_cmp(&row[a]));
        for &drop in &order[k.min(m)..] {
            row[drop] = 0.0;
        }
        let sum: f64 = row.iter().sum();
        if sum > 0.0 {
            row.iter_mut().for_each(|w| *w /= sum);
        } else {
            // Cannot happen for heat weights (they sum to 1); keep the strongest bone.
            row[order[0]] = 1.0;
        }
    }
    SkinWeights::from_dense(n, m, dense)
}

/// Inverse-distance weights (see the module documentation). A vertex on a bone gets
/// weight 1 on it.
pub fn inverse_distance_weights(
    positions: &[DVec3],
    bones: &[BoneSegment],
    options: &InverseDistanceOptions,
) -> Result<SkinWeights> {
    check_bones(bones, options.influences)?;
    if !(options.power.is_finite() && options.power > 0.0) {
        return Err(Error::invalid_parameter(
            "power",
            format!("must be positive and finite, got {}", options.power),
        ));
    }
    if let Some(v) = positions.iter().position(|p| !p.is_finite()) {
        return Err(Error::NonFinite {
            what: "positions",
            index: v,
        });
    }
    let (n, m) = (positions.len(), bones.len());
    let mut dense = vec![0.0; n * m];
    for (p, row) in positions.iter().zip(dense.chunks_exact_mut(m)) {
        let distances: Vec<f64> = bones.iter().map(|b| b.distance(*p)).collect();
        match distances.iter().position(|&d| d == 0.0) {
            Some(on) => row[on] = 1.0,
            None => {
                for (w, d) in row.iter_mut().zip(&distances) {
                    *w = d.powf(-options.power);
                }
            }
        }
    }
    sparsify(n, m, &mut dense, options.influences)
}

/// Bone-heat weights (Baran and Popovic 2007; see the module documentation).
///
/// Errors: no bones, non-finite bones, `strength <= 0`, non-finite coordinates, or a
/// connected part of the mesh (through nonzero cotangent weights) from which no bone is
/// visible ([`Error::Unconstrained`], naming its lowest-numbered vertex).
///
/// Defects of scanned meshes: a *loose* vertex, one with no nonzero cotangent weight
/// (an unreferenced vertex, or one whose triangles are all degenerate, so of zero
/// mass), is not part of the heat system; it gets the weights of its nearest bone (bones
/// within 1% of the nearest distance share them equally), visible or not, i.e. the limit
/// of infinite heat. It does not count as unheated. Zero-area triangles carry no weight,
/// coincident vertices are separate vertices, holes and non-manifold edges need nothing
/// special, and each connected part is solved on its own.
pub fn bone_heat_weights(
    mesh: &TriMesh,
    bones: &[BoneSegment],
    options: &BoneHeatOptions,
) -> Result<(SkinWeights, BoneHeatReport)> {
    check_bones(bones, options.influences)?;
    if !(options.strength.is_finite() && options.strength > 0.0) {
        return Err(Error::invalid_parameter(
            "strength",
            format!("must be positive and finite, got {}", options.strength),
        ));
    }
    mesh.check_finite()?;
    let (n, m) = (mesh.vertex_count(), bones.len());
    let positions = mesh.positions();
    let bvh = options
        .visibility
        .then(|| TriangleAabbTree::new(positions, mesh.triangles()));
    let scale = mesh
        .bounds()
        .map_or(1.0, |b| b.diagonal())
        .max(f64::MIN_POSITIVE);

    let laplacian = operators::cotangent_laplacian(mesh)?;
    let mass = operators::mass_diagonal(mesh, MassKind::Voronoi)?;
    // Loose vertices (an empty row of L) and the parts that nonzero weights connect.
    let mut loose = vec![true; n];
    let mut coupled = Vec::new();
    for (i, j, &value) in laplacian.triplet_iter() {
        if i != j && value != 0.0 {
            loose[i] = false;
            coupled.push([i as u32, j as u32]);
        }
    }

    // Nearest visible bone(s) of every vertex: heat H_jj and the targets p_j^b.
    let mut heat = vec![0.0; n];
    let mut targets = vec![0.0; n * m];
    let mut unheated = 0;
    let mut by_distance: Vec<(f64, usize)> = Vec::with_capacity(m);
    for v in 0..n {
        let p = positions[v];
        by_distance.clear();
        by_distance.extend(bones.iter().enumerate().map(|(b, s)| (s.distance(p), b)));
        by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
        let visible = |b: usize| {
            loose[v]
                || bvh.as_ref().is_none_or(|bvh| {
                    !bvh.segment_hits(p, bones[b].closest_point(p), Some(v as u32))
                })
        };
        let Some(&(nearest, _)) = by_distance.iter().find(|&&(_, b)| visible(b)) else {
            unheated += 1;
            continue;
        };
        let ties: Vec<usize> = by_distance
            .iter()
            .filter(|&&(d, b)| d <= nearest * 1.01 + 1e-12 * scale && visible(b))
            .map(|&(_, b)| b)
            .collect();
        for &b in &ties {
            targets[v * m + b] = 1.0 / ties.len() as f64;
        }
        let d = nearest.max(1e-6 * scale);
        heat[v] = options.strength / (d * d);
    }

    // Every connected part needs a heated vertex, or its system is singular.
    let (component, parts) = topology::connected_components(n, &coupled);
    let mut heated_part = vec![false; parts];
    for v in 0..n {
        if heat[v] > 0.0 && !loose[v] {
            heated_part[component[v] as usize] = true;
        }
    }
    if let Some(v) = (0..n).find(|&v| !loose[v] && !heated_part[component[v] as usize]) {
        return Err(Error::Unconstrained { vertex: v });
    }

    // A loose vertex's row is the identity with its targets as right-hand side.
    let mut coo = CooMatrix::new(n, n);
    for (i, j, &value) in laplacian.triplet_iter() {
        if !loose[i] {
            coo.push(i, j, -value);
        }
    }
    for v in 0..n {
        coo.push(v, v, if loose[v] { 1.0 } else { mass[v] * heat[v] });
    }
    let system = CsrMatrix::from(&coo);
    let mut cholesky = SparseCholesky::new(&system)?;
    // Right-hand sides, column-major: column b is M H p_b.
    let mut rhs = vec![0.0; n * m];
    for v in 0..n {
        let scale = if loose[v] { 1.0 } else { mass[v] * heat[v] };
        for b in 0..m {
            rhs[b * n + v] = scale * targets[v * m + b];
        }
    }
    cholesky.solve_in_place(&mut rhs, m)?;
    let mut dense = vec![0.0; n * m];
    let mut partition_error = 0.0f64;
    for v in 0..n {
        let mut sum = 0.0;
        for b in 0..m {
            dense[v * m + b] = rhs[b * n + v];
            sum += rhs[b * n + v];
        }
        partition_error = partition_error.max((sum - 1.0).abs());
    }
    let weights = sparsify(n, m, &mut dense, options.influences)?;
    Ok((
        weights,
        BoneHeatReport {
            unheated,
            partition_error,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_geometry::generate;

    fn arm_bones(arm: &generate::Arm) -> Vec<BoneSegment> {
        arm.bones
            .iter()
            .map(|&[a, b]| BoneSegment {
                head: arm.joints[a],
                tail: arm.joints[b],
            })
            .collect()
    }

    /// On a two-bone arm both methods give a partition of unity that moves from the
    /// first bone to the second along the arm.
    #[test]
    fn weights_on_an_arm_are_a_monotone_partition_of_unity() {
        let arm = generate::capsule_arm(2.0, 0.2, 2, 8, 12).unwrap();
        let bones = arm_bones(&arm);
        let (heat, report) =
            bone_heat_weights(&arm.mesh, &bones, &BoneHeatOptions::default()).unwrap();
        assert!(report.partition_error < 1e-9, "{report:?}");
        assert_eq!(report.unheated, 0);
        let idw =
            inverse_distance_weights(arm.mesh.positions(), &bones, &Default::default()).unwrap();
        for weights in [&heat, &idw] {
            let mut by_x: Vec<(f64, f64)> = Vec::new();
            for (v, p) in arm.mesh.positions().iter().enumerate() {
                let (ids, ws) = weights.vertex(v).unwrap();
                assert!((ws.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                assert!(ws.iter().all(|&w| (0.0..=1.0).contains(&w)));
                let second: f64 = ids
                    .iter()
                    .zip(ws)
                    .filter(|(b, _)| **b == 1)
                    .map(|(_, w)| w)
                    .sum();
                by_x.push((p.x, second));
            }
            by_x.sort_by(|a, b| a.0.total_cmp(&b.0));
            assert!(by_x[0].1 < 0.05 && by_x.last().unwrap().1 > 0.95);
            // Monotone up to round-off between rings (same x).
            for w in by_x.windows(2) {
                assert!(w[1].1 >= w[0].1 - 1e-6, "{w:?}");
            }
        }
    }

    /// Two spheres side by side, one bone in each; the second bone sits just outside
    /// the first sphere, nearer to some of its vertices than its own bone. Bone heat
    /// with visibility binds every vertex of a sphere to its own bone; without
    /// visibility, the near side of the first sphere follows the wrong bone.
    #[test]
    fn visibility_keeps_bones_to_their_own_part() {
        let mut a = generate::icosphere(1.0, 2).unwrap();
        let b = generate::icosphere(1.0, 2).unwrap();
        let offset = DVec3::new(2.3, 0.0, 0.0);
        let mut positions = a.positions().to_vec();
        let first_b = positions.len() as u32;
        positions.extend(b.positions().iter().map(|p| *p + offset));
        let mut triangles = a.triangles().to_vec();
        triangles.extend(b.triangles().iter().map(|t| t.map(|i| i + first_b)));
        a = TriMesh::new(positions, triangles).unwrap();
        let bones = [
            BoneSegment {
                head: DVec3::new(-0.5, 0.0, 0.0),
                tail: DVec3::new(-0.4, 0.0, 0.0),
            },
            BoneSegment {
                head: DVec3::new(1.35, 0.0, 0.0),
                tail: DVec3::new(3.0, 0.0, 0.0),
            },
        ];
        let (weights, _) = bone_heat_weights(&a, &bones, &BoneHeatOptions::default()).unwrap();
        // Weight of bone 1 at vertex v (SkinWeights lists bones in index order).
        let second = |w: &SkinWeights, v: usize| {
            let (ids, ws) = w.vertex(v).unwrap();
            ids.iter()
                .zip(ws)
                .filter(|(b, _)| **b == 1)
                .map(|(_, w)| *w)
                .sum::<f64>()
        };
        for v in 0..first_b as usize {
            assert!(second(&weights, v) < 1e-9, "vertex {v}");
        }
        let blind = BoneHeatOptions {
            visibility: false,
            ..Default::default()
        };
        let (weights, _) = bone_heat_weights(&a, &bones, &blind).unwrap();
        let wrong = (0..first_b as usize)
            .filter(|&v| second(&weights, v) > 0.5)
            .count();
        assert!(wrong > 0);
    }

    #[test]
    fn bad_input_is_an_error() {
        let arm = generate::capsule_arm(2.0, 0.2, 2, 4, 8).unwrap();
        let bones = arm_bones(&arm);
        assert!(bone_heat_weights(&arm.mesh, &[], &Default::default()).is_err());
        let nan = [BoneSegment {
            head: DVec3::NAN,
            tail: DVec3::ZERO,
        }];
        assert!(bone_heat_weights(&arm.mesh, &nan, &Default::default()).is_err());
        let zero = BoneHeatOptions {
            influences: 0,
            ..Default::default()
        };
        assert!(bone_heat_weights(&arm.mesh, &bones, &zero).is_err());
        let cold = BoneHeatOptions {
            strength: -1.0,
            ..Default::default()
        };
        assert!(bone_heat_weights(&arm.mesh, &bones, &cold).is_err());
        let flat = InverseDistanceOptions {
            power: 0.0,
            ..Default::default()
        };
        assert!(inverse_distance_weights(arm.mesh.positions(), &bones, &flat).is_err());
        // Two nested spheres, the bone at the centre: the outer shell sees it only
        // through the inner sphere, so that whole part is unheated: an error naming it.
        let inner = generate::icosphere(1.0, 1).unwrap();
        let mut positions = inner.positions().to_vec();
        let first_outer = positions.len() as u32;
        positions.extend(inner.positions().iter().map(|p| *p * 2.0));
        let mut triangles = inner.triangles().to_vec();
        triangles.extend(inner.triangles().iter().map(|t| t.map(|i| i + first_outer)));
        let nested = TriMesh::new(positions, triangles).unwrap();
        let centre = [BoneSegment {
            head: DVec3::ZERO,
            tail: DVec3::new(0.01, 0.0, 0.0),
        }];
        match bone_heat_weights(&nested, &centre, &Default::default()) {
            Err(Error::Unconstrained { vertex }) => assert!(vertex >= first_outer as usize),
            other => panic!("expected an unconstrained outer shell, got {other:?}"),
        }
    }
}
