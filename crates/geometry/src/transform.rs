//! Local transforms of joints and nodes: translation, rotation, scale (TRS), in f32.
//!
//! A [`Transform`] maps a point `p` of its child space to its parent space as
//!
//! ```text
//! M p = T (R (S p)),   M = T * R * S   (column vectors)
//! ```
//!
//! the order glTF 2.0 uses for node transforms (glTF 2.0 specification, section 3.5.3,
//! "Transformations"). [`Transform::to_mat4`] gives `M`.
//!
//! Composing two TRS transforms ([`Transform::mul_transform`]) is again a TRS transform
//! when the parent's scale is uniform (or the child's rotation is the identity):
//!
//! ```text
//! (T_a R_a S_a)(T_b R_b S_b) = T(t_a + R_a (s_a * t_b)) * R(r_a r_b) * S(s_a * s_b)
//! ```
//!
//! With a non-uniform parent scale and a rotated child the product contains shear, which
//! TRS cannot hold; the composition above then differs from the matrix product, and the
//! exact world transform is the [`glam::Mat4`] product that
//! [`crate::skeleton::Skeleton::forward_kinematics`] computes.

use glam::{Mat4, Quat, Vec3};

/// A translation, rotation and scale, applied to a point as scale, then rotation, then
/// translation (`M = T * R * S`). The rotation is a unit quaternion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Translation, in the parent's units (metres by default).
    pub translation: Vec3,
    /// Rotation, a unit quaternion.
    pub rotation: Quat,
    /// Scale along the local axes (1 = no scaling).
    pub scale: Vec3,
}

impl Default for Transform {
    fn default() -> Self {
        Transform::IDENTITY
    }
}

impl Transform {
    /// The identity: no translation, no rotation, unit scale.
    pub const IDENTITY: Transform = Transform {
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
        scale: Vec3::ONE,
    };

    /// A transform from its three parts.
    pub const fn new(translation: Vec3, rotation: Quat, scale: Vec3) -> Self {
        Transform {
            translation,
            rotation,
            scale,
        }
    }

    /// A pure translation.
    pub const fn from_translation(translation: Vec3) -> Self {
        Transform {
            translation,
            rotation: Quat::IDENTITY,
            scale: Vec3::ONE,
        }
    }

    /// A pure rotation.
    pub const fn from_rotation(rotation: Quat) -> Self {
        Transform {
            translation: Vec3::ZERO,
            rotation,
            scale: Vec3::ONE,
        }
    }

    /// A rigid transform: rotation, then translation.
    pub const fn from_translation_rotation(translation: Vec3, rotation: Quat) -> Self {
        Transform {
            translation,
            rotation,
            scale: Vec3::ONE,
        }
    }

    /// Decomposes an affine matrix into TRS (`glam`'s decomposition: the scale is the
    /// length of each basis column, negative along x when the determinant is negative).
    /// `None` when the matrix is not finite, has a zero scale, or is not a TRS product
    /// (shear or projection): the recomposed matrix must match `m` to `1e-4` relative to
    /// its largest entry.
    pub fn from_mat4(m: &Mat4) -> Option<Transform> {
        if !m.is_finite() || m.determinant().abs() <= f32::MIN_POSITIVE {
            return None;
        }
        let (scale, rotation, translation) = m.to_scale_rotation_translation();
        let t = Transform {
            translation,
            rotation: rotation.normalize(),
            scale,
        };
        let back = t.to_mat4();
        let size = m
            .to_cols_array()
            .iter()
            .fold(1.0f32, |acc, v| acc.max(v.abs()));
        let close = back
            .to_cols_array()
            .iter()
            .zip(m.to_cols_array())
            .all(|(a, b)| (a - b).abs() <= 1e-4 * size);
        (t.is_finite() && close).then_some(t)
    }

    /// The matrix `T * R * S`.
    pub fn to_mat4(&self) -> Mat4 {
        Mat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }

    /// `self * child`: the transform that applies `child`, then `self` (see the module
    /// documentation for when this equals the matrix product).
    pub fn mul_transform(&self, child: &Transform) -> Transform {
        Transform {
            translation: self.translation + self.rotation * (self.scale * child.translation),
            rotation: self.rotation * child.rotation,
            scale: self.scale * child.scale,
        }
    }

    /// The inverse, exact for uniform scale: `M^-1 = S^-1 R^-1 T^-1`, written as TRS
    /// with `s' = 1/s`, `r' = r^-1`, `t' = -(s' * (r' t))`.
    pub fn inverse(&self) -> Transform {
        let scale = self.scale.recip();
        let rotation = self.rotation.conjugate();
        Transform {
            translation: -(scale * (rotation * self.translation)),
            rotation,
            scale,
        }
    }

    /// `M p`: the point mapped to the parent space.
    pub fn transform_point3(&self, p: Vec3) -> Vec3 {
        self.translation + self.rotation * (self.scale * p)
    }

    /// `R S v`: a direction mapped to the parent space (no translation).
    pub fn transform_vector3(&self, v: Vec3) -> Vec3 {
        self.rotation * (self.scale * v)
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.translation.is_finite() && self.rotation.is_finite() && self.scale.is_finite()
    }
}

impl std::ops::Mul for Transform {
    type Output = Transform;

    /// See [`Transform::mul_transform`].
    fn mul(self, rhs: Transform) -> Transform {
        self.mul_transform(&rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Mat4, b: Mat4, tol: f32) -> bool {
        a.abs_diff_eq(b, tol)
    }

    #[test]
    fn matrix_is_t_r_s() {
        let t = Transform::new(
            Vec3::new(1.0, 2.0, 3.0),
            Quat::from_rotation_z(0.7),
            Vec3::new(2.0, 3.0, 4.0),
        );
        let expected = Mat4::from_translation(t.translation)
            * Mat4::from_quat(t.rotation)
            * Mat4::from_scale(t.scale);
        assert!(close(t.to_mat4(), expected, 1e-6));
        let p = Vec3::new(0.3, -0.2, 0.5);
        assert!(
            t.transform_point3(p)
                .abs_diff_eq(expected.transform_point3(p), 1e-6)
        );
    }

    #[test]
    fn composition_matches_matrices_for_uniform_scale() {
        let a = Transform::new(
            Vec3::new(1.0, 0.0, -2.0),
            Quat::from_rotation_y(0.4) * Quat::from_rotation_x(0.2),
            Vec3::splat(1.5),
        );
        let b = Transform::new(
            Vec3::new(0.0, 2.0, 0.5),
            Quat::from_rotation_z(-1.1),
            Vec3::new(1.0, 2.0, 0.5),
        );
        assert!(close((a * b).to_mat4(), a.to_mat4() * b.to_mat4(), 1e-5));
        assert!(close((a * a.inverse()).to_mat4(), Mat4::IDENTITY, 1e-5));
    }

    #[test]
    fn decomposition_round_trips_and_rejects_shear() {
        let t = Transform::new(
            Vec3::new(-1.0, 4.0, 2.0),
            Quat::from_rotation_x(1.2),
            Vec3::new(1.0, 2.0, 3.0),
        );
        let back = Transform::from_mat4(&t.to_mat4()).unwrap();
        assert!(close(back.to_mat4(), t.to_mat4(), 1e-5));
        let shear = Mat4::from_cols_array(&[
            1.0, 0.0, 0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ]);
        assert!(Transform::from_mat4(&shear).is_none());
        assert!(Transform::from_mat4(&Mat4::ZERO).is_none());
    }
}
