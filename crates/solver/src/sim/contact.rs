//! Contact with static shapes: a ground plane, spheres and capsules, with restitution and
//! Coulomb friction.
//!
//! After each (sub)step every free particle is tested against every collider. A particle
//! inside a shape (signed distance `phi < 0`, outward normal `n`) is projected to the
//! surface, and its velocity `v = v_n n + v_t` is changed only if it approaches
//! (`v_n < 0`):
//!
//! ```text
//! v_n' = -e v_n                                        (restitution e in [0, 1])
//! v_t' = v_t max(0, 1 - mu (1 + e) |v_n| / |v_t|)      (Coulomb friction mu >= 0)
//! ```
//!
//! The tangential impulse is at most `mu` times the normal impulse `(1 + e) |v_n|`, and
//! stops the sliding entirely when that is enough (static friction): the velocity-level
//! friction model of Bridson, Fedkiw and Anderson 2002 ("Robust treatment of collisions,
//! contact and friction for cloth animation", section 7.2).
//!
//! Shapes may overlap (the capsules of a body meet at its joints), and pushing a
//! particle out of one can push it into the next; [`resolve_all`] therefore sweeps the
//! colliders again while a sweep moved the particle, up to [`CONTACT_PASSES`] sweeps.

use glam::DVec3;

use crate::error::{Error, Result};

/// A collision shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// The half-space behind the plane through `point` with outward `normal` (unit).
    Plane {
        /// A point on the plane.
        point: DVec3,
        /// Outward unit normal.
        normal: DVec3,
    },
    /// A solid ball.
    Sphere {
        /// Centre.
        center: DVec3,
        /// Radius (m).
        radius: f64,
    },
    /// All points within `radius` of the segment `a b`.
    Capsule {
        /// One end of the axis.
        a: DVec3,
        /// The other end.
        b: DVec3,
        /// Radius (m).
        radius: f64,
    },
}

/// A static collider: a shape with restitution and friction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Collider {
    /// The shape.
    pub shape: Shape,
    /// Coefficient of restitution in `[0, 1]` (0: no bounce). Default 0.
    pub restitution: f64,
    /// Coulomb friction coefficient `>= 0`. Default 0.5.
    pub friction: f64,
}

impl Collider {
    /// A collider with restitution 0 and friction 0.5, after checking the shape: a
    /// normal that is not finite and non-zero (normalized here), a radius that is not
    /// positive, non-finite points.
    pub fn new(shape: Shape) -> Result<Self> {
        let shape = match shape {
            Shape::Plane { point, normal } => {
                let n = normal.normalize_or_zero();
                if n == DVec3::ZERO || !point.is_finite() {
                    return Err(Error::invalid_parameter(
                        "plane",
                        "needs a finite point and a non-zero finite normal",
                    ));
                }
                Shape::Plane { point, normal: n }
            }
            Shape::Sphere { center, radius } => {
                if !(center.is_finite() && radius.is_finite() && radius > 0.0) {
                    return Err(Error::invalid_parameter(
                        "sphere",
                        "needs a finite centre and a positive radius",
                    ));
                }
                shape
            }
            Shape::Capsule { a, b, radius } => {
                if !(a.is_finite() && b.is_finite() && radius.is_finite() && radius > 0.0) {
                    return Err(Error::invalid_parameter(
                        "capsule",
                        "needs finite end points and a positive radius",
                    ));
                }
                shape
            }
        };
        Ok(Collider {
            shape,
            restitution: 0.0,
            friction: 0.5,
        })
    }

    /// Sets restitution and friction, checking their ranges.
    pub fn with_material(mut self, restitution: f64, friction: f64) -> Result<Self> {
        if !(0.0..=1.0).contains(&restitution) {
            return Err(Error::invalid_parameter(
                "restitution",
                format!("must be in [0, 1], got {restitution}"),
            ));
        }
        if !(friction.is_finite() && friction >= 0.0) {
            return Err(Error::invalid_parameter(
                "friction",
                format!("must be non-negative and finite, got {friction}"),
            ));
        }
        self.restitution = restitution;
        self.friction = friction;
        Ok(self)
    }

    /// Axis-aligned bounds `(min, max)` of the shape; `None` for a plane, which is
    /// unbounded.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        match self.shape {
            Shape::Plane { .. } => None,
            Shape::Sphere { center, radius } => Some((center - radius, center + radius)),
            Shape::Capsule { a, b, radius } => Some((a.min(b) - radius, a.max(b) + radius)),
        }
    }

    /// Signed distance of `x` to the shape's surface and the outward normal there.
    pub fn signed_distance(&self, x: DVec3) -> (f64, DVec3) {
        match self.shape {
            Shape::Plane { point, normal } => ((x - point).dot(normal), normal),
            Shape::Sphere { center, radius } => ball(x, center, radius),
            Shape::Capsule { a, b, radius } => {
                let ab = b - a;
                let len2 = ab.length_squared();
                let t = if len2 > 0.0 {
                    ((x - a).dot(ab) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                ball(x, a + t * ab, radius)
            }
        }
    }

    /// Projects a particle inside the shape to its surface and applies restitution and
    /// friction to its velocity (see the module documentation). Returns whether it was
    /// in contact.
    pub fn resolve(&self, x: &mut DVec3, v: &mut DVec3) -> bool {
        let (phi, n) = self.signed_distance(*x);
        if phi >= 0.0 {
            return false;
        }
        *x -= phi * n;
        let vn = v.dot(n);
        if vn < 0.0 {
            let vt = *v - vn * n;
            let normal_impulse = (1.0 + self.restitution) * -vn;
            let speed = vt.length();
            let keep = if speed > 0.0 {
                (1.0 - self.friction * normal_impulse / speed).max(0.0)
            } else {
                0.0
            };
            *v = -self.restitution * vn * n + keep * vt;
        }
        true
    }
}

/// The most sweeps [`resolve_all`] makes over the colliders for one particle.
pub const CONTACT_PASSES: usize = 4;

/// Resolves one particle against every collider ([`Collider::resolve`]), sweeping the
/// list again while the last sweep found a contact, at most [`CONTACT_PASSES`] times, so
/// a particle pushed from one shape into an overlapping one is pushed out again.
/// Returns whether any collider touched it.
pub fn resolve_all(colliders: &[Collider], x: &mut DVec3, v: &mut DVec3) -> bool {
    let mut any = false;
    for _ in 0..CONTACT_PASSES {
        let mut hit = false;
        for c in colliders {
            hit |= c.resolve(x, v);
        }
        any |= hit;
        if !hit || colliders.len() == 1 {
            break;
        }
    }
    any
}

/// [`resolve_all`] for a particle that only the colliders of bit set `near` (bit `k`:
/// `colliders[k]`, the first 64) can touch where it stands: a first sweep over those,
/// and only when one of them moved it, the sweeps of [`resolve_all`] over every
/// collider (the push may have carried it towards others). A particle outside all the
/// near ones is left untouched, as [`resolve_all`] would leave it.
pub fn resolve_near(colliders: &[Collider], near: u64, x: &mut DVec3, v: &mut DVec3) -> bool {
    let mut hit = false;
    for (k, c) in colliders.iter().enumerate().take(64) {
        if near & (1 << k) != 0 {
            hit |= c.resolve(x, v);
        }
    }
    if hit && colliders.len() > 1 {
        resolve_all(colliders, x, v);
    }
    hit
}

fn ball(x: DVec3, center: DVec3, radius: f64) -> (f64, DVec3) {
    let r = x - center;
    let len = r.length();
    let n = if len > 0.0 { r / len } else { DVec3::Y };
    (len - radius, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn capsule(a: DVec3, b: DVec3, radius: f64) -> Collider {
        Collider::new(Shape::Capsule { a, b, radius }).unwrap()
    }

    /// Two capsules meeting at a right angle, as at a knee: a particle pushed out of one
    /// into the other ends outside both.
    #[test]
    fn overlapping_shapes_are_resolved_together() {
        let colliders = [
            capsule(DVec3::ZERO, DVec3::X, 0.2),
            capsule(DVec3::new(0.1, 0.0, 0.0), DVec3::new(0.1, 1.0, 0.0), 0.2),
        ];
        let mut worst: f64 = 0.0;
        for i in 0..20 {
            for j in 0..20 {
                let mut x = DVec3::new(-0.1 + 0.02 * i as f64, -0.1 + 0.02 * j as f64, 0.05);
                let mut v = DVec3::new(0.0, 0.0, -1.0);
                let mut near_x = x;
                let mut near_v = v;
                resolve_all(&colliders, &mut x, &mut v);
                resolve_near(&colliders, 0b11, &mut near_x, &mut near_v);
                for c in &colliders {
                    worst = worst.min(c.signed_distance(x).0);
                    worst = worst.min(c.signed_distance(near_x).0);
                }
            }
        }
        assert!(worst > -1e-9, "left {worst} inside");
    }

    #[test]
    fn bounds_hold_the_shapes() {
        let c = capsule(DVec3::new(1.0, 2.0, 3.0), DVec3::new(-1.0, 0.0, 3.5), 0.5);
        let (lo, hi) = c.bounds().unwrap();
        assert_eq!(lo, DVec3::new(-1.5, -0.5, 2.5));
        assert_eq!(hi, DVec3::new(1.5, 2.5, 4.0));
        let plane = Collider::new(Shape::Plane {
            point: DVec3::ZERO,
            normal: DVec3::Y,
        })
        .unwrap();
        assert!(plane.bounds().is_none());
        // A particle outside the near set's shapes is untouched.
        let mut x = DVec3::new(5.0, 5.0, 5.0);
        let mut v = DVec3::ONE;
        assert!(!resolve_near(&[c], 0b1, &mut x, &mut v));
        assert_eq!((x, v), (DVec3::new(5.0, 5.0, 5.0), DVec3::ONE));
    }
}
