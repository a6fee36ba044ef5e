//! Orbit camera math: orbiting and zooming keep the camera on its sphere around the target,
//! the projection puts the target at the centre of the screen, depth is in wgpu's [0, 1].

use glam::{Vec3, Vec4Swizzles};
use sinew_app::render::OrbitCamera;

fn to_ndc(camera: &OrbitCamera, aspect: f32, point: Vec3) -> Vec3 {
    let clip = camera.view_projection(aspect) * point.extend(1.0);
    clip.xyz() / clip.w
}

#[test]
fn orbit_keeps_the_distance_to_the_target() {
    let mut camera = OrbitCamera {
        target: Vec3::new(0.5, -1.0, 2.0),
        distance: 4.0,
        ..OrbitCamera::default()
    };
    for (dx, dy) in [(10.0, 0.0), (-35.0, 12.0), (400.0, -900.0), (0.0, 5000.0)] {
        camera.orbit(dx, dy);
        let distance = (camera.eye() - camera.target).length();
        assert!((distance - 4.0).abs() < 1e-4, "distance became {distance}");
        assert!(
            camera.pitch.abs() < std::f32::consts::FRAC_PI_2,
            "pitch flipped over a pole"
        );
        assert!(camera.view_matrix().is_finite());
    }
}

#[test]
fn pan_moves_target_and_eye_together() {
    let mut camera = OrbitCamera::default();
    let offset_before = camera.eye() - camera.target;
    camera.pan(30.0, -20.0, 600.0);
    assert!(camera.target.length() > 0.0, "pan did not move the target");
    let offset_after = camera.eye() - camera.target;
    assert!((offset_after - offset_before).length() < 1e-5);
    // A pan moves in the screen plane: no motion along the view direction.
    assert!(camera.target.dot(offset_before.normalize()).abs() < 1e-5);
}

#[test]
fn zoom_changes_only_the_distance() {
    let mut camera = OrbitCamera::default();
    let direction = camera.direction_to_eye();
    camera.zoom(120.0);
    assert!(camera.distance < OrbitCamera::default().distance);
    camera.zoom(-240.0);
    assert!(camera.distance > OrbitCamera::default().distance);
    assert!((camera.direction_to_eye() - direction).length() < 1e-6);
    camera.zoom(1e9);
    assert!(camera.distance > 0.0, "zoom must never reach the target");
}

#[test]
fn projection_maps_the_target_to_the_screen_centre() {
    for (yaw, pitch, aspect) in [
        (0.0, 0.0, 1.0),
        (0.6, 0.45, 1.6),
        (-2.0, -1.2, 0.5),
        (3.0, 1.5, 2.0),
    ] {
        let camera = OrbitCamera {
            target: Vec3::new(1.0, 2.0, -3.0),
            distance: 5.0,
            yaw,
            pitch,
            ..OrbitCamera::default()
        };
        let ndc = to_ndc(&camera, aspect, camera.target);
        assert!(
            ndc.x.abs() < 1e-5 && ndc.y.abs() < 1e-5,
            "target at {ndc:?}"
        );
        assert!(
            ndc.z > 0.0 && ndc.z < 1.0,
            "depth {} outside wgpu's [0, 1]",
            ndc.z
        );
    }
}

#[test]
fn projection_is_right_handed_y_up_with_depth_zero_to_one() {
    let camera = OrbitCamera {
        target: Vec3::ZERO,
        distance: 5.0,
        yaw: 0.0,
        pitch: 0.0,
        ..OrbitCamera::default()
    };
    // The eye is on +Z looking down -Z: +X is right and +Y is up on the screen.
    assert!(to_ndc(&camera, 1.0, Vec3::X).x > 0.0);
    assert!(to_ndc(&camera, 1.0, Vec3::Y).y > 0.0);
    // Nearer points have smaller depth; near and far planes map to 0 and 1.
    let (near, far) = camera.clip_range();
    let eye = camera.eye();
    assert!(to_ndc(&camera, 1.0, Vec3::Z).z < to_ndc(&camera, 1.0, -Vec3::Z).z);
    assert!(to_ndc(&camera, 1.0, eye - Vec3::Z * near).z.abs() < 1e-4);
    assert!((to_ndc(&camera, 1.0, eye - Vec3::Z * far).z - 1.0).abs() < 1e-4);
}

#[test]
fn framing_fits_the_sphere_in_view() {
    let mut camera = OrbitCamera::default();
    camera.frame_sphere(Vec3::new(0.0, 1.0, 0.0), 2.0);
    assert_eq!(camera.target, Vec3::new(0.0, 1.0, 0.0));
    // The sphere's top, seen from the camera, is inside the vertical field of view.
    let (_, up) = camera.screen_axes();
    let top = camera.target + up * 2.0;
    assert!(to_ndc(&camera, 1.0, top).y < 1.0);
    // Degenerate radii fall back to something usable.
    camera.frame_sphere(Vec3::ZERO, f32::NAN);
    assert!(camera.distance.is_finite() && camera.distance > 0.0);
}
