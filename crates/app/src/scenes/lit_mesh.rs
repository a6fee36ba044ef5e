//! "Lit mesh": a procedural mesh under the viewport's light, turning slowly when
//! animated. It also exercises the per-frame upload path ("Breathe" moves every vertex
//! each frame) and buffer re-creation (the resolution slider changes the vertex count).

use glam::{DVec3, Mat4};
use sinew_geometry::TriMesh;

use super::Scene;
use super::default_mesh::wavy_sheet;
use sinew_geometry::generate::torus;

/// Extensions of the static meshes the scene opens (tet meshes show their boundary;
/// glTF files go to the glTF viewer, which plays their clips).
pub const MESH_EXTENSIONS: &[&str] = &["obj", "off", "mesh", "msh"];

/// Parses a static triangle mesh (or a tet mesh's boundary) from a file's bytes, by the
/// extension of `name`.
pub fn parse_mesh_file(name: &str, bytes: &[u8]) -> Result<TriMesh, String> {
    use sinew_geometry::io;
    let extension = super::extension_of(name);
    let mixed = |parsed: sinew_geometry::Result<io::MixedMesh>| {
        parsed
            .and_then(io::MixedMesh::into_mesh)
            .map(io::Mesh::into_tri_mesh)
    };
    let mesh = match extension.as_str() {
        "obj" => io::obj::parse(bytes),
        "off" => io::off::parse(bytes),
        "gltf" | "glb" => io::gltf::parse(bytes, &io::gltf::GltfReadOptions::default()),
        "mesh" => mixed(io::medit::parse(bytes)),
        "msh" => mixed(io::gmsh::parse(bytes)),
        other => return Err(format!("unsupported mesh format .{other}")),
    }
    .map_err(|error| error.to_string())?;
    if mesh.vertex_count() == 0 || mesh.triangle_count() == 0 {
        return Err(format!("{name} has no triangles to show"));
    }
    Ok(mesh)
}

/// Which procedural mesh the scene shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LitShape {
    /// A closed torus around the Y axis.
    Torus,
    /// An open, wavy square sheet (shows two-sided lighting).
    WavySheet,
}

impl LitShape {
    /// Every shape, in the order of the selector.
    pub const ALL: [LitShape; 2] = [LitShape::Torus, LitShape::WavySheet];

    /// The label in the selector.
    pub fn label(self) -> &'static str {
        match self {
            LitShape::Torus => "Torus",
            LitShape::WavySheet => "Wavy sheet (open)",
        }
    }
}

/// A procedural mesh, lit, optionally spinning about Y and breathing along its normals.
pub struct LitMeshScene {
    shape: LitShape,
    /// Segments around the torus ring, or cells along the sheet's side.
    resolution: usize,
    /// Turn about Y over time.
    animate: bool,
    /// Spin speed when animated, radians per second.
    spin_speed: f32,
    /// Current turn about Y, radians.
    spin_angle: f32,
    /// Displace the vertices along their normals over time.
    breathe: bool,
    /// Seconds since breathing started.
    breathe_time: f64,
    rest_positions: Vec<DVec3>,
    rest_normals: Vec<DVec3>,
    mesh: TriMesh,
    revision: u64,
    build_error: Option<String>,
    /// The file shown, when one was opened.
    file: Option<String>,
}

impl Default for LitMeshScene {
    fn default() -> Self {
        Self::new()
    }
}

impl LitMeshScene {
    /// The scene's name.
    pub const NAME: &'static str = "Lit mesh";

    /// A torus, animated.
    pub fn new() -> Self {
        let mut scene = LitMeshScene {
            shape: LitShape::Torus,
            resolution: 48,
            animate: true,
            spin_speed: 0.35,
            spin_angle: 0.0,
            breathe: false,
            breathe_time: 0.0,
            rest_positions: Vec::new(),
            rest_normals: Vec::new(),
            mesh: TriMesh::default(),
            revision: 0,
            build_error: None,
            file: None,
        };
        scene.rebuild();
        scene
    }

    /// Builds the mesh for the current shape and resolution.
    fn rebuild(&mut self) {
        let built = match self.shape {
            LitShape::Torus => torus(1.0, 0.38, self.resolution, (self.resolution / 2).max(3)),
            LitShape::WavySheet => wavy_sheet(2.4, self.resolution, 0.25),
        };
        match built {
            Ok(mesh) => {
                self.rest_positions = mesh.positions().to_vec();
                self.rest_normals = mesh.vertex_normals();
                self.mesh = mesh;
                self.build_error = None;
            }
            Err(error) => {
                log::error!("could not build the {} mesh: {error}", self.shape.label());
                self.build_error = Some(error.to_string());
            }
        }
        self.breathe_time = 0.0;
        self.revision += 1;
    }

    /// Moves the vertices along their rest normals by a travelling wave.
    fn apply_breathing(&mut self) {
        let t = self.breathe_time;
        for ((position, rest), normal) in self
            .mesh
            .positions_mut()
            .iter_mut()
            .zip(&self.rest_positions)
            .zip(&self.rest_normals)
        {
            let phase = 3.0 * rest.y + 2.0 * rest.x;
            *position = *rest + *normal * (0.06 * (2.5 * t + phase).sin());
        }
        self.revision += 1;
    }
}

impl Scene for LitMeshScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn error(&self) -> Option<&str> {
        self.build_error.as_deref()
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        let mut changed = false;
        egui::ComboBox::from_label("Shape")
            .selected_text(self.shape.label())
            .show_ui(ui, |ui| {
                for shape in LitShape::ALL {
                    changed |= ui
                        .selectable_value(&mut self.shape, shape, shape.label())
                        .changed();
                }
            });
        changed |= ui
            .add(egui::Slider::new(&mut self.resolution, 4..=256).text("Resolution"))
            .changed();
        if changed {
            self.rebuild();
        }
        ui.checkbox(&mut self.animate, "Animate (spin)");
        ui.add_enabled(
            self.animate,
            egui::Slider::new(&mut self.spin_speed, 0.0..=3.0).text("Spin, rad/s"),
        );
        if ui
            .checkbox(&mut self.breathe, "Breathe (moves every vertex)")
            .changed()
            && !self.breathe
        {
            // Back to the rest shape.
            self.breathe_time = 0.0;
            if self.mesh.set_positions(&self.rest_positions).is_ok() {
                self.revision += 1;
            }
        }
        ui.label(format!(
            "{} vertices, {} triangles",
            self.mesh.vertex_count(),
            self.mesh.triangle_count()
        ));
        if let Some(error) = &self.build_error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, dt: f32) {
        if self.animate {
            self.spin_angle =
                (self.spin_angle + self.spin_speed * dt).rem_euclid(std::f32::consts::TAU);
        }
        if self.breathe {
            self.breathe_time += f64::from(dt);
            self.apply_breathing();
        }
    }

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn extensions(&self) -> &'static [&'static str] {
        MESH_EXTENSIONS
    }

    fn open_file(&mut self, name: &str, bytes: &[u8]) -> Result<String, String> {
        let mesh = parse_mesh_file(name, bytes)?;
        let summary = format!(
            "{name}: {} vertices, {} triangles",
            mesh.vertex_count(),
            mesh.triangle_count()
        );
        self.rest_positions = mesh.positions().to_vec();
        self.rest_normals = mesh.vertex_normals();
        self.mesh = mesh;
        self.breathe_time = 0.0;
        self.build_error = None;
        self.file = Some(name.to_owned());
        self.revision += 1;
        Ok(summary)
    }

    fn model_matrix(&self) -> Mat4 {
        Mat4::from_rotation_y(self.spin_angle) * Mat4::from_rotation_x(0.35)
    }

    fn held(&self) -> Vec<super::HeldModel> {
        let name = match &self.file {
            Some(file) => file.clone(),
            None => format!("built-in {}", self.shape.label()),
        };
        vec![super::HeldModel::surface(name, &self.mesh)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_malformed_obj_gives_an_error_and_keeps_the_mesh() {
        let mut scene = LitMeshScene::new();
        let before = scene.mesh().vertex_count();
        let result = scene.open_file("broken.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 9\n");
        assert!(result.is_err(), "{result:?}");
        assert_eq!(scene.mesh().vertex_count(), before);
        let garbage = scene.open_file("noise.off", b"\x00\xff not an off file");
        assert!(garbage.is_err());
    }

    #[test]
    fn a_valid_obj_replaces_the_mesh() {
        let mut scene = LitMeshScene::new();
        let revision = scene.mesh_revision();
        let summary = scene
            .open_file("tri.OBJ", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
            .expect("a valid triangle");
        assert!(summary.contains("3 vertices"), "{summary}");
        assert_eq!(scene.mesh().triangle_count(), 1);
        assert!(scene.mesh_revision() > revision);
    }
}
