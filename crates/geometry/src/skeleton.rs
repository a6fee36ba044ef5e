//! Joint hierarchies and forward kinematics.
//!
//! A [`Skeleton`] is a forest of joints in topological order: every joint's parent has a
//! smaller index, so one pass from the first joint to the last visits parents before
//! children. Each joint has a name, a rest local transform (relative to its parent) and an
//! inverse bind matrix.
//!
//! # Forward kinematics
//!
//! Given local transforms `L_i` (a pose), the world (model-space) transform of joint `i` is
//!
//! ```text
//! W_i = W_parent(i) * L_i        W_root = L_root
//! ```
//!
//! computed by [`Skeleton::forward_kinematics`] into a caller-provided buffer, without
//! allocating, in one pass thanks to the topological order. The skinning matrix of joint
//! `i` is `W_i * B_i^-1` with `B_i^-1` its inverse bind matrix (glTF 2.0 specification,
//! section 3.7.3, "Skins"; linear blend skinning, Magnenat-Thalmann et al. 1988).
//!
//! By default the inverse bind matrices are the inverses of the rest pose's world
//! matrices, so that the skinning matrices of the rest pose are the identity.

use glam::{Mat4, Vec3};

use crate::error::{Error, Result};
use crate::transform::Transform;

/// A joint hierarchy with rest transforms and inverse bind matrices (see the module
/// documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Skeleton {
    names: Vec<String>,
    parents: Vec<Option<usize>>,
    rest_local: Vec<Transform>,
    inverse_bind: Vec<Mat4>,
    /// Children of joint `i`: `children[child_start[i]..child_start[i + 1]]`.
    child_start: Vec<usize>,
    children: Vec<usize>,
}

fn length_error(name: &'static str, expected: usize, found: usize) -> Error {
    Error::invalid_parameter(
        name,
        format!("expected one entry per joint ({expected}), found {found}"),
    )
}

impl Skeleton {
    /// A skeleton from per-joint names, parents and rest local transforms. Parents must
    /// come first (`parents[i] < i`), transforms must be finite with non-zero rotation
    /// quaternions (they are normalised). The inverse bind matrices are set to the
    /// inverses of the rest world matrices.
    pub fn new(
        names: Vec<String>,
        parents: Vec<Option<usize>>,
        rest_local: Vec<Transform>,
    ) -> Result<Self> {
        let n = names.len();
        if n == 0 {
            return Err(Error::Empty("a skeleton needs at least one joint"));
        }
        if parents.len() != n {
            return Err(length_error("parents", n, parents.len()));
        }
        if rest_local.len() != n {
            return Err(length_error("rest_local", n, rest_local.len()));
        }
        for (i, p) in parents.iter().enumerate() {
            if let Some(p) = *p
                && p >= i
            {
                return Err(Error::invalid_parameter(
                    "parents",
                    format!(
                        "joint {i} ('{}') has parent {p}, but a parent must come before its children",
                        names[i]
                    ),
                ));
            }
        }
        let mut rest_local = rest_local;
        for (i, t) in rest_local.iter_mut().enumerate() {
            let len = t.rotation.length();
            if !(t.is_finite() && len > 0.0 && len.is_finite()) {
                return Err(Error::invalid_parameter(
                    "rest_local",
                    format!(
                        "joint {i} ('{}') has a non-finite transform or a zero rotation",
                        names[i]
                    ),
                ));
            }
            t.rotation /= len;
        }
        let mut counts = vec![0usize; n + 1];
        for p in parents.iter().flatten() {
            counts[*p + 1] += 1;
        }
        for i in 0..n {
            counts[i + 1] += counts[i];
        }
        let child_start = counts;
        let mut fill = child_start.clone();
        let mut children = vec![0; child_start[n]];
        for (i, p) in parents.iter().enumerate() {
            if let Some(p) = *p {
                children[fill[p]] = i;
                fill[p] += 1;
            }
        }
        let mut skeleton = Skeleton {
            names,
            parents,
            rest_local,
            inverse_bind: Vec::new(),
            child_start,
            children,
        };
        skeleton.inverse_bind = skeleton.rest_world().iter().map(|w| w.inverse()).collect();
        Ok(skeleton)
    }

    /// Replaces the inverse bind matrices (one per joint, finite).
    pub fn with_inverse_bind(mut self, inverse_bind: Vec<Mat4>) -> Result<Self> {
        if inverse_bind.len() != self.joint_count() {
            return Err(length_error(
                "inverse_bind",
                self.joint_count(),
                inverse_bind.len(),
            ));
        }
        if let Some(i) = inverse_bind.iter().position(|m| !m.is_finite()) {
            return Err(Error::invalid_parameter(
                "inverse_bind",
                format!("the matrix of joint {i} is not finite"),
            ));
        }
        self.inverse_bind = inverse_bind;
        Ok(self)
    }

    /// Number of joints.
    pub fn joint_count(&self) -> usize {
        self.names.len()
    }

    /// Joint names, in joint order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The name of joint `joint`.
    pub fn name(&self, joint: usize) -> Option<&str> {
        self.names.get(joint).map(String::as_str)
    }

    /// The first joint called `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Parents of every joint (`None` for roots); `parents()[i] < i`.
    pub fn parents(&self) -> &[Option<usize>] {
        &self.parents
    }

    /// The parent of `joint` (`None` for a root or an out-of-range joint).
    pub fn parent(&self, joint: usize) -> Option<usize> {
        self.parents.get(joint).copied().flatten()
    }

    /// The children of `joint`, in increasing order (empty for an out-of-range joint).
    pub fn children(&self, joint: usize) -> &[usize] {
        match (self.child_start.get(joint), self.child_start.get(joint + 1)) {
            (Some(&a), Some(&b)) => &self.children[a..b],
            _ => &[],
        }
    }

    /// The joints without a parent.
    pub fn roots(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.joint_count()).filter(|&i| self.parents[i].is_none())
    }

    /// Rest local transforms, relative to each joint's parent.
    pub fn rest_local(&self) -> &[Transform] {
        &self.rest_local
    }

    /// Inverse bind matrices (model space to joint space at bind time).
    pub fn inverse_bind(&self) -> &[Mat4] {
        &self.inverse_bind
    }

    /// World matrices of the rest pose.
    pub fn rest_world(&self) -> Vec<Mat4> {
        let mut world = vec![Mat4::IDENTITY; self.joint_count()];
        self.fk_unchecked(&self.rest_local, &mut world);
        world
    }

    fn fk_unchecked(&self, local: &[Transform], world: &mut [Mat4]) {
        for i in 0..self.parents.len() {
            let m = local[i].to_mat4();
            world[i] = match self.parents[i] {
                Some(p) => world[p] * m,
                None => m,
            };
        }
    }

    fn check_len(&self, name: &'static str, len: usize) -> Result<()> {
        if len == self.joint_count() {
            Ok(())
        } else {
            Err(length_error(name, self.joint_count(), len))
        }
    }

    /// Forward kinematics: `world[i] = world[parent(i)] * local[i].to_mat4()` (see the
    /// module documentation). Both slices must have one entry per joint. Allocation-free.
    pub fn forward_kinematics(&self, local: &[Transform], world: &mut [Mat4]) -> Result<()> {
        self.check_len("local", local.len())?;
        self.check_len("world", world.len())?;
        self.fk_unchecked(local, world);
        Ok(())
    }

    /// Forward kinematics composing TRS transforms ([`Transform::mul_transform`]): world
    /// rotations stay exact unit quaternions. Equal to [`Skeleton::forward_kinematics`]
    /// when no joint with a rotated child has a non-uniform scale. Allocation-free.
    pub fn forward_kinematics_transforms(
        &self,
        local: &[Transform],
        world: &mut [Transform],
    ) -> Result<()> {
        self.check_len("local", local.len())?;
        self.check_len("world", world.len())?;
        for i in 0..self.parents.len() {
            world[i] = match self.parents[i] {
                Some(p) => world[p].mul_transform(&local[i]),
                None => local[i],
            };
        }
        Ok(())
    }

    /// Skinning matrices `out[i] = world[i] * inverse_bind[i]`. Allocation-free.
    pub fn skinning_matrices(&self, world: &[Mat4], out: &mut [Mat4]) -> Result<()> {
        self.check_len("world", world.len())?;
        self.check_len("out", out.len())?;
        for ((o, w), b) in out.iter_mut().zip(world).zip(&self.inverse_bind) {
            *o = *w * *b;
        }
        Ok(())
    }

    /// The rest-pose distance from `joint` to its parent (0 for a root, `None` for an
    /// out-of-range joint): the length of the parent-space offset after the parent's
    /// scale, `|s_parent * t_joint|` measured in the parent's parent space.
    pub fn bone_length(&self, joint: usize) -> Option<f32> {
        let t = self.rest_local.get(joint)?;
        Some(match self.parents[joint] {
            Some(p) => (self.rest_local[p].scale * t.translation).length(),
            None => 0.0,
        })
    }

    /// [`Skeleton::bone_length`] of every joint, measured on the rest world positions
    /// (exact also under nested scales).
    pub fn bone_lengths(&self) -> Vec<f32> {
        let world = self.rest_world();
        (0..self.joint_count())
            .map(|i| match self.parents[i] {
                Some(p) => world[i]
                    .w_axis
                    .truncate()
                    .distance(world[p].w_axis.truncate()),
                None => 0.0,
            })
            .collect()
    }

    /// Joints without children (the tips of chains), in increasing order.
    pub fn end_effectors(&self) -> Vec<usize> {
        (0..self.joint_count())
            .filter(|&i| self.children(i).is_empty())
            .collect()
    }

    /// Whether `ancestor` is `joint` or one of its ancestors.
    pub fn is_ancestor(&self, ancestor: usize, joint: usize) -> bool {
        let mut j = Some(joint);
        while let Some(i) = j {
            if i == ancestor {
                return true;
            }
            j = self.parent(i);
        }
        false
    }

    /// The chain of joints from `root` down to `tip`, both included; `None` unless `root`
    /// is `tip` or an ancestor of it (or either is out of range).
    pub fn chain(&self, root: usize, tip: usize) -> Option<Vec<usize>> {
        if root >= self.joint_count() || tip >= self.joint_count() {
            return None;
        }
        let mut out = vec![tip];
        let mut j = tip;
        while j != root {
            j = self.parent(j)?;
            out.push(j);
        }
        out.reverse();
        Some(out)
    }

    /// `joint` and all its descendants, in increasing order.
    pub fn subtree(&self, joint: usize) -> Vec<usize> {
        let n = self.joint_count();
        let mut inside = vec![false; n];
        let mut out = Vec::new();
        for i in joint..n {
            inside[i] = i == joint || self.parents[i].is_some_and(|p| inside[p]);
            if inside[i] {
                out.push(i);
            }
        }
        out
    }

    /// The world position (translation column) of every joint of `world`.
    pub fn positions(world: &[Mat4]) -> impl Iterator<Item = Vec3> + '_ {
        world.iter().map(|m| m.w_axis.truncate())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    /// A planar three-joint arm: shoulder at the origin, elbow 2 along x, wrist 1 further.
    fn arm() -> Skeleton {
        Skeleton::new(
            vec!["shoulder".into(), "elbow".into(), "wrist".into()],
            vec![None, Some(0), Some(1)],
            vec![
                Transform::IDENTITY,
                Transform::from_translation(Vec3::new(2.0, 0.0, 0.0)),
                Transform::from_translation(Vec3::new(1.0, 0.0, 0.0)),
            ],
        )
        .unwrap()
    }

    #[test]
    fn fk_matches_the_two_link_formula() {
        let s = arm();
        let (a, b) = (0.3f32, -0.9f32);
        let mut local = s.rest_local().to_vec();
        local[0].rotation = Quat::from_rotation_z(a);
        local[1].rotation = Quat::from_rotation_z(b);
        let mut world = vec![Mat4::IDENTITY; 3];
        s.forward_kinematics(&local, &mut world).unwrap();
        // Planar two-link arm: elbow = l1 (cos a, sin a), wrist = elbow + l2 (cos(a+b), sin(a+b)).
        let elbow = Vec3::new(2.0 * a.cos(), 2.0 * a.sin(), 0.0);
        let wrist = elbow + Vec3::new((a + b).cos(), (a + b).sin(), 0.0);
        let p: Vec<Vec3> = Skeleton::positions(&world).collect();
        assert!(p[1].abs_diff_eq(elbow, 1e-6));
        assert!(p[2].abs_diff_eq(wrist, 1e-6));
        let mut tw = vec![Transform::IDENTITY; 3];
        s.forward_kinematics_transforms(&local, &mut tw).unwrap();
        for i in 0..3 {
            assert!(tw[i].to_mat4().abs_diff_eq(world[i], 1e-6));
        }
    }

    #[test]
    fn structure_queries() {
        let s = arm();
        assert_eq!(s.joint_count(), 3);
        assert_eq!(s.find("elbow"), Some(1));
        assert_eq!(s.find("knee"), None);
        assert_eq!(s.children(0), &[1]);
        assert_eq!(s.end_effectors(), vec![2]);
        assert_eq!(s.chain(0, 2), Some(vec![0, 1, 2]));
        assert_eq!(s.chain(2, 0), None);
        assert_eq!(s.subtree(1), vec![1, 2]);
        assert_eq!(s.bone_lengths(), vec![0.0, 2.0, 1.0]);
        assert_eq!(s.bone_length(2), Some(1.0));
        assert_eq!(s.roots().collect::<Vec<_>>(), vec![0]);
    }

    #[test]
    fn rest_skinning_matrices_are_identity() {
        let s = arm();
        let world = s.rest_world();
        let mut skin = vec![Mat4::ZERO; 3];
        s.skinning_matrices(&world, &mut skin).unwrap();
        for m in skin {
            assert!(m.abs_diff_eq(Mat4::IDENTITY, 1e-6));
        }
    }

    #[test]
    fn invalid_input_is_rejected() {
        let t = vec![Transform::IDENTITY; 2];
        assert!(
            Skeleton::new(vec!["a".into(), "b".into()], vec![Some(1), None], t.clone()).is_err()
        );
        assert!(Skeleton::new(vec!["a".into()], vec![None, None], t).is_err());
        let s = arm();
        let mut world = vec![Mat4::IDENTITY; 2];
        assert!(s.forward_kinematics(s.rest_local(), &mut world).is_err());
    }
}
