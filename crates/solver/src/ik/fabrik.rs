//! FABRIK: forward and backward reaching inverse kinematics.
//!
//! A. Aristidou and J. Lasenby, "FABRIK: A fast, iterative solver for the Inverse
//! Kinematics problem", Graphical Models 73(5), 2011, Algorithm 1. The path from the top
//! joint to the effector is a polyline `q_0 .. q_k` (`q_k` the effector) with segment
//! lengths `d_i = |q_{i+1} - q_i|`. If the target `t` is farther from `q_0` than
//! `sum d_i`, the chain is stretched straight towards it. Otherwise each iteration runs
//!
//! ```text
//! forward  (tip to root):  q_k = t;    q_i = (1 - l_i) q_{i+1} + l_i q_i,
//!                           l_i = d_i / |q_{i+1} - q_i|,   i = k-1 .. 0
//! backward (root to tip):  q_0 = b;    q_{i+1} = (1 - l_i) q_i + l_i q_{i+1},
//!                           l_i = d_i / |q_{i+1} - q_i|,   i = 0 .. k-1
//! ```
//!
//! (`b` the fixed root position), which keeps every segment length exact.
//!
//! The positions are written back to the chain's joints, root first: each joint's world
//! rotation is turned by the smallest rotation taking its current bone onto the solved one
//! (so the twist is kept), converted into the joint's angles and clamped into its limits.
//! When every joint on the path is a ball joint without limits the write-back is exact
//! and happens once, after the last iteration. Otherwise it happens after every iteration
//! and the polyline is re-read from forward kinematics, which projects the solution onto
//! what hinges, fixed joints and limits allow; convergence is then not guaranteed (the
//! status says so).

use glam::DVec3;

use super::chain::{Chain, JointKind, rotation_arc};
use super::{IkParams, IkStatus, check_effector, check_point};
use crate::error::Result;

/// FABRIK for one effector of a chain (see the module documentation).
#[derive(Clone, Debug)]
pub struct FabrikSolver {
    effector: usize,
    params: IkParams,
    /// Joints on the effector's path, root first.
    joints: Vec<usize>,
    /// Whether every path joint is a ball joint without limits, so that the write-back is
    /// exact and needs doing only once, at the end.
    exact: bool,
    /// Polyline: the path joints' positions, then the effector.
    points: Vec<DVec3>,
    lengths: Vec<f64>,
}

impl FabrikSolver {
    /// A solver moving `effector` with the joints on its path.
    pub fn new(chain: &Chain, effector: usize, params: IkParams) -> Result<Self> {
        params.check()?;
        check_effector(chain, effector)?;
        let joints = chain.path(effector).to_vec();
        let k = joints.len();
        let exact = joints.iter().all(|&j| {
            matches!(chain.kind(j), Some(JointKind::Ball { limits, .. }) if limits.iter().all(|l| l.is_free()))
        });
        Ok(FabrikSolver {
            effector,
            params,
            joints,
            exact,
            points: vec![DVec3::ZERO; k + 1],
            lengths: vec![0.0; k],
        })
    }

    /// The stopping rule.
    pub fn params(&self) -> IkParams {
        self.params
    }

    fn read(&mut self, chain: &Chain) {
        let k = self.joints.len();
        for (i, &j) in self.joints.iter().enumerate() {
            self.points[i] = chain.joint_position(j);
        }
        self.points[k] = chain.effector_position(self.effector);
    }

    /// Iterates until the effector is within the tolerance of `target` (converged) or the
    /// budget runs out; a target beyond reach gives the stretched chain (unreachable).
    /// The residual is the effector's distance to the target. Allocation-free.
    pub fn solve(&mut self, chain: &mut Chain, target: DVec3) -> Result<IkStatus> {
        check_point(target, "target", 0)?;
        let tol = self.params.tolerance;
        let k = self.joints.len();
        self.read(chain);
        for i in 0..k {
            self.lengths[i] = (self.points[i + 1] - self.points[i]).length();
        }
        let reach: f64 = self.lengths.iter().sum();
        let root = self.points[0];
        let mut residual = (self.points[k] - target).length();
        let mut iterations = 0;
        if (target - root).length() > reach {
            // Out of reach: stretch towards the target.
            iterations = 1;
            for i in 0..k {
                let p = self.points[i];
                self.points[i + 1] = toward(p, target, self.lengths[i], self.points[i + 1]);
            }
            self.write(chain);
            self.read(chain);
            residual = (self.points[k] - target).length();
        } else {
            while residual > tol && iterations < self.params.max_iterations {
                iterations += 1;
                // Forward reaching.
                self.points[k] = target;
                for i in (0..k).rev() {
                    let next = self.points[i + 1];
                    self.points[i] = toward(next, self.points[i], self.lengths[i], self.points[i]);
                }
                // Backward reaching.
                self.points[0] = root;
                for i in 0..k {
                    let p = self.points[i];
                    self.points[i + 1] =
                        toward(p, self.points[i + 1], self.lengths[i], self.points[i + 1]);
                }
                if !self.exact {
                    self.write(chain);
                    self.read(chain);
                }
                residual = (self.points[k] - target).length();
            }
            if self.exact && iterations > 0 {
                self.write(chain);
                residual = (chain.effector_position(self.effector) - target).length();
            }
        }
        Ok(IkStatus::from_residual(residual, tol, iterations))
    }

    /// Turns each path joint so its bone points at the next solved point, root first.
    fn write(&self, chain: &mut Chain) {
        let k = self.joints.len();
        for i in 0..k {
            let j = self.joints[i];
            chain.update_joint(j);
            let here = chain.joint_position(j);
            // The next point in the joint's own frame: a path child, or the effector.
            let now = if i + 1 < k {
                chain.joint_rotation(j) * chain.offset(self.joints[i + 1]).unwrap_or_default()
            } else {
                chain.joint_rotation(j) * chain.effectors()[self.effector].offset
            };
            let want = self.points[i + 1] - here;
            let (Some(a), Some(b)) = (now.try_normalize(), want.try_normalize()) else {
                continue;
            };
            let world = rotation_arc(a, b) * chain.joint_rotation(j);
            chain.set_world_rotation(j, world);
        }
        chain.update();
    }
}

/// The point at distance `length` from `from` in the direction of `to` (`fallback`'s
/// direction when `to` coincides with `from`).
fn toward(from: DVec3, to: DVec3, length: f64, fallback: DVec3) -> DVec3 {
    let v = to - from;
    let r = v.length();
    if r > 0.0 {
        from + v * (length / r)
    } else {
        let f = fallback - from;
        let rf = f.length();
        if rf > 0.0 {
            from + f * (length / rf)
        } else {
            from
        }
    }
}
