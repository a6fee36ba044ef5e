//! Analytic two-bone IK with a pole vector.
//!
//! A root `a`, a middle joint (knee, elbow) and a tip, with bone lengths `l1 = |mid - a|`
//! and `l2 = |tip - mid|`. For a target `t` at distance `D = |t - a|`, clamped into the
//! reachable annulus `[|l1 - l2|, l1 + l2]`, the law of cosines gives the angle `alpha`
//! at the root between the upper bone and the root-target line:
//!
//! ```text
//! l2^2 = l1^2 + D^2 - 2 l1 D cos(alpha)
//! mid  = a + l1 (cos(alpha) d + sin(alpha) m),      tip = a + D d
//! ```
//!
//! with `d = (t - a) / D` and `m` the unit component of `pole - a` perpendicular to `d`,
//! so the middle joint lies in the plane of root, target and pole, on the pole's side.
//! `alpha` is evaluated with Kahan's formula for the angles of a needle-like triangle
//! (W. Kahan, "Miscalculating Area and Angles of a Needle-like Triangle", 2014, section 9):
//! with adjacent sides `x >= y` and opposite side `z`,
//!
//! ```text
//! mu    = z - (x - y)   if y >= z,   y - (x - z)   otherwise
//! alpha = 2 atan( sqrt( ((x - y) + z) mu / ((x + (y + z)) ((x - z) + y)) ) )
//! ```
//!
//! which stays accurate near full extension, where `acos` of the cosine loses half the
//! digits. Degenerate inputs never give NaN: a target at the root keeps the current
//! direction of the tip (or the upper bone), a pole on the root-target axis (or at the
//! root) keeps the current bending plane, and a target beyond reach gives the fully
//! extended chain aimed at it (folded, for a target inside the inner radius).
//!
//! [`TwoBoneIk`] applies this to two joints of a [`Chain`]: the upper joint is rotated by
//! the rotation that carries the frame (upper bone, bending normal) onto the solved one,
//! the middle joint then by the rotation of its lower bone onto the solved one. A hinge
//! middle joint must have its axis perpendicular to both bones (a knee), and positive
//! hinge angles bend the joint towards the pole's side.

use glam::{DMat3, DQuat, DVec3};

use super::chain::{Chain, JointKind, rotation_arc};
use super::{IkParams, IkStatus, check_effector, check_point};
use crate::error::{Error, Result};

/// Solved positions of a two-bone chain ([`two_bone_positions`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoBonePositions {
    /// Middle joint.
    pub mid: DVec3,
    /// Tip: the target when it is reachable.
    pub tip: DVec3,
    /// Unit normal of the bending plane, `m x d` (the middle joint bends towards `m`).
    pub normal: DVec3,
    /// Whether the target lies inside the reachable annulus (up to rounding).
    pub reachable: bool,
}

/// The angle at the vertex between sides `x` and `y`, opposite side `z` (Kahan 2014; see
/// the module documentation). The sides must satisfy the triangle inequality up to
/// rounding; the result is in `[0, pi]`.
pub fn triangle_angle(x: f64, y: f64, z: f64) -> f64 {
    let (x, y) = if x >= y { (x, y) } else { (y, x) };
    let mu = if y >= z { z - (x - y) } else { y - (x - z) };
    let num = (((x - y) + z) * mu).max(0.0);
    let den = (x + (y + z)) * ((x - z) + y);
    if den <= 0.0 {
        // z = x + y: the sides are collinear with the vertex between them.
        return if num > 0.0 || z > 0.0 {
            std::f64::consts::PI
        } else {
            0.0
        };
    }
    2.0 * (num / den).sqrt().atan()
}

/// Unit vector of `v`, or `None` when `|v| <= tiny`.
fn unit_or(v: DVec3, tiny: f64) -> Option<DVec3> {
    let l = v.length();
    (l > tiny && l.is_finite()).then(|| v / l)
}

/// Analytic two-bone positions for a root at `root` with bone lengths `l1`, `l2` (see the
/// module documentation). `towards` is the direction used when the target is at the root;
/// `normal` the bending-plane normal used when the pole lies on the root-target axis. The
/// lengths must be positive and every input finite.
pub fn two_bone_positions(
    root: DVec3,
    l1: f64,
    l2: f64,
    target: DVec3,
    pole: DVec3,
    towards: DVec3,
    normal: DVec3,
) -> Result<TwoBonePositions> {
    for (p, what) in [
        (root, "root"),
        (target, "target"),
        (pole, "pole"),
        (towards, "direction"),
        (normal, "normal"),
    ] {
        check_point(p, what, 0)?;
    }
    if !(l1 > 0.0 && l2 > 0.0 && l1.is_finite() && l2.is_finite()) {
        return Err(Error::invalid_parameter(
            "bone lengths",
            format!("both bones need a positive finite length (got {l1}, {l2})"),
        ));
    }
    let reach = l1 + l2;
    let inner = (l1 - l2).abs();
    let tiny = 1e-12 * reach;
    let to_target = target - root;
    let distance = to_target.length();
    let d = unit_or(to_target, tiny)
        .or_else(|| unit_or(towards, 0.0))
        .unwrap_or(DVec3::X);
    let clamped = distance.clamp(inner, reach);
    let reachable = distance <= reach * (1.0 + 1e-15) && distance >= inner * (1.0 - 1e-15);
    // Bending direction: the pole, else the given plane, else any perpendicular.
    let to_pole = pole - root;
    let m = unit_or(
        to_pole - to_pole.dot(d) * d,
        1e-12 * (reach + to_pole.length()),
    )
    .or_else(|| unit_or(normal - normal.dot(d) * d, 1e-12 * normal.length()).map(|n| d.cross(n)))
    .unwrap_or_else(|| d.any_orthonormal_vector());
    let alpha = if clamped <= tiny {
        // Folded onto the root (l1 = l2): any upper direction works; take the pole's.
        std::f64::consts::FRAC_PI_2
    } else if distance >= reach {
        // Fully extended: exactly straight, whatever the rounding of l1 + l2.
        0.0
    } else if distance <= inner {
        // Folded: the upper bone points at the target when it is the longer one.
        if l1 >= l2 { 0.0 } else { std::f64::consts::PI }
    } else {
        triangle_angle(l1, clamped, l2)
    };
    let (sin, cos) = alpha.sin_cos();
    let mid = root + l1 * (cos * d + sin * m);
    let tip = root + clamped * d;
    Ok(TwoBonePositions {
        mid,
        tip,
        normal: m.cross(d),
        reachable,
    })
}

/// Two-bone IK on two joints of a [`Chain`] (see the module documentation).
#[derive(Clone, Debug)]
pub struct TwoBoneIk {
    upper: usize,
    lower: usize,
    effector: usize,
    lower_dof: usize,
    params: IkParams,
}

impl TwoBoneIk {
    /// Two-bone IK moving `effector` with joints `upper` (a ball joint: the root, a hip or
    /// shoulder) and `lower` (a hinge or ball joint below it: knee, elbow). The effector's
    /// joint must be `lower` or below it. Only `params.tolerance` is used.
    pub fn new(
        chain: &Chain,
        upper: usize,
        lower: usize,
        effector: usize,
        params: IkParams,
    ) -> Result<Self> {
        params.check()?;
        check_effector(chain, effector)?;
        let n = chain.joint_count();
        if upper >= n || lower >= n {
            return Err(Error::invalid_parameter(
                "joints",
                format!("joints {upper} and {lower} must exist (the chain has {n})"),
            ));
        }
        let path = chain.path(effector);
        let pu = path.iter().position(|&j| j == upper);
        let pl = path.iter().position(|&j| j == lower);
        match (pu, pl) {
            (Some(a), Some(b)) if a < b => {}
            _ => {
                return Err(Error::invalid_parameter(
                    "joints",
                    format!(
                        "joint {upper} must be an ancestor of joint {lower}, and {lower} must be on effector {effector}'s path"
                    ),
                ));
            }
        }
        if !matches!(chain.kind(upper), Some(JointKind::Ball { .. })) {
            return Err(Error::invalid_parameter(
                "upper",
                format!("joint {upper} must be a ball joint for two-bone IK"),
            ));
        }
        if matches!(chain.kind(lower), Some(JointKind::Fixed)) {
            return Err(Error::invalid_parameter(
                "lower",
                format!("joint {lower} must be a hinge or ball joint for two-bone IK"),
            ));
        }
        Ok(TwoBoneIk {
            upper,
            lower,
            effector,
            lower_dof: chain.dof_range(lower).start,
            params,
        })
    }

    /// Moves the two joints so that the effector reaches `target` with the middle joint
    /// bending towards `pole`. The residual is the effector's distance to the target
    /// after the update; the status is converged when it is within the tolerance, else
    /// unreachable (target outside the annulus, or limits in the way). Allocation-free.
    pub fn solve(&self, chain: &mut Chain, target: DVec3, pole: DVec3) -> Result<IkStatus> {
        check_point(target, "target", 0)?;
        check_point(pole, "pole", 0)?;
        let a = chain.joint_position(self.upper);
        let b = chain.joint_position(self.lower);
        let c = chain.effector_position(self.effector);
        let (u, w) = (b - a, c - b);
        let (l1, l2) = (u.length(), w.length());
        if !(l1 > 0.0 && l2 > 0.0) {
            return Err(Error::invalid_parameter(
                "joints",
                format!("two-bone IK needs two bones of non-zero length (got {l1}, {l2})"),
            ));
        }
        let u_hat = u / l1;
        let hinge = matches!(chain.kind(self.lower), Some(JointKind::Hinge { .. }));
        // Current bending normal: the hinge axis, or the plane of the two bones.
        let current = if hinge {
            let h = chain.dof_axis_world(self.lower_dof);
            unit_or(h - h.dot(u_hat) * u_hat, 1e-9)
        } else {
            unit_or(u.cross(w), 1e-12 * l1 * l2)
        };
        let towards = if (c - a).length() > 1e-12 * (l1 + l2) {
            c - a
        } else {
            u
        };
        let solved = two_bone_positions(
            a,
            l1,
            l2,
            target,
            pole,
            towards,
            current.unwrap_or(DVec3::ZERO),
        )?;
        let u_new = (solved.mid - a) / l1;
        let n_new = solved.normal;
        let n_old = current
            .or_else(|| unit_or(n_new - n_new.dot(u_hat) * u_hat, 1e-9))
            .unwrap_or_else(|| u_hat.any_orthonormal_vector());
        // Upper joint: carry (u, n, u x n) onto (u', n', u' x n').
        let from = DMat3::from_cols(u_hat, n_old, u_hat.cross(n_old));
        let n_new = (n_new - n_new.dot(u_new) * u_new).normalize();
        let to = DMat3::from_cols(u_new, n_new, u_new.cross(n_new));
        let swing = DQuat::from_mat3(&(to * from.transpose())).normalize();
        let world = swing * chain.joint_rotation(self.upper);
        chain.set_world_rotation(self.upper, world);
        chain.update();
        // Middle joint: rotate the lower bone onto the solved one.
        let lower_now = chain.effector_position(self.effector) - chain.joint_position(self.lower);
        let lower_new = solved.tip - solved.mid;
        let delta = if hinge {
            let h = chain.dof_axis_world(self.lower_dof);
            let p = lower_now - lower_now.dot(h) * h;
            let q = lower_new - lower_new.dot(h) * h;
            DQuat::from_axis_angle(h, f64::atan2(h.dot(p.cross(q)), p.dot(q)))
        } else {
            match (unit_or(lower_now, 0.0), unit_or(lower_new, 0.0)) {
                (Some(p), Some(q)) => rotation_arc(p, q),
                _ => DQuat::IDENTITY,
            }
        };
        let world = delta * chain.joint_rotation(self.lower);
        chain.set_world_rotation(self.lower, world);
        chain.update();
        let residual = (chain.effector_position(self.effector) - target).length();
        Ok(IkStatus::from_residual(residual, self.params.tolerance, 1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kahan_angle_matches_the_law_of_cosines_on_well_shaped_triangles() {
        for &(x, y, z) in &[
            (1.0, 1.0, 1.0),
            (3.0, 4.0, 5.0),
            (2.0, 0.7, 1.9),
            (0.4, 1.0, 0.9),
        ] {
            let c: f64 = (x * x + y * y - z * z) / (2.0 * x * y);
            assert!((triangle_angle(x, y, z) - c.acos()).abs() < 1e-14);
        }
        assert_eq!(triangle_angle(1.0, 1.0, 2.0), std::f64::consts::PI);
        assert_eq!(triangle_angle(2.0, 1.0, 1.0), 0.0);
    }
}
