//! Builders for ropes, cloth (from a grid or any triangle mesh) and volumetric mass-spring
//! bodies (from tet edges).
//!
//! Rest lengths are measured on the initial positions, so every builder's system starts
//! at rest (zero spring energy). Masses are per particle.

use std::collections::BTreeSet;

use glam::DVec3;
use sinew_geometry::generate;
use sinew_geometry::topology::EdgeMap;
use sinew_geometry::{TetMesh, TriMesh};

use super::particles::Particles;
use super::springs::{SpringKind, Springs};
use super::system::MassSpringSystem;
use crate::error::{Error, Result};

/// Material of a cloth or rope: spring stiffnesses per kind (N/m), damping along every
/// spring (N s/m) and the mass of each particle (kg).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClothParams {
    /// Structural (stretch) spring stiffness (N/m). Default 1000.
    pub stretch: f64,
    /// Shear spring stiffness (N/m). Default 100.
    pub shear: f64,
    /// Bending spring stiffness (N/m). Default 1.
    pub bend: f64,
    /// Damping along each spring (N s/m). Default 0.5.
    pub damping: f64,
    /// Mass of each particle (kg). Default 1.
    pub mass: f64,
}

impl Default for ClothParams {
    fn default() -> Self {
        ClothParams {
            stretch: 1000.0,
            shear: 100.0,
            bend: 1.0,
            damping: 0.5,
            mass: 1.0,
        }
    }
}

impl ClothParams {
    /// Checks the ranges: stiffnesses and damping non-negative and finite, mass positive.
    /// The error names the field (`stretch`, `shear`, `bend`, `damping`, `mass`).
    pub fn validate(&self) -> Result<()> {
        for (name, value) in [
            ("stretch", self.stretch),
            ("shear", self.shear),
            ("bend", self.bend),
            ("damping", self.damping),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::invalid_parameter(
                    name,
                    format!("must be non-negative and finite, got {value}"),
                ));
            }
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(Error::invalid_parameter(
                "mass",
                format!("must be positive and finite, got {}", self.mass),
            ));
        }
        Ok(())
    }

    fn stiffness(&self, kind: SpringKind) -> f64 {
        match kind {
            SpringKind::Structural => self.stretch,
            SpringKind::Shear => self.shear,
            SpringKind::Bend => self.bend,
        }
    }
}

fn assemble(
    positions: Vec<DVec3>,
    list: Vec<([u32; 2], SpringKind)>,
    params: &ClothParams,
) -> Result<MassSpringSystem> {
    params.validate()?;
    // Sort springs by their first end so the force pass walks the particles in order.
    let mut list = list;
    list.sort_by_key(|&([i, j], _)| (i.min(j), i.max(j)));
    let ends: Vec<[u32; 2]> = list.iter().map(|&(e, _)| e).collect();
    let kind: Vec<SpringKind> = list.iter().map(|&(_, k)| k).collect();
    let stiffness = kind.iter().map(|&k| params.stiffness(k)).collect();
    let damping = vec![params.damping; ends.len()];
    let springs = Springs::at_rest(&positions, ends, stiffness, damping, kind)?;
    let particles = Particles::new(positions, params.mass)?;
    MassSpringSystem::new(particles, springs)
}

/// A rope of `segments` springs (`segments + 1` particles) along +x from the origin,
/// vertex 0 first, of total `length` (m). `params.stretch` is the segment stiffness,
/// `params.bend` the stiffness of springs that skip one particle (none when 0);
/// `params.shear` is unused.
pub fn rope(segments: usize, length: f64, params: &ClothParams) -> Result<MassSpringSystem> {
    if segments == 0 {
        return Err(Error::invalid_parameter("segments", "must be at least 1"));
    }
    if !(length.is_finite() && length > 0.0) {
        return Err(Error::invalid_parameter(
            "length",
            format!("must be positive and finite, got {length}"),
        ));
    }
    let positions = (0..=segments)
        .map(|i| DVec3::new(length * i as f64 / segments as f64, 0.0, 0.0))
        .collect();
    let mut list = Vec::new();
    for i in 0..segments as u32 {
        list.push(([i, i + 1], SpringKind::Structural));
    }
    if params.bend > 0.0 {
        for i in 0..segments.saturating_sub(1) as u32 {
            list.push(([i, i + 2], SpringKind::Bend));
        }
    }
    assemble(positions, list, params)
}

/// A named corner of a `columns x rows` grid cloth: `top-left` (vertex 0), `top-right`,
/// `bottom-left` or `bottom-right`.
pub fn grid_corner(name: &str, columns: usize, rows: usize) -> Option<usize> {
    if columns == 0 || rows == 0 {
        return None;
    }
    match name {
        "top-left" => Some(0),
        "top-right" => Some(columns - 1),
        "bottom-left" => Some((rows - 1) * columns),
        "bottom-right" => Some(rows * columns - 1),
        _ => None,
    }
}

/// Pins the named corners ([`grid_corner`]) of a `columns x rows` grid cloth.
///
/// Errors: [`Error::InvalidParameter`] naming `corners` for an unknown corner name or a
/// grid whose size is not the system's.
///
/// ```
/// use sinew_solver::sim::{ClothParams, cloth_grid, pin_grid_corners};
/// let mut cloth = cloth_grid(8, 4, 1.0, 0.5, &ClothParams::default()).unwrap();
/// pin_grid_corners(&mut cloth, 8, 4, &["top-left", "top-right"]).unwrap();
/// assert!(cloth.particles.is_pinned(0) && cloth.particles.is_pinned(7));
/// assert!(pin_grid_corners(&mut cloth, 8, 4, &["middle"]).is_err());
/// ```
pub fn pin_grid_corners(
    system: &mut MassSpringSystem,
    columns: usize,
    rows: usize,
    corners: &[&str],
) -> Result<()> {
    if columns * rows != system.len() {
        return Err(Error::invalid_parameter(
            "corners",
            format!(
                "a {columns} x {rows} grid does not match the system's {} particles",
                system.len()
            ),
        ));
    }
    for &name in corners {
        let corner = grid_corner(name, columns, rows).ok_or_else(|| {
            Error::invalid_parameter("corners", format!("unknown grid corner {name:?}"))
        })?;
        system.particles.pin(corner)?;
    }
    Ok(())
}

/// A cloth of `columns x rows` particles spanning `width x height` (m) in the x-y plane
/// from the origin, rows along -y, vertex `row * columns + column` (the layout of
/// [`generate::grid`], whose triangles draw it). Springs: structural between grid
/// neighbours, shear across both diagonals of each cell, bending between particles two
/// apart along rows and columns (Provot 1995, "Deformation constraints in a mass-spring
/// model to describe rigid cloth behavior").
pub fn cloth_grid(
    columns: usize,
    rows: usize,
    width: f64,
    height: f64,
    params: &ClothParams,
) -> Result<MassSpringSystem> {
    let mesh = generate::grid(columns, rows, width, height)?;
    let id = |r: usize, c: usize| (r * columns + c) as u32;
    let mut list = Vec::new();
    for r in 0..rows {
        for c in 0..columns {
            if c + 1 < columns {
                list.push(([id(r, c), id(r, c + 1)], SpringKind::Structural));
            }
            if r + 1 < rows {
                list.push(([id(r, c), id(r + 1, c)], SpringKind::Structural));
            }
            if r + 1 < rows && c + 1 < columns {
                list.push(([id(r, c), id(r + 1, c + 1)], SpringKind::Shear));
                list.push(([id(r, c + 1), id(r + 1, c)], SpringKind::Shear));
            }
            if params.bend > 0.0 {
                if c + 2 < columns {
                    list.push(([id(r, c), id(r, c + 2)], SpringKind::Bend));
                }
                if r + 2 < rows {
                    list.push(([id(r, c), id(r + 2, c)], SpringKind::Bend));
                }
            }
        }
    }
    assemble(mesh.positions().to_vec(), list, params)
}

/// A cloth over any triangle mesh: a structural spring on every edge and a bending spring
/// across every interior edge, between the two vertices opposite it (the hinge spring of
/// Bridson et al. 2003's "simple" bending model). `params.shear` is unused: a triangle
/// mesh's edges already resist shear.
///
/// Defects of scanned meshes have these defined results:
/// - a degenerate (zero-area) triangle, in the sense of
///   [`sinew_geometry::operators::degenerate_triangles`], makes no spring: its edges are
///   springs only where a non-degenerate triangle also uses them (so no spring has a zero
///   rest length), and it is not a bending hinge;
/// - a vertex left with no spring at all (an unreferenced vertex, or one on degenerate
///   triangles only) is a pinned particle (`inv_mass == 0`): it keeps its position;
/// - a non-manifold edge (more than two triangles) is one structural spring and no
///   bending spring; a boundary edge (a hole's rim) has no bending spring either;
/// - coincident (duplicate) vertices are separate particles: a seam of split vertices
///   is free to open;
/// - several components are simulated together, each with its own springs.
///
/// Errors: invalid `params`, non-finite coordinates.
pub fn cloth_from_mesh(mesh: &TriMesh, params: &ClothParams) -> Result<MassSpringSystem> {
    let degenerate = sinew_geometry::operators::degenerate_triangles(mesh)?;
    let edges = EdgeMap::new(mesh);
    let mut solid = vec![false; edges.edges().len()];
    for t in 0..mesh.triangle_count() {
        if !degenerate[t] {
            for k in 0..3 {
                solid[edges.opposite_edge(t, k)] = true;
            }
        }
    }
    let mut list: Vec<([u32; 2], SpringKind)> = edges
        .edges()
        .iter()
        .zip(&solid)
        .filter_map(|(&e, &s)| s.then_some((e, SpringKind::Structural)))
        .collect();
    let mut has_spring = vec![false; mesh.vertex_count()];
    for &([a, b], _) in &list {
        has_spring[a as usize] = true;
        has_spring[b as usize] = true;
    }
    if params.bend > 0.0 {
        // For every edge, the corners opposite it in non-degenerate triangles; an
        // interior edge has two.
        let mut opposite: Vec<Vec<u32>> = vec![Vec::new(); edges.edges().len()];
        for (t, tri) in mesh.triangles().iter().enumerate() {
            if degenerate[t] {
                continue;
            }
            for k in 0..3 {
                opposite[edges.opposite_edge(t, k)].push(tri[k]);
            }
        }
        let existing: BTreeSet<[u32; 2]> = edges.edges().iter().copied().collect();
        let mut bend = BTreeSet::new();
        for o in &opposite {
            if let [a, b] = o[..] {
                let key = [a.min(b), a.max(b)];
                if a != b && !existing.contains(&key) {
                    bend.insert(key);
                }
            }
        }
        list.extend(bend.into_iter().map(|e| (e, SpringKind::Bend)));
    }
    let mut system = assemble(mesh.positions().to_vec(), list, params)?;
    for (v, &spring) in has_spring.iter().enumerate() {
        if !spring {
            system.particles.pin(v)?;
        }
    }
    Ok(system)
}

/// A volumetric mass-spring body: one structural spring (stiffness `params.stretch`) per
/// unique tet edge.
pub fn tet_springs(mesh: &TetMesh, params: &ClothParams) -> Result<MassSpringSystem> {
    let mut set = BTreeSet::new();
    for tet in mesh.tets() {
        for a in 0..4 {
            for b in a + 1..4 {
                let (i, j) = (tet[a], tet[b]);
                set.insert([i.min(j), i.max(j)]);
            }
        }
    }
    let list = set
        .into_iter()
        .map(|e| (e, SpringKind::Structural))
        .collect();
    assemble(mesh.positions().to_vec(), list, params)
}
