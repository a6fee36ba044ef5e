//! Overlays drawn over (or with) the scene's mesh: lines (bones, cage edges, springs,
//! differential coordinates, the ground grid), points (handles, joints, IK targets) as
//! camera-facing squares, per-vertex scalar colour maps, and the screen-space maths of
//! picking and dragging.
//!
//! Everything here is plain CPU data and maths (unit-tested without a GPU); the
//! pipelines that draw it live in [`super::viewport::ViewportRenderer`].

use glam::{Mat4, Vec2, Vec3, Vec4};

/// One overlay vertex: a world-space position and a linear RGBA colour.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct OverlayVertex {
    /// World-space position.
    pub position: [f32; 3],
    /// Linear RGBA colour (alpha is ignored: overlays are opaque).
    pub color: [f32; 4],
}

impl OverlayVertex {
    /// Shader locations: 0 = position, 1 = colour.
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 2] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4];

    /// The vertex buffer layout of an `OverlayVertex` buffer.
    pub fn buffer_layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<OverlayVertex>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// Shader location 2 of the colour-mapped surface: one linear RGBA colour per mesh vertex.
pub const VERTEX_COLOR_ATTRIBUTES: [wgpu::VertexAttribute; 1] =
    wgpu::vertex_attr_array![2 => Float32x4];

/// The vertex buffer layout of the per-vertex colour buffer (`[f32; 4]` per vertex).
pub fn vertex_color_buffer_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: 16,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &VERTEX_COLOR_ATTRIBUTES,
    }
}

/// A point to draw as a square of `size` pixels, always on top of the mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayPoint {
    /// World-space centre.
    pub position: Vec3,
    /// Linear RGB colour.
    pub color: Vec3,
    /// Side of the square, pixels.
    pub size: f32,
}

/// What a scene adds to the viewport besides its mesh, in world space.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overlay {
    /// Depth-tested line segments, two vertices each.
    pub lines: Vec<OverlayVertex>,
    /// Line segments drawn over everything (skeletons, IK chains), two vertices each.
    pub lines_on_top: Vec<OverlayVertex>,
    /// Points, drawn over everything.
    pub points: Vec<OverlayPoint>,
}

impl Overlay {
    /// Empties the overlay, keeping its capacity.
    pub fn clear(&mut self) {
        self.lines.clear();
        self.lines_on_top.clear();
        self.points.clear();
    }

    /// Adds a depth-tested segment from `a` to `b`.
    pub fn line(&mut self, a: Vec3, b: Vec3, color: Vec3) {
        self.lines.push(vertex(a, color));
        self.lines.push(vertex(b, color));
    }

    /// Adds a segment drawn over everything.
    pub fn line_on_top(&mut self, a: Vec3, b: Vec3, color: Vec3) {
        self.lines_on_top.push(vertex(a, color));
        self.lines_on_top.push(vertex(b, color));
    }

    /// Adds a point of `size` pixels.
    pub fn point(&mut self, position: Vec3, color: Vec3, size: f32) {
        self.points.push(OverlayPoint {
            position,
            color,
            size,
        });
    }

    /// Adds the edges of the triangles over `positions` (each undirected edge once),
    /// depth-tested.
    pub fn triangle_edges(&mut self, positions: &[Vec3], triangles: &[[u32; 3]], color: Vec3) {
        let mut edges: Vec<(u32, u32)> = triangles
            .iter()
            .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
            .map(|(i, j)| (i.min(j), i.max(j)))
            .collect();
        edges.sort_unstable();
        edges.dedup();
        for (i, j) in edges {
            if let (Some(&a), Some(&b)) = (positions.get(i as usize), positions.get(j as usize)) {
                self.line(a, b, color);
            }
        }
    }

    /// Adds a square grid on the plane `y = height`, centred on `(center_x, center_z)`,
    /// `cells` cells a side of `spacing` metres, with the two centre lines brighter.
    pub fn ground_grid(&mut self, center: Vec2, height: f32, cells: u32, spacing: f32) {
        let half = 0.5 * cells as f32 * spacing;
        let dim = Vec3::splat(0.32);
        let bright = Vec3::splat(0.55);
        for k in 0..=cells {
            let offset = -half + k as f32 * spacing;
            let color = if 2 * k == cells { bright } else { dim };
            self.line(
                Vec3::new(center.x + offset, height, center.y - half),
                Vec3::new(center.x + offset, height, center.y + half),
                color,
            );
            self.line(
                Vec3::new(center.x - half, height, center.y + offset),
                Vec3::new(center.x + half, height, center.y + offset),
                color,
            );
        }
    }
}

fn vertex(position: Vec3, color: Vec3) -> OverlayVertex {
    OverlayVertex {
        position: position.to_array(),
        color: color.extend(1.0).to_array(),
    }
}

/// Grid spacing for a scene of about `size` metres: a power of ten, so that the grid
/// has between about 5 and 50 cells across the scene.
pub fn grid_spacing(size: f32) -> f32 {
    if !(size.is_finite() && size > 0.0) {
        return 1.0;
    }
    10f32.powf((size / 5.0).log10().floor())
}

/// Camera-facing squares for `points` as a triangle list (six vertices a point).
/// `right` and `up` are the camera's world-space screen axes, `eye` its position, and
/// `pixel_scale` the world size of one pixel at unit distance from the eye
/// (`2 tan(fov / 2) / viewport height`).
pub fn point_sprites(
    points: &[OverlayPoint],
    right: Vec3,
    up: Vec3,
    eye: Vec3,
    pixel_scale: f32,
    out: &mut Vec<OverlayVertex>,
) {
    for point in points {
        let half = 0.5 * point.size * pixel_scale * (point.position - eye).length();
        let (r, u) = (right * half, up * half);
        let corners = [
            point.position - r - u,
            point.position + r - u,
            point.position + r + u,
            point.position - r + u,
        ];
        for index in [0, 1, 2, 0, 2, 3] {
            out.push(vertex(corners[index], point.color));
        }
    }
}

/// A per-vertex scalar field to show as colours, with the value range of the legend.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarField {
    /// What the values are ("weight of bone 1", "geodesic distance, m").
    pub label: String,
    /// One value per mesh vertex.
    pub values: Vec<f32>,
    /// The value shown at the bottom of the colour scale.
    pub min: f32,
    /// The value shown at the top of the colour scale.
    pub max: f32,
    /// Draw dark bands every `1 / bands` of the range (isolines); 0 for none.
    pub bands: u32,
}

impl ScalarField {
    /// A field over `values` with the range taken from their finite minimum and maximum.
    pub fn auto_range(label: impl Into<String>, values: Vec<f32>) -> Self {
        let (min, max) = values
            .iter()
            .filter(|v| v.is_finite())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        let (min, max) = if min <= max { (min, max) } else { (0.0, 1.0) };
        ScalarField {
            label: label.into(),
            values,
            min,
            max,
            bands: 0,
        }
    }

    /// `values[v]` mapped into `[0, 1]` by the range (clamped; NaN gives 0).
    pub fn normalized(&self, v: usize) -> f32 {
        let value = self.values.get(v).copied().unwrap_or(f32::NAN);
        normalize(value, self.min, self.max)
    }

    /// Fills `out` with one linear RGBA colour per value. The alpha channel carries the
    /// isoline coordinate `t * bands` for the fragment shader (negative: no isolines).
    pub fn fill_colors(&self, out: &mut Vec<[f32; 4]>) {
        out.clear();
        out.extend((0..self.values.len()).map(|v| {
            let t = self.normalized(v);
            let band = if self.bands > 0 {
                t * self.bands as f32
            } else {
                -1.0
            };
            colormap(t).extend(band).to_array()
        }));
    }
}

/// `value` mapped from `[min, max]` into `[0, 1]`, clamped; NaN and an empty range give 0.
pub fn normalize(value: f32, min: f32, max: f32) -> f32 {
    let span = max - min;
    if !(value.is_finite() && span.is_finite() && span > 0.0) {
        return 0.0;
    }
    ((value - min) / span).clamp(0.0, 1.0)
}

/// The colour map of every scalar field: a blue-cyan-green-yellow-red ramp (in the
/// spirit of "jet"/"turbo", five linear pieces), returned as linear RGB in `[0, 1]`.
/// `t` is clamped to `[0, 1]`.
pub fn colormap(t: f32) -> Vec3 {
    const STOPS: [[f32; 3]; 5] = [
        [0.05, 0.10, 0.60],
        [0.00, 0.55, 0.85],
        [0.10, 0.75, 0.20],
        [0.95, 0.85, 0.10],
        [0.85, 0.08, 0.05],
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let scaled = t * (STOPS.len() - 1) as f32;
    let i = (scaled.floor() as usize).min(STOPS.len() - 2);
    let f = scaled - i as f32;
    Vec3::from(STOPS[i]).lerp(Vec3::from(STOPS[i + 1]), f)
}

/// Where world point `p` lands in a viewport of `size` pixels (origin top-left, y down),
/// with its clip-space depth; `None` behind the eye.
pub fn project(view_projection: Mat4, size: Vec2, p: Vec3) -> Option<(Vec2, f32)> {
    let clip = view_projection * p.extend(1.0);
    if clip.w <= 1e-6 {
        return None;
    }
    let ndc = clip.truncate() / clip.w;
    Some((
        Vec2::new((ndc.x * 0.5 + 0.5) * size.x, (0.5 - ndc.y * 0.5) * size.y),
        ndc.z,
    ))
}

/// The index of the point of `points` whose projection is nearest `cursor` (pixels,
/// viewport coordinates), if it is within `radius` pixels. Points behind the eye are
/// skipped; among points at equal screen distance the nearer one to the eye wins.
pub fn pick_nearest(
    view_projection: Mat4,
    size: Vec2,
    points: &[Vec3],
    cursor: Vec2,
    radius: f32,
) -> Option<usize> {
    let mut best: Option<(usize, f32, f32)> = None;
    for (index, &p) in points.iter().enumerate() {
        let Some((screen, depth)) = project(view_projection, size, p) else {
            continue;
        };
        let distance = screen.distance(cursor);
        if distance > radius {
            continue;
        }
        let better = match best {
            None => true,
            Some((_, d, z)) => distance < d - 1e-3 || (distance <= d + 1e-3 && depth < z),
        };
        if better {
            best = Some((index, distance, depth));
        }
    }
    best.map(|(index, _, _)| index)
}

/// The world-space ray through `cursor` (pixels in a viewport of `size`): origin on the
/// near plane and unit direction. `None` if the matrix is singular.
pub fn cursor_ray(view_projection: Mat4, size: Vec2, cursor: Vec2) -> Option<(Vec3, Vec3)> {
    if size.x <= 0.0 || size.y <= 0.0 {
        return None;
    }
    let inverse = view_projection.inverse();
    if !inverse.is_finite() {
        return None;
    }
    let ndc = Vec2::new(2.0 * cursor.x / size.x - 1.0, 1.0 - 2.0 * cursor.y / size.y);
    let unproject = |z: f32| {
        let h: Vec4 = inverse * Vec4::new(ndc.x, ndc.y, z, 1.0);
        h.truncate() / h.w
    };
    let near = unproject(0.0);
    let far = unproject(1.0);
    let direction = (far - near).normalize_or_zero();
    if !near.is_finite() || direction == Vec3::ZERO {
        return None;
    }
    Some((near, direction))
}

/// Where the ray through `cursor` meets the plane through `anchor` with normal
/// `plane_normal` (the camera's viewing direction: a camera-facing plane). Dragging a
/// handle there keeps it at its depth while it follows the cursor exactly.
pub fn drag_point(
    view_projection: Mat4,
    size: Vec2,
    cursor: Vec2,
    anchor: Vec3,
    plane_normal: Vec3,
) -> Option<Vec3> {
    let (origin, direction) = cursor_ray(view_projection, size, cursor)?;
    let denominator = direction.dot(plane_normal);
    if denominator.abs() < 1e-6 {
        return None;
    }
    let t = (anchor - origin).dot(plane_normal) / denominator;
    let hit = origin + t * direction;
    hit.is_finite().then_some(hit)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> (Mat4, Vec2) {
        let size = Vec2::new(800.0, 600.0);
        let view =
            glam::camera::rh::view::look_at_mat4(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y);
        let proj = glam::camera::rh::proj::directx::perspective(0.8, size.x / size.y, 0.1, 100.0);
        (proj * view, size)
    }

    #[test]
    fn the_origin_projects_to_the_viewport_centre() {
        let (vp, size) = camera();
        let (screen, depth) = project(vp, size, Vec3::ZERO).expect("in front");
        assert!((screen - Vec2::new(400.0, 300.0)).length() < 1e-3);
        assert!(depth > 0.0 && depth < 1.0);
        // +y in the world is up on the screen (smaller pixel y).
        let (above, _) = project(vp, size, Vec3::Y).expect("in front");
        assert!(above.y < 300.0);
        assert!(project(vp, size, Vec3::new(0.0, 0.0, 10.0)).is_none());
    }

    #[test]
    fn picking_takes_the_nearest_projection_within_the_radius() {
        let (vp, size) = camera();
        let points = [
            Vec3::new(-1.0, 0.0, 0.0),
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
        ];
        let (target, _) = project(vp, size, points[2]).expect("in front");
        assert_eq!(
            pick_nearest(vp, size, &points, target + Vec2::new(3.0, -2.0), 10.0),
            Some(2)
        );
        assert_eq!(
            pick_nearest(vp, size, &points, Vec2::new(400.0, 300.0), 10.0),
            Some(1)
        );
        assert_eq!(
            pick_nearest(vp, size, &points, Vec2::new(5.0, 5.0), 10.0),
            None
        );
        // Two points on one ray: the nearer to the eye wins.
        let stacked = [Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.0, 0.0, 2.0)];
        assert_eq!(
            pick_nearest(vp, size, &stacked, Vec2::new(400.0, 300.0), 5.0),
            Some(1)
        );
    }

    #[test]
    fn a_dragged_point_reprojects_under_the_cursor_at_its_depth() {
        let (vp, size) = camera();
        let anchor = Vec3::new(0.3, -0.2, 1.0);
        let forward = Vec3::new(0.0, 0.0, -1.0);
        let cursor = Vec2::new(612.0, 141.0);
        let moved = drag_point(vp, size, cursor, anchor, forward).expect("hit");
        assert!(
            (moved.z - anchor.z).abs() < 1e-4,
            "stays in the camera-facing plane"
        );
        let (screen, _) = project(vp, size, moved).expect("in front");
        assert!((screen - cursor).length() < 1e-2, "{screen} vs {cursor}");
        // No motion of the cursor: the anchor itself.
        let (at, _) = project(vp, size, anchor).expect("in front");
        let same = drag_point(vp, size, at, anchor, forward).expect("hit");
        assert!((same - anchor).length() < 1e-4);
    }

    #[test]
    fn the_colour_map_runs_from_blue_to_red_and_clamps() {
        let low = colormap(0.0);
        let high = colormap(1.0);
        assert!(low.z > low.x && high.x > high.z);
        assert_eq!(colormap(-3.0), low);
        assert_eq!(colormap(7.0), high);
        assert_eq!(colormap(f32::NAN), low);
        // Continuous at the stops.
        let a = colormap(0.25 - 1e-4);
        let b = colormap(0.25 + 1e-4);
        assert!((a - b).length() < 1e-2);
    }

    #[test]
    fn scalar_fields_normalize_over_their_range() {
        let field = ScalarField::auto_range("x", vec![2.0, 4.0, f32::NAN, 3.0]);
        assert_eq!((field.min, field.max), (2.0, 4.0));
        assert_eq!(field.normalized(0), 0.0);
        assert_eq!(field.normalized(1), 1.0);
        assert_eq!(field.normalized(2), 0.0);
        assert!((field.normalized(3) - 0.5).abs() < 1e-6);
        let mut colors = Vec::new();
        field.fill_colors(&mut colors);
        assert_eq!(colors.len(), 4);
        assert_eq!(colors[1][..3], colormap(1.0).to_array());
        assert_eq!(colors[1][3], -1.0, "no isolines");
        let banded = ScalarField { bands: 4, ..field };
        banded.fill_colors(&mut colors);
        assert!(
            (colors[3][3] - 2.0).abs() < 1e-6,
            "isoline coordinate t * bands"
        );
    }

    #[test]
    fn sprites_are_six_vertices_of_the_requested_pixel_size() {
        let points = [OverlayPoint {
            position: Vec3::new(0.0, 0.0, -2.0),
            color: Vec3::X,
            size: 10.0,
        }];
        let mut out = Vec::new();
        point_sprites(&points, Vec3::X, Vec3::Y, Vec3::ZERO, 0.01, &mut out);
        assert_eq!(out.len(), 6);
        // Half side = 0.5 * 10 px * 0.01 * distance 2 = 0.1.
        assert!((out[1].position[0] - 0.1).abs() < 1e-6);
        assert!((out[0].position[1] + 0.1).abs() < 1e-6);
    }

    #[test]
    fn grid_spacing_is_a_power_of_ten_giving_a_readable_grid() {
        assert_eq!(grid_spacing(2.0), 0.1);
        assert_eq!(grid_spacing(10.0), 1.0);
        assert_eq!(grid_spacing(f32::NAN), 1.0);
        let mut overlay = Overlay::default();
        overlay.ground_grid(Vec2::ZERO, 0.0, 10, 0.5);
        assert_eq!(overlay.lines.len(), 2 * 2 * 11);
        assert!(overlay.lines.iter().all(|v| v.position[1] == 0.0));
    }
}
