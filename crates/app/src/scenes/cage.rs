//! "Cage deformation": a sphere inside a box cage; dragging a cage corner moves the
//! sphere by mean value coordinates (Floater 2003; Ju, Schaefer and Warren 2005:
//! `x = sum_j w_j(x) c_j`, weights computed once at the rest cage).

use glam::{DVec3, Vec3};
use sinew_geometry::TriMesh;
use sinew_geometry::generate::icosphere;
use sinew_solver::deform::cage::MeanValueCage;

use super::{Overlay, Scene};
use crate::export::{self, GltfExport};

/// A closed box from `-half` to `half`, triangles facing outwards.
pub fn box_cage(half: DVec3) -> sinew_geometry::Result<TriMesh> {
    let corners: Vec<DVec3> = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { -half.x } else { half.x },
                if i & 2 == 0 { -half.y } else { half.y },
                if i & 4 == 0 { -half.z } else { half.z },
            )
        })
        .collect();
    // Two triangles per face, counter-clockwise seen from outside.
    let triangles = vec![
        [0, 2, 3],
        [0, 3, 1], // -z
        [4, 5, 7],
        [4, 7, 6], // +z
        [0, 1, 5],
        [0, 5, 4], // -y
        [2, 6, 7],
        [2, 7, 3], // +y
        [0, 4, 6],
        [0, 6, 2], // -x
        [1, 3, 7],
        [1, 7, 5], // +x
    ];
    TriMesh::new(corners, triangles)
}

/// The scene.
pub struct CageScene {
    cage: TriMesh,
    coordinates: Option<MeanValueCage>,
    cage_positions: Vec<DVec3>,
    deformed: Vec<DVec3>,
    mesh: TriMesh,
    revision: u64,
    error: Option<String>,
}

impl Default for CageScene {
    fn default() -> Self {
        Self::new()
    }
}

impl CageScene {
    /// The scene's name.
    pub const NAME: &'static str = "Cage deformation";

    /// The sphere in its cage, one corner pulled out.
    pub fn new() -> Self {
        let mesh = icosphere(0.8, 4).unwrap_or_default();
        let cage = box_cage(DVec3::splat(1.0)).unwrap_or_default();
        let (coordinates, error) = match MeanValueCage::new(&cage, mesh.positions()) {
            Ok(c) => (Some(c), None),
            Err(e) => (None, Some(e.to_string())),
        };
        let mut scene = CageScene {
            cage_positions: cage.positions().to_vec(),
            deformed: mesh.positions().to_vec(),
            cage,
            coordinates,
            mesh,
            revision: 0,
            error,
        };
        scene.move_corner(7, DVec3::new(1.6, 1.5, 1.3));
        scene
    }

    /// Moves cage vertex `corner` to `to` and deforms the mesh.
    pub fn move_corner(&mut self, corner: usize, to: DVec3) {
        let Some(slot) = self.cage_positions.get_mut(corner) else {
            return;
        };
        *slot = to;
        let Some(coordinates) = &self.coordinates else {
            return;
        };
        match coordinates.deform(&self.cage_positions, &mut self.deformed) {
            Ok(()) => {
                if self.mesh.set_positions(&self.deformed).is_ok() {
                    self.revision += 1;
                }
            }
            Err(error) => self.error = Some(error.to_string()),
        }
    }

    /// Back to the rest cage.
    pub fn reset(&mut self) {
        let rest = self.cage.positions().to_vec();
        for (corner, p) in rest.into_iter().enumerate() {
            self.move_corner(corner, p);
        }
    }

    /// The deformed mesh positions.
    pub fn positions(&self) -> &[DVec3] {
        self.mesh.positions()
    }
}

impl Scene for CageScene {
    fn name(&self) -> &'static str {
        Self::NAME
    }

    fn ui(&mut self, ui: &mut egui::Ui) {
        ui.label("Drag a cage corner (a square).");
        if ui.button("Reset cage").clicked() {
            self.reset();
        }
        ui.label(format!(
            "{} mesh vertices, {} cage vertices",
            self.mesh.vertex_count(),
            self.cage_positions.len()
        ));
        if let Some(error) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, error);
        }
    }

    fn step(&mut self, _dt: f32) {}

    fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    fn mesh_revision(&self) -> u64 {
        self.revision
    }

    fn overlay(&self, overlay: &mut Overlay) {
        let positions: Vec<Vec3> = self.cage_positions.iter().map(|p| p.as_vec3()).collect();
        let mut edges = Overlay::default();
        edges.triangle_edges(&positions, self.cage.triangles(), Vec3::new(0.4, 0.9, 1.0));
        overlay.lines_on_top.extend(edges.lines);
    }

    fn handles(&self, out: &mut Vec<Vec3>) {
        out.extend(self.cage_positions.iter().map(|p| p.as_vec3()));
    }

    fn drag_to(&mut self, handle: usize, world: Vec3) {
        self.move_corner(handle, world.as_dvec3());
    }

    fn export_offer(&self) -> Option<String> {
        Some(format!(
            "the deformed mesh ({} vertices)",
            self.mesh.vertex_count()
        ))
    }

    fn export_gltf(&mut self) -> Result<GltfExport, String> {
        export::mesh_export(
            &self.mesh,
            "cage-deformed",
            format!(
                "the mesh deformed by its cage, {} vertices",
                self.mesh.vertex_count()
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::testing::{max_distance, positions_at, round_trip};

    #[test]
    fn the_export_is_the_cage_deformed_mesh() {
        let mut scene = CageScene::new();
        let shown: Vec<Vec3> = scene
            .mesh()
            .positions()
            .iter()
            .map(|p| p.as_vec3())
            .collect();
        let mut character = round_trip(scene.export_gltf().unwrap());
        assert!(max_distance(&positions_at(&mut character, None, 0.0), &shown) < 1e-6);
    }

    #[test]
    fn the_rest_cage_reproduces_the_mesh_and_a_translated_cage_translates_it() {
        let mut scene = CageScene::new();
        assert!(scene.error.is_none(), "{:?}", scene.error);
        scene.reset();
        let rest = icosphere(0.8, 4).expect("sphere");
        for (a, b) in scene.positions().iter().zip(rest.positions()) {
            assert!(a.distance(*b) < 1e-9, "linear precision");
        }
        let shift = DVec3::new(0.3, -0.2, 0.5);
        let corners = scene.cage.positions().to_vec();
        for (corner, p) in corners.iter().enumerate() {
            scene.move_corner(corner, *p + shift);
        }
        for (a, b) in scene.positions().iter().zip(rest.positions()) {
            assert!((*a - *b - shift).length() < 1e-9, "reproduces translations");
        }
    }
}
