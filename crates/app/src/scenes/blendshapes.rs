//! "Blendshapes": a sphere "head" with three procedural targets and a slider each;
//! `x = b + sum_k w_k (t_k - b)` (delta blendshapes; Lewis et al. 2014, "Practice and
//! theory of blendshape facial models").

use glam::Vec3;
use sinew_geometry::TriMesh;
use sinew_geometry::generate::uv_sphere;
use sinew_geometry::io::gltf_skin::MorphTarget;
use sinew_solver::rig::Blendshapes;

use super::Scene;
use crate::export::{self, GltfExport};

/// Names of the targets, in slider order.
pub const TARGET_NAMES: [&str; 3] = ["Squash", "Nose", "Twist"];

/// The target shapes of a base (a unit-radius sphere around the origin).
pub fn target_shapes(base: &[Vec3]) -> [Vec<Vec3>; 3] {
    let squash = base
        .iter()
        .map(|p| Vec3::new(1.25 * p.x, 0.6 * p.y, 1.25 * p.z))
        .collect();
    let nose_tip = Vec3::new(0.0, 0.0, 1.0);
    let nose = base
        .iter()
        .map(|&p| {
            let d = p.distance(nose_tip);
            p + p.normalize_or_zero() * 0.55 * (-(d * d) / 0.08).exp()
        })
        .collect();
    let twist = base
        .iter()
        .map(|p| {
            let angle = 0.9 * p.y;
            let (s, c) = angle.sin_cos();
            Vec3::new(c * p.x + s * p.z, p.y, -s * p.x + c * p.z)
        })
        .collect();
    [squash, nose, twist]
}

/// The scene.
pub struct BlendshapeScene {
    base: Vec<Vec3>,
    shapes: Option<Blendshapes>,
    weights: [f32; 3],
    animate: bool,
    time: f32,
    out: Vec<Vec3>,
    mesh: TriMesh,
    revision: u64,
    error: Option<String>,
}

impl Default for BlendshapeScene {
    fn default() -> Self {
        Self::new()
    }
}

impl BlendshapeScene {
    /// The scene's name.
    pub const NAME: &'static str = "Blendshapes";

    /// The sphere with the nose half on.
    pub fn new() -> Self {
        let mesh = uv_sphere(1.0, 64, 32).unwrap_or_default();
        let base = mesh.positions_f32();
        let mut shapes = Blendshapes::new(base.len());
        let mut error = None;
        for shape in target_shapes(&base) {
            if let Err(e) = shapes.add_shape(&base, &shape) {
                error = Some(e.to_string());
            }
        }
        let mut scene = BlendshapeScene {
            out: base.clone(),
            base,
            shapes: error.is_none().then_some(shapes),
            weights: [0.0, 0.6, 0.3],
            animate: false,
            time: 0.0,
            mesh,
            revision: 0,
            error,
        };
        scene.apply();
        scene
    }

    /// Sets the weights and evaluates the blend.
    pub fn set_weights(&mut self, weights: [f32; 3]) {
        self.weights = weights;
        self.apply();
    }

    /// The blended positions.
    pub fn positions(&self) -> &[Vec3] {
        &self.out
    }

    fn apply(&mut self) {
        let Some(shapes) = &self.shapes else {
            return;
        };
        match shapes.apply(&self.base, &self.weights, &mut self.out) {
            Ok(()) => {
                for (p, o) in self.mesh.positions_mut().iter_mut().zip(&self.out) {
                    *p = o.as_dvec3();
                }
                self.revision += 1;
            }
            Err(error) => self.error = Some(error.to_string()),
        }
    }
}

impl Scene for BlendshapeScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let mut changed = false;
        for (weight, name) in self.weights.iter_mut().zip(TARGET_NAMES) {
            changed |= ui
                .add(egui::Slider::new(weight, -0.5..=1.5).text(name))
                .changed();
        }
        if ui.button("Reset weights").clicked() {
            self.weights = [0.0; 3];
            changed = true;
        }
        ui.checkbox(&mut self.animate, "Animate the weights with the timeline");
        if changed {
            self.apply();
        }
        ui.label(format!(
            "{} vertices, {} targets",
            self.base.len(),
            TARGET_NAMES.len()
        ));
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, dt: f32) {
        if self.animate && dt > 0.0 {
            self.time += dt;
            let t = self.time;
            self.weights = [
                0.5 + 0.5 * (1.3 * t).sin(),
                0.5 + 0.5 * (0.9 * t + 1.0).sin(),
                0.5 * (0.7 * t).sin(),
            ];
            self.apply();
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn export_offer(&self) -> Option<String> {
        self.shapes.as_ref().map(|shapes| {
            format!(
                "the mesh with its {} morph targets at the current weights",
                shapes.target_count()
            )
        })
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        let shapes = self
            .shapes
            .as_ref()
            .ok_or("the blendshapes did not build, so there is nothing to export")?;
        let base = TriMesh::new(
            self.base.iter().map(|p| p.as_dvec3()).collect(),
            self.mesh.triangles().to_vec(),
        )
        .map_err(|error| error.to_string())?;
        let mut export = export::mesh_export(
            &base,
            "blendshapes",
            format!(
                "{} vertices, morph targets {} at weights {:?}",
                self.base.len(),
                TARGET_NAMES.join(", "),
                self.weights
            ),
        )?;
        let primitive = export
            .document
            .meshes
            .first_mut()
            .and_then(|mesh| mesh.primitives.first_mut())
            .ok_or("the exported document has no primitive")?;
        primitive.targets = (0..shapes.target_count())
            .filter_map(|b| shapes.dense_target(b))
            .map(|(positions, normals)| MorphTarget {
                positions: Some(positions),
                normals,
            })
            .collect();
        export.document.meshes[0].weights = self.weights.to_vec();
        Ok(export)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testing::{max_distance, positions_at, round_trip};

    #[test]
    fn the_export_keeps_the_targets_and_the_current_weights() {
        let mut scene = BlendshapeScene::new();
        scene.set_weights([0.7, -0.2, 1.1]);
        let mut character = round_trip(scene.export_gltf().unwrap());
        // The rest pose of the file applies its default weights: the blend shown.
        let got = positions_at(&mut character, None, 0.0);
        assert!(max_distance(&got, scene.positions()) < 1e-5);
        let targets = &character.scene().instances[0].primitives[0].targets;
        assert_eq!(targets.len(), 3);
    }

    #[test]
    fn weights_blend_linearly_between_the_base_and_the_targets() {
        let mut scene = BlendshapeScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        let targets = target_shapes(&scene.base);
        scene.set_weights([0.0; 3]);
        assert!(
            scene
                .positions()
                .iter()
                .zip(&scene.base)
                .all(|(a, b)| (*a - *b).length() < 1e-6)
        );
        scene.set_weights([1.0, 0.0, 0.0]);
        assert!(
            scene
                .positions()
                .iter()
                .zip(&targets[0])
                .all(|(a, b)| (*a - *b).length() < 1e-5)
        );
        scene.set_weights([0.5, 0.5, 0.0]);
        for ((p, b), (s, n)) in scene
            .positions()
            .iter()
            .zip(&scene.base)
            .zip(targets[0].iter().zip(&targets[1]))
        {
            let expected = *b + 0.5 * (*s - *b) + 0.5 * (*n - *b);
            assert!((*p - expected).length() < 1e-5);
        }
    }
}
