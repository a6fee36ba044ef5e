//! Measures of a skinned pose that the rigging lectures plot.
//!
//! [`mean_ring_radius`]: the mean distance of a ring of vertices from the joint it wraps,
//! after skinning. Linear blend skinning averages rotation matrices, which shrinks a
//! twisted or bent joint (the "candy wrapper" and elbow collapse; Kavan, Collins, Zara
//! and O'Sullivan 2008, "Geometric skinning with approximate dual quaternion
//! blending", figure 1); dual quaternion skinning keeps the ring's radius. Comparing the
//! two radii with the rest radius measures the volume loss.

use glam::Vec3;

use crate::error::{Error, Result};

/// The mean of `|posed_v - center|` over the vertices `v` whose rest position lies within
/// `half_width` of the plane through `plane_point` with unit normal `plane_normal`
/// (`|(rest_v - plane_point) . plane_normal| < half_width`), or `None` when no vertex is
/// in that band.
///
/// Errors: [`Error::DimensionMismatch`] when `posed` and `rest` differ in length,
/// [`Error::InvalidParameter`] for a normal that is not unit length or a band width that
/// is not positive and finite.
pub fn mean_ring_radius(
    rest: &[Vec3],
    posed: &[Vec3],
    plane_point: Vec3,
    plane_normal: Vec3,
    half_width: f32,
    center: Vec3,
) -> Result<Option<f32>> {
    if posed.len() != rest.len() {
        return Err(Error::DimensionMismatch {
            what: "posed positions (one per rest vertex)",
            expected: rest.len(),
            got: posed.len(),
        });
    }
    let unit = (plane_normal.length() - 1.0).abs() < 1e-4;
    if !unit {
        return Err(Error::invalid_parameter(
            "plane_normal",
            format!("{plane_normal} is not a unit vector"),
        ));
    }
    if !(half_width.is_finite() && half_width > 0.0) {
        return Err(Error::invalid_parameter(
            "half_width",
            format!("{half_width} is not a positive width"),
        ));
    }
    let (mut sum, mut count) = (0.0f32, 0usize);
    for (r, p) in rest.iter().zip(posed) {
        if (*r - plane_point).dot(plane_normal).abs() < half_width {
            sum += (*p - center).length();
            count += 1;
        }
    }
    Ok((count > 0).then(|| sum / count as f32))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rings of radius 0.2 around the x axis at x = 0, 0.5 and 1.
    fn rings() -> Vec<Vec3> {
        let mut points = Vec::new();
        for x in [0.0f32, 0.5, 1.0] {
            for k in 0..16 {
                let a = k as f32 * std::f32::consts::TAU / 16.0;
                points.push(Vec3::new(x, 0.2 * a.cos(), 0.2 * a.sin()));
            }
        }
        points
    }

    #[test]
    fn the_radius_of_the_selected_ring_follows_the_pose() {
        let rest = rings();
        let at_rest = mean_ring_radius(
            &rest,
            &rest,
            Vec3::new(0.5, 0.0, 0.0),
            Vec3::X,
            0.05,
            Vec3::new(0.5, 0.0, 0.0),
        );
        assert!((at_rest.unwrap().unwrap() - 0.2).abs() < 1e-6);
        // Shrink the middle ring to half its radius (an LBS collapse) and move it.
        let shift = Vec3::new(0.0, 1.0, 2.0);
        let posed: Vec<Vec3> = rest
            .iter()
            .map(|p| {
                if (p.x - 0.5).abs() < 1e-6 {
                    Vec3::new(0.5, 0.5 * p.y, 0.5 * p.z) + shift
                } else {
                    *p
                }
            })
            .collect();
        let centre = Vec3::new(0.5, 0.0, 0.0) + shift;
        let shrunk = mean_ring_radius(
            &rest,
            &posed,
            Vec3::new(0.5, 0.0, 0.0),
            Vec3::X,
            0.05,
            centre,
        );
        assert!((shrunk.unwrap().unwrap() - 0.1).abs() < 1e-6);
        // No vertex in the band.
        assert_eq!(
            mean_ring_radius(
                &rest,
                &rest,
                Vec3::new(0.25, 0.0, 0.0),
                Vec3::X,
                0.05,
                Vec3::ZERO
            )
            .unwrap(),
            None
        );
    }

    #[test]
    fn bad_input_is_an_error() {
        let rest = rings();
        assert!(mean_ring_radius(&rest, &rest[1..], Vec3::ZERO, Vec3::X, 0.1, Vec3::ZERO).is_err());
        assert!(
            mean_ring_radius(
                &rest,
                &rest,
                Vec3::ZERO,
                Vec3::new(2.0, 0.0, 0.0),
                0.1,
                Vec3::ZERO
            )
            .is_err()
        );
        assert!(mean_ring_radius(&rest, &rest, Vec3::ZERO, Vec3::X, f32::NAN, Vec3::ZERO).is_err());
    }
}
