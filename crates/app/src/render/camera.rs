//! An orbit camera: it circles a target point at a distance, looking at it.
//!
//! Right-handed, Y up (the project's convention). Yaw turns about the world Y axis, pitch
//! tilts towards the poles and is kept short of them so the view never flips.

use glam::{Mat4, Vec3};

/// Pitch limit, just short of straight up or down, where `look_at` would degenerate.
const MAX_PITCH: f32 = std::f32::consts::FRAC_PI_2 - 0.01;

/// Radians of orbit per point of mouse drag.
const ORBIT_RADIANS_PER_POINT: f32 = 0.008;

/// Shortest and longest allowed distances to the target, in metres.
const DISTANCE_RANGE: (f32, f32) = (1e-3, 1e5);

/// A camera orbiting `target` at `distance`, with spherical angles `yaw` and `pitch`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    /// The point looked at and orbited around, world space.
    pub target: Vec3,
    /// Distance from the eye to the target, metres.
    pub distance: f32,
    /// Angle about the world Y axis, radians; 0 puts the eye on the +Z side of the target.
    pub yaw: f32,
    /// Elevation above the target's horizontal plane, radians, within about +-pi/2.
    pub pitch: f32,
    /// Vertical field of view, radians.
    pub vertical_fov: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        OrbitCamera {
            target: Vec3::ZERO,
            distance: 3.0,
            yaw: 0.6,
            pitch: 0.45,
            vertical_fov: 45f32.to_radians(),
        }
    }
}

impl OrbitCamera {
    /// Unit vector from the target towards the eye.
    pub fn direction_to_eye(&self) -> Vec3 {
        let (sin_yaw, cos_yaw) = self.yaw.sin_cos();
        let (sin_pitch, cos_pitch) = self.pitch.sin_cos();
        Vec3::new(cos_pitch * sin_yaw, sin_pitch, cos_pitch * cos_yaw)
    }

    /// The eye position, world space.
    pub fn eye(&self) -> Vec3 {
        self.target + self.distance * self.direction_to_eye()
    }

    /// Unit vectors pointing right and up on the screen, world space.
    pub fn screen_axes(&self) -> (Vec3, Vec3) {
        let forward = -self.direction_to_eye();
        let right = forward.cross(Vec3::Y).normalize_or(Vec3::X);
        let up = right.cross(forward);
        (right, up)
    }

    /// Turns the camera around the target by a mouse drag of `(dx, dy)` points.
    /// Dragging right turns the scene right; dragging down tilts the view to look from above.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * ORBIT_RADIANS_PER_POINT;
        self.pitch = (self.pitch + dy * ORBIT_RADIANS_PER_POINT).clamp(-MAX_PITCH, MAX_PITCH);
        self.yaw = self.yaw.rem_euclid(std::f32::consts::TAU);
    }

    /// Moves the target (and the eye with it) so the point under the cursor follows a drag
    /// of `(dx, dy)` points in a viewport `viewport_height` points tall.
    pub fn pan(&mut self, dx: f32, dy: f32, viewport_height: f32) {
        if viewport_height <= 0.0 {
            return;
        }
        // World units per point at the target's depth.
        let scale = 2.0 * self.distance * (0.5 * self.vertical_fov).tan() / viewport_height;
        let (right, up) = self.screen_axes();
        self.target += (-dx * right + dy * up) * scale;
    }

    /// Moves closer for positive `scroll` (points of wheel travel), farther for negative.
    pub fn zoom(&mut self, scroll: f32) {
        let factor = (-scroll * 0.0025).exp();
        self.distance = (self.distance * factor).clamp(DISTANCE_RANGE.0, DISTANCE_RANGE.1);
    }

    /// Points the camera at a sphere of `radius` around `center` and backs off until it
    /// fills the view, keeping the current angles.
    pub fn frame_sphere(&mut self, center: Vec3, radius: f32) {
        let radius = if radius.is_finite() && radius > 0.0 {
            radius
        } else {
            1.0
        };
        self.target = center;
        self.distance = (1.15 * radius / (0.5 * self.vertical_fov).sin())
            .clamp(DISTANCE_RANGE.0, DISTANCE_RANGE.1);
    }

    /// World to view matrix.
    pub fn view_matrix(&self) -> Mat4 {
        glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y)
    }

    /// Near and far clip distances, scaled with the orbit distance so depth precision
    /// follows the zoom.
    pub fn clip_range(&self) -> (f32, f32) {
        (self.distance * 0.01, self.distance * 100.0)
    }

    /// View to clip matrix for a viewport of the given width / height, with wgpu's clip
    /// space (depth in `[0, 1]`).
    pub fn projection_matrix(&self, aspect_ratio: f32) -> Mat4 {
        let aspect = if aspect_ratio.is_finite() && aspect_ratio > 0.0 {
            aspect_ratio
        } else {
            1.0
        };
        let (near, far) = self.clip_range();
        glam::camera::rh::proj::directx::perspective(self.vertical_fov, aspect, near, far)
    }

    /// World to clip matrix.
    pub fn view_projection(&self, aspect_ratio: f32) -> Mat4 {
        self.projection_matrix(aspect_ratio) * self.view_matrix()
    }
}
