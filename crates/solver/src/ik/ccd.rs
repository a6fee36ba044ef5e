//! Cyclic coordinate descent (CCD).
//!
//! One iteration sweeps the angles on the effector's path from the tip-most to the root
//! (Wang and Chen 1991, "A combined optimization method for solving the inverse kinematics
//! problem of mechanical manipulators"; Welman 1993, "Inverse kinematics and geometric
//! constraints for articulated figure manipulation"). For the angle about world axis `w`
//! through joint position `p`, with effector `e` and target `t`, the vectors from the
//! pivot are projected onto the plane perpendicular to the axis,
//!
//! ```text
//! r = (e - p) - ((e - p) . w) w,      s = (t - p) - ((t - p) . w) w
//! phi = atan2( w . (r x s), r . s )
//! ```
//!
//! and `phi` is the rotation about `w` that brings the effector closest to the target; the
//! angle moves by `phi`, clamped into its limits, and the effector is rotated with it.
//! Handling one axis at a time makes hinge and per-axis Euler limits exact, and every
//! step can only bring the effector closer. A ball joint without limits instead turns by
//! the smallest rotation taking `e - p` onto the direction of `t - p` (the classic CCD
//! step, which puts the effector on the pivot-target line), written back as its Euler
//! angles. Because the frame of a joint depends only on the joints before it, a sweep
//! from the tip to the root never invalidates the cached frames it has still to visit;
//! one forward kinematics update per sweep suffices.

use glam::{DQuat, DVec3};

use super::chain::{Chain, JointKind, rotation_arc};
use super::{IkParams, IkStatus, check_effector, check_point};
use crate::error::Result;

/// CCD for one effector of a chain (see the module documentation).
#[derive(Clone, Debug)]
pub struct CcdSolver {
    effector: usize,
    params: IkParams,
    /// The joints on the effector's path, root first, and whether each is a free ball.
    joints: Vec<(usize, bool)>,
}

impl CcdSolver {
    /// A solver moving `effector` with the angles on its path.
    pub fn new(chain: &Chain, effector: usize, params: IkParams) -> Result<Self> {
        params.check()?;
        check_effector(chain, effector)?;
        let joints = chain
            .path(effector)
            .iter()
            .map(|&j| {
                let free = matches!(chain.kind(j), Some(JointKind::Ball { limits, .. }) if limits.iter().all(|l| l.is_free()));
                (j, free)
            })
            .collect();
        Ok(CcdSolver {
            effector,
            params,
            joints,
        })
    }

    /// The stopping rule.
    pub fn params(&self) -> IkParams {
        self.params
    }

    /// Sweeps until the effector is within the tolerance of `target` (converged), the
    /// budget runs out, or a sweep no longer moves any angle by more than `1e-14` rad
    /// (stalled: unreachable). The residual is the effector's distance to the target.
    /// Allocation-free.
    pub fn solve(&self, chain: &mut Chain, target: DVec3) -> Result<IkStatus> {
        check_point(target, "target", 0)?;
        let tol = self.params.tolerance;
        let mut residual = (chain.effector_position(self.effector) - target).length();
        let mut iterations = 0;
        while residual > tol && iterations < self.params.max_iterations {
            iterations += 1;
            let mut effector = chain.effector_position(self.effector);
            let mut largest: f64 = 0.0;
            'sweep: for &(j, free) in self.joints.iter().rev() {
                let pivot = chain.joint_position(j);
                if free {
                    let (Some(r), Some(s)) = (
                        (effector - pivot).try_normalize(),
                        (target - pivot).try_normalize(),
                    ) else {
                        continue;
                    };
                    let turn = rotation_arc(r, s);
                    let world = turn * chain.joint_rotation(j);
                    chain.set_world_rotation(j, world);
                    effector = pivot + turn * (effector - pivot);
                    largest = largest.max(turn.angle_between(DQuat::IDENTITY));
                    if (effector - target).length() <= tol {
                        break 'sweep;
                    }
                    continue;
                }
                for d in chain.dof_range(j).rev() {
                    let w = chain.dof_axis_world(d);
                    let r = effector - pivot;
                    let s = target - pivot;
                    let r = r - r.dot(w) * w;
                    let s = s - s.dot(w) * w;
                    if r.length_squared() == 0.0 || s.length_squared() == 0.0 {
                        continue;
                    }
                    let phi = f64::atan2(w.dot(r.cross(s)), r.dot(s));
                    let (angles, limits) = chain.angles_and_limits_mut();
                    let new = limits[d].clamp(angles[d] + phi);
                    let applied = new - angles[d];
                    angles[d] = new;
                    if applied != 0.0 {
                        effector = pivot + DQuat::from_axis_angle(w, applied) * (effector - pivot);
                        largest = largest.max(applied.abs());
                    }
                    if (effector - target).length() <= tol {
                        break 'sweep;
                    }
                }
            }
            chain.update();
            residual = (chain.effector_position(self.effector) - target).length();
            if largest <= 1e-14 {
                break;
            }
        }
        Ok(IkStatus::from_residual(residual, tol, iterations))
    }
}
