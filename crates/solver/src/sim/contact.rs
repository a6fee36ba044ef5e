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

fn ball(x: DVec3, center: DVec3, radius: f64) -> (f64, DVec3) {
    let r = x - center;
    let len = r.length();
    let n = if len > 0.0 { r / len } else { DVec3::Y };
    (len - radius, n)
}
