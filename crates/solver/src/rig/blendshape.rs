//! Blendshapes (morph targets) in delta form.
//!
//! A target `b` stores displacements `D_b = V_b - V_0` from the base mesh; a pose with
//! weights `w` is `V = V_0 + sum_b w_b D_b` (Lewis et al. 2014, "Practice and theory of
//! blendshape facial models": the delta form). Normals blend the same way,
//! `N = normalize(N_0 + sum_b w_b dN_b)`, which is glTF's morph rule for `NORMAL`.
//!
//! Targets are sparse: a face target moves a few hundred vertices of a body, so each
//! keeps only the vertices it moves, and a pose costs `O(moved vertices of the targets
//! with a non-zero weight)`, not `O(vertices * targets)`. Weights may be negative or
//! above 1 (extrapolation); they must be finite.

use glam::Vec3;

use crate::error::{Error, Result};

/// One sparse target: the moved vertices and their displacements.
#[derive(Clone, Debug, Default, PartialEq)]
struct Target {
    vertices: Vec<u32>,
    positions: Vec<Vec3>,
    /// Empty when the target has no normal displacements.
    normals: Vec<Vec3>,
}

/// A set of delta blendshapes over a base mesh of `vertex_count` vertices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Blendshapes {
    vertex_count: usize,
    targets: Vec<Target>,
}

impl Blendshapes {
    /// No targets yet, over `vertex_count` base vertices.
    pub fn new(vertex_count: usize) -> Self {
        Blendshapes {
            vertex_count,
            targets: Vec::new(),
        }
    }

    /// Number of targets.
    pub fn target_count(&self) -> usize {
        self.targets.len()
    }

    /// Number of base vertices.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// The displacements `D_b` of target `b`, one per base vertex (zero where the target
    /// stores none), and its normal displacements when it has any: the dense form glTF
    /// morph targets take.
    pub fn dense_target(&self, b: usize) -> Option<(Vec<Vec3>, Option<Vec<Vec3>>)> {
        let target = self.targets.get(b)?;
        let mut positions = vec![Vec3::ZERO; self.vertex_count];
        for (&v, &d) in target.vertices.iter().zip(&target.positions) {
            positions[v as usize] = d;
        }
        let normals = (!target.normals.is_empty()).then(|| {
            let mut normals = vec![Vec3::ZERO; self.vertex_count];
            for (&v, &d) in target.vertices.iter().zip(&target.normals) {
                normals[v as usize] = d;
            }
            normals
        });
        Some((positions, normals))
    }

    /// Number of stored (moved) vertices of target `b`.
    pub fn stored_vertices(&self, b: usize) -> Option<usize> {
        self.targets.get(b).map(|t| t.vertices.len())
    }

    /// Adds a target from dense displacements (one per vertex; either may be absent, as
    /// in glTF). Vertices whose displacements are exactly zero are not stored. Returns
    /// the target's index.
    pub fn add_dense(
        &mut self,
        positions: Option<&[Vec3]>,
        normals: Option<&[Vec3]>,
    ) -> Result<usize> {
        let n = self.vertex_count;
        for (what, d) in [("target positions", positions), ("target normals", normals)] {
            if let Some(d) = d {
                if d.len() != n {
                    return Err(Error::DimensionMismatch {
                        what,
                        expected: n,
                        got: d.len(),
                    });
                }
                if let Some(i) = d.iter().position(|v| !v.is_finite()) {
                    return Err(Error::NonFinite { what, index: i });
                }
            }
        }
        let mut target = Target::default();
        for v in 0..n {
            let dp = positions.map_or(Vec3::ZERO, |d| d[v]);
            let dn = normals.map_or(Vec3::ZERO, |d| d[v]);
            if dp != Vec3::ZERO || dn != Vec3::ZERO {
                target.vertices.push(v as u32);
                target.positions.push(dp);
                if normals.is_some() {
                    target.normals.push(dn);
                }
            }
        }
        self.targets.push(target);
        Ok(self.targets.len() - 1)
    }

    /// Adds a target given as a whole shape `V_b` over the base `V_0` (stored as
    /// `V_b - V_0`).
    pub fn add_shape(&mut self, base: &[Vec3], shape: &[Vec3]) -> Result<usize> {
        if base.len() != shape.len() {
            return Err(Error::DimensionMismatch {
                what: "shape (one position per base vertex)",
                expected: base.len(),
                got: shape.len(),
            });
        }
        let deltas: Vec<Vec3> = shape.iter().zip(base).map(|(s, b)| *s - *b).collect();
        self.add_dense(Some(&deltas), None)
    }

    /// Adds a sparse target: `vertices[k]` moves by `positions[k]` (and its normal by
    /// `normals[k]`, when given). Indices must be in range and distinct.
    pub fn add_sparse(
        &mut self,
        vertices: &[u32],
        positions: &[Vec3],
        normals: Option<&[Vec3]>,
    ) -> Result<usize> {
        if positions.len() != vertices.len() {
            return Err(Error::DimensionMismatch {
                what: "sparse target positions (one per listed vertex)",
                expected: vertices.len(),
                got: positions.len(),
            });
        }
        if let Some(n) = normals
            && n.len() != vertices.len()
        {
            return Err(Error::DimensionMismatch {
                what: "sparse target normals (one per listed vertex)",
                expected: vertices.len(),
                got: n.len(),
            });
        }
        let mut seen = vec![false; self.vertex_count];
        for (k, &v) in vertices.iter().enumerate() {
            match seen.get_mut(v as usize) {
                None => {
                    return Err(Error::invalid_parameter(
                        "vertices",
                        format!(
                            "entry {k} names vertex {v}, but the base has {} vertices",
                            self.vertex_count
                        ),
                    ));
                }
                Some(true) => {
                    return Err(Error::invalid_parameter(
                        "vertices",
                        format!("vertex {v} is listed twice"),
                    ));
                }
                Some(flag) => *flag = true,
            }
        }
        if let Some(i) = positions
            .iter()
            .chain(normals.into_iter().flatten())
            .position(|d| !d.is_finite())
        {
            return Err(Error::NonFinite {
                what: "sparse target displacements",
                index: i % vertices.len().max(1),
            });
        }
        self.targets.push(Target {
            vertices: vertices.to_vec(),
            positions: positions.to_vec(),
            normals: normals.map(<[Vec3]>::to_vec).unwrap_or_default(),
        });
        Ok(self.targets.len() - 1)
    }

    fn check_weights(&self, weights: &[f32]) -> Result<()> {
        if weights.len() != self.targets.len() {
            return Err(Error::DimensionMismatch {
                what: "blendshape weights (one per target)",
                expected: self.targets.len(),
                got: weights.len(),
            });
        }
        if let Some(i) = weights.iter().position(|w| !w.is_finite()) {
            return Err(Error::NonFinite {
                what: "blendshape weights",
                index: i,
            });
        }
        Ok(())
    }

    /// `out = base + sum_b weights[b] D_b`. Allocation-free.
    pub fn apply(&self, base: &[Vec3], weights: &[f32], out: &mut [Vec3]) -> Result<()> {
        self.check_weights(weights)?;
        for (what, len) in [
            ("base positions", base.len()),
            ("output positions", out.len()),
        ] {
            if len != self.vertex_count {
                return Err(Error::DimensionMismatch {
                    what,
                    expected: self.vertex_count,
                    got: len,
                });
            }
        }
        out.copy_from_slice(base);
        for (t, &w) in self.targets.iter().zip(weights) {
            if w == 0.0 {
                continue;
            }
            for (&v, &d) in t.vertices.iter().zip(&t.positions) {
                out[v as usize] += w * d;
            }
        }
        Ok(())
    }

    /// [`Blendshapes::apply`] for positions and, in the same pass, normals:
    /// `normalize(N_0 + sum_b w_b dN_b)`. Allocation-free.
    pub fn apply_with_normals(
        &self,
        base: &[Vec3],
        base_normals: &[Vec3],
        weights: &[f32],
        out: &mut [Vec3],
        out_normals: &mut [Vec3],
    ) -> Result<()> {
        self.apply(base, weights, out)?;
        for (what, len) in [
            ("base normals", base_normals.len()),
            ("output normals", out_normals.len()),
        ] {
            if len != self.vertex_count {
                return Err(Error::DimensionMismatch {
                    what,
                    expected: self.vertex_count,
                    got: len,
                });
            }
        }
        out_normals.copy_from_slice(base_normals);
        let mut any = false;
        for (t, &w) in self.targets.iter().zip(weights) {
            if w == 0.0 || t.normals.is_empty() {
                continue;
            }
            any = true;
            for (&v, &d) in t.vertices.iter().zip(&t.normals) {
                out_normals[v as usize] += w * d;
            }
        }
        if any {
            for n in out_normals.iter_mut() {
                *n = n.normalize_or_zero();
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delta_form_matches_the_dense_formula() {
        let base: Vec<Vec3> = (0..6).map(|i| Vec3::new(i as f32, 0.0, 1.0)).collect();
        let mut shapes = Blendshapes::new(6);
        let smile: Vec<Vec3> = base
            .iter()
            .enumerate()
            .map(|(i, p)| if i % 2 == 0 { *p + Vec3::Y } else { *p })
            .collect();
        assert_eq!(shapes.add_shape(&base, &smile).unwrap(), 0);
        shapes
            .add_sparse(&[5, 1], &[Vec3::X, Vec3::new(0.0, 0.0, -2.0)], None)
            .unwrap();
        assert_eq!(shapes.stored_vertices(0), Some(3));
        let weights = [0.5, -1.5];
        let mut out = vec![Vec3::ZERO; 6];
        shapes.apply(&base, &weights, &mut out).unwrap();
        for i in 0..6 {
            let mut expected = base[i] + 0.5 * (smile[i] - base[i]);
            if i == 5 {
                expected += -1.5 * Vec3::X;
            }
            if i == 1 {
                expected += -1.5 * Vec3::new(0.0, 0.0, -2.0);
            }
            assert!((out[i] - expected).length() < 1e-6);
        }
        // Weight 1 on one target gives that shape.
        shapes.apply(&base, &[1.0, 0.0], &mut out).unwrap();
        assert_eq!(out, smile);
    }

    #[test]
    fn dense_targets_give_back_what_was_added() {
        let positions: Vec<Vec3> = (0..5)
            .map(|i| {
                if i % 2 == 0 {
                    Vec3::new(0.0, i as f32, 0.5)
                } else {
                    Vec3::ZERO
                }
            })
            .collect();
        let normals: Vec<Vec3> = (0..5).map(|i| Vec3::splat(0.1 * i as f32)).collect();
        let mut shapes = Blendshapes::new(5);
        shapes.add_dense(Some(&positions), None).unwrap();
        shapes.add_dense(Some(&positions), Some(&normals)).unwrap();
        assert_eq!(shapes.dense_target(0), Some((positions.clone(), None)));
        let (p, n) = shapes.dense_target(1).unwrap();
        assert_eq!(p, positions);
        // Target 0 stores vertices 0, 2 and 4 only; the dense form has zeros between.
        assert_eq!(n, Some(normals));
        assert_eq!(shapes.dense_target(2), None);
    }

    #[test]
    fn normals_blend_and_renormalize() {
        let base = [Vec3::ZERO; 2];
        let normals = [Vec3::Z; 2];
        let mut shapes = Blendshapes::new(2);
        shapes
            .add_dense(Some(&[Vec3::X, Vec3::ZERO]), Some(&[Vec3::X, Vec3::ZERO]))
            .unwrap();
        let (mut p, mut n) = ([Vec3::ZERO; 2], [Vec3::ZERO; 2]);
        shapes
            .apply_with_normals(&base, &normals, &[1.0], &mut p, &mut n)
            .unwrap();
        assert!((n[0] - Vec3::new(1.0, 0.0, 1.0).normalize()).length() < 1e-6);
        assert_eq!(n[1], Vec3::Z);
        assert_eq!(p[0], Vec3::X);
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut shapes = Blendshapes::new(3);
        assert!(shapes.add_dense(Some(&[Vec3::X]), None).is_err());
        assert!(shapes.add_dense(Some(&[Vec3::NAN; 3]), None).is_err());
        assert!(shapes.add_sparse(&[3], &[Vec3::X], None).is_err());
        assert!(shapes.add_sparse(&[1, 1], &[Vec3::X; 2], None).is_err());
        shapes.add_sparse(&[0], &[Vec3::X], None).unwrap();
        let mut out = [Vec3::ZERO; 3];
        assert!(
            shapes
                .apply(&[Vec3::ZERO; 3], &[f32::NAN], &mut out)
                .is_err()
        );
        assert!(
            shapes
                .apply(&[Vec3::ZERO; 3], &[1.0, 2.0], &mut out)
                .is_err()
        );
        assert!(shapes.apply(&[Vec3::ZERO; 2], &[1.0], &mut out).is_err());
    }
}
