//! Soft tissue on a skinned character: an elastic layer simulated relative to the
//! skinned shape (Capell, Green, Curless, Duchamp and Popović 2002, "Interactive
//! skeleton-driven dynamic deformations", SIGGRAPH).
//!
//! # Model
//!
//! A region of the body (a belly, a cheek) is embedded in a tetrahedral lattice given at
//! the character's rest pose, in world coordinates ([`SoftRegion`]). Every lattice vertex
//! `i` has a **skinned target** `s_i(t)`; the vertices of the lattice's boundary surface
//! (or a pinned set the caller chooses) follow their targets exactly, the others carry a
//! **deviation** `d_i = x_i - s_i`, so the lattice sits at `x = s + d`.
//!
//! ## Skinned targets ([`LatticeSkin`])
//!
//! Lattice vertices get skin influences transferred from the skin's rest vertices: the
//! `k` nearest rest skin vertices `p_1..p_k` of lattice vertex `x_i^rest` (distances
//! `r_1 <= .. <= r_k`, and `R = r_{k+1}` the distance to the next one) are blended with
//! the modified Shepard weights of Franke and Nielson (1980, "Smooth interpolation of
//! large sets of scattered data"),
//!
//! ```text
//! W_m = ((R - r_m)_+ / (R r_m))^2,     w_ij = sum_m W_m w_(p_m) j / sum_m W_m,
//! ```
//!
//! then the largest [`LATTICE_INFLUENCES`] joints are kept and renormalized to sum to 1.
//! Taking the nearest vertex alone (`k = 1`) makes the transferred weights piecewise
//! constant over the skin's Voronoi cells, so two neighbouring lattice vertices near a
//! crease can follow unrelated joints and the targets tear the lattice apart; the
//! blend is continuous (a vertex leaves the neighbour set with weight 0, at `r_m = R`)
//! and stays local. A lattice vertex on a skin vertex (`r_1 = 0`) takes its influences.
//! The default `k = 16` ([`SoftTissueParams::neighbors`]) spans a few vertex spacings
//! of a coarse skin: the nearest vertex alone lets the skinned lattice of a belly
//! invert in a walk (see the parameter's documentation for the measurements).
//!
//! Per frame the targets are linear blend skinning of the lattice's rest positions with
//! the relative skinning matrices,
//!
//! ```text
//! s_i = sum_j w_ij A_j x_i^rest,     A_j = M_j(t) M_j(rest)^-1,
//! ```
//!
//! `M_j = W(joint j) IBM_j` the skin's matrices (see [`crate::rig::GltfCharacter`]), so
//! `s = x^rest` at the rest pose, and a rigid motion of the whole skeleton moves the
//! lattice rigidly (the weights sum to 1).
//!
//! ## Dynamics of the deviation ([`LatticeDynamics`])
//!
//! In the world frame (`x = s + d`, only `d` of the free vertices unknown):
//!
//! ```text
//! M d'' + alpha M d' + K d = -M s'',     K = mu L ⊗ I3,
//! ```
//!
//! - `M` the lumped mass, `M_ii = rho V_i` (`V_i` the sum of a quarter of the volume of
//!   each tet around `i`, [`sinew_geometry::operators::tet_mass_diagonal`]), `rho` the
//!   density;
//! - `K` the stiffness of the Dirichlet energy of the deviation,
//!   `E_K = mu/2 ∫ |∇d|^2 = 1/2 d^T K d`, with `L_ij = sum_t V_t ∇phi_i . ∇phi_j` over
//!   the tets `t` (the negative of [`sinew_geometry::operators::tet_cotangent_laplacian`],
//!   which is negative semidefinite, so `K` is positive semidefinite; restricted to the
//!   free vertices of a lattice with a pinned vertex in every component it is positive
//!   definite). The energy is unchanged by `d -> R d` for any rotation `R`
//!   (`|∇(R d)|^2 = |R ∇d|^2 = |∇d|^2`): `K` commutes with rotations, so the restoring
//!   force of a lag does not depend on how the region is turned, and the world-frame
//!   equation needs no corotated frame. (The price: it is a vector Laplacian, not
//!   linear elasticity: it charges every gradient of `d` alike, with no separate
//!   resistance to volume change, a model of a soft layer's lag rather than of its
//!   elastic response.)
//! - `alpha` (1/s) a mass-proportional damping rate: each mode `q'' + alpha q' +
//!   omega^2 q = 0` decays in amplitude as `exp(-alpha t / 2)`, in energy as
//!   `exp(-alpha t)`, whatever its frequency;
//! - `-M s''` the inertial load of the accelerating skin. Gravity does not appear: the
//!   rest shape was modelled as the body hangs under gravity, so its constant load is
//!   balanced at `d = 0` and absorbed in the skinned rest shape.
//!
//! The skin's acceleration is the second difference of the frame targets,
//! `s''_(n+1) = (s_(n+1) - 2 s_n + s_(n-1)) / H^2` (`H` the frame step): the first frame
//! passed to [`LatticeDynamics::step`] only starts the history, the second has no
//! second difference yet and counts as zero acceleration (the layer starts at rest on
//! whatever pose it is first given). With `m` substeps per frame (`h = H / m`) the
//! targets are interpolated linearly between frames and their acceleration likewise,
//! from the previous frame's value to this frame's.
//!
//! ## Time stepping
//!
//! Newmark's average acceleration method (Newmark 1959, "A method of computation for
//! structural dynamics"; `beta = 1/4`, `gamma = 1/2`):
//!
//! ```text
//! d_(n+1) = d_n + h v_n + h^2/4 (a_n + a_(n+1)),   v_(n+1) = v_n + h/2 (a_n + a_(n+1)),
//! S a_(n+1) = f_(n+1) - alpha M (v_n + h/2 a_n) - K (d_n + h v_n + h^2/4 a_n),
//! S = (1 + alpha h / 2) M + h^2/4 K,     f = -M s''.
//! ```
//!
//! `S` depends only on the lattice, the parameters and `h`, so it is factored once
//! ([`crate::linalg::SparseCholesky`]) and each substep is one three-column solve. For a
//! linear system the method is the trapezoidal rule: unconditionally stable, and
//! without numerical damping (with `alpha = 0` it conserves
//! `E = 1/2 d'^T M d' + 1/2 d^T K d` exactly). One step multiplies a mode's complex
//! amplitude by `z = (1 + h lambda/2) / (1 - h lambda/2)`, `lambda = -alpha/2 ± i
//! omega_d`, `omega_d^2 = omega^2 - alpha^2/4`:
//!
//! ```text
//! |z|^2 = 1 - h alpha / ((1 + h alpha/4)^2 + h^2 omega_d^2 / 4),
//! ```
//!
//! so its energy decays at `alpha / (1 + h^2 omega^2 / 4)` to first order in
//! `h alpha`: the physical rate for the modes the step resolves (`h omega << 1`), less
//! for those it does not (the trapezoidal rule adds no damping, and it does not resolve
//! the physical damping of modes it cannot follow). Substeps keep `h omega` small;
//! [`LatticeDynamics::frequency_bound`] bounds the highest `omega` (Gershgorin on
//! `M^-1 K`).
//!
//! ## Output
//!
//! The lattice at `x = s + d` ([`LatticeDynamics::positions`]), and the drawn mesh
//! ([`SurfaceEmbedding`]): each rest skin vertex inside a lattice tet keeps that tet and
//! its barycentric coordinates `beta`, and per frame
//!
//! ```text
//! drawn_v = skinned_v + sum_k beta_k d_(tet_k),
//! ```
//!
//! vertices outside every tet are left as skinned. With the boundary pinned, `d = 0` on
//! the lattice's surface, so the drawn mesh is continuous where it leaves the region.
//! Each step reports the smallest volume ratio `det D_s(x) / det D_s(x^rest)` over the
//! lattice's tets (`D_s` the edge matrix `[x_1 - x_0, x_2 - x_0, x_3 - x_0]`): at or
//! below zero a tet has inverted ([`StepReport`]).
//!
//! [`SoftTissue`] puts the three together for one skinned mesh. Everything is sized in
//! the constructors; stepping and mapping allocate nothing.

use glam::{DAffine3, DMat3, DMat4, DVec3, Mat4, Vec3};
use nalgebra_sparse::{CooMatrix, CsrMatrix};
use sinew_geometry::TetMesh;
use sinew_geometry::generate::tet_box;
use sinew_geometry::operators::{MassKind, tet_cotangent_laplacian, tet_mass_diagonal};

use crate::error::{Error, Result};
use crate::linalg::{CholeskyOptions, SparseCholesky};
use crate::rig::{GltfCharacter, Influences};

/// Joints kept per lattice vertex by the influence transfer (see the module
/// documentation).
pub const LATTICE_INFLUENCES: usize = 8;

/// Barycentric coordinates down to this (negative) value still count as inside a tet,
/// so points on shared faces and on the lattice's surface are embedded.
const INSIDE_TOLERANCE: f64 = 1e-9;

/// Physical parameters of the tissue and its time stepping (see the module
/// documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SoftTissueParams {
    /// Shear modulus `mu` (Pa) of the Dirichlet energy `mu/2 ∫ |∇d|^2`. Soft fat and
    /// muscle at rest are of the order of 0.5 to 3 kPa. Positive.
    pub shear_modulus: f64,
    /// Density `rho` (kg/m^3); water and fat are about 1000. Positive.
    pub density: f64,
    /// Mass-proportional damping rate `alpha` (1/s): a mode's amplitude decays as
    /// `exp(-alpha t / 2)`. Zero or positive.
    pub damping: f64,
    /// Newmark substeps per frame (at least 1).
    pub substeps: usize,
    /// Skin vertices blended per lattice vertex in the influence transfer (at least 1;
    /// 1 takes the nearest vertex's influences). More neighbours make the lattice's
    /// weights vary more slowly, so the skinned lattice shears less where joints that
    /// move apart share it; on CesiumMan's belly (a coarse torso, rings of 13 vertices)
    /// the smallest volume ratio of the skinned lattice over the walk is -2.2 with 1
    /// neighbour, -0.07 with 4, 0.25 with 8, 0.30 with 16 and 0.36 with 32.
    pub neighbors: usize,
}

impl Default for SoftTissueParams {
    /// 1 kPa, 1000 kg/m^3 (a wave speed `sqrt(mu / rho)` of 1 m/s, so a region 30 cm
    /// across rings at a few hertz), `alpha = 4` 1/s (amplitude halves in about 0.35 s),
    /// 4 substeps, 16 neighbours.
    fn default() -> Self {
        SoftTissueParams {
            shear_modulus: 1000.0,
            density: 1000.0,
            damping: 4.0,
            substeps: 4,
            neighbors: 16,
        }
    }
}

impl SoftTissueParams {
    /// Checks every field; the error names the first one out of range.
    pub fn validate(&self) -> Result<()> {
        if !(self.shear_modulus.is_finite() && self.shear_modulus > 0.0) {
            return Err(Error::invalid_parameter(
                "shear_modulus",
                format!(
                    "the shear modulus must be positive and finite (Pa), got {}",
                    self.shear_modulus
                ),
            ));
        }
        if !(self.density.is_finite() && self.density > 0.0) {
            return Err(Error::invalid_parameter(
                "density",
                format!(
                    "the density must be positive and finite (kg/m^3), got {}",
                    self.density
                ),
            ));
        }
        if !(self.damping.is_finite() && self.damping >= 0.0) {
            return Err(Error::invalid_parameter(
                "damping",
                format!(
                    "the damping rate must be zero or positive and finite (1/s), got {}",
                    self.damping
                ),
            ));
        }
        if self.substeps == 0 {
            return Err(Error::invalid_parameter(
                "substeps",
                "at least one substep per frame is needed, got 0",
            ));
        }
        if self.neighbors == 0 {
            return Err(Error::invalid_parameter(
                "neighbors",
                "the influence transfer needs at least one skin vertex per lattice vertex, got 0",
            ));
        }
        Ok(())
    }
}

/// A tet lattice at the rest pose (world coordinates) and which of its vertices follow
/// their skinned targets exactly.
#[derive(Clone, Debug)]
pub struct SoftRegion {
    lattice: TetMesh,
    pinned: Vec<bool>,
}

fn check_lattice(lattice: &TetMesh) -> Result<()> {
    if lattice.vertex_count() == 0 || lattice.tet_count() == 0 {
        return Err(Error::invalid_parameter(
            "lattice",
            format!(
                "the lattice is empty ({} vertices, {} tetrahedra)",
                lattice.vertex_count(),
                lattice.tet_count()
            ),
        ));
    }
    lattice.check_finite()?;
    Ok(())
}

impl SoftRegion {
    /// A region whose lattice's boundary-surface vertices are pinned (and any vertex no
    /// tet uses). Errors: an empty lattice, non-finite positions, or a lattice without
    /// an interior vertex.
    pub fn new(lattice: TetMesh) -> Result<Self> {
        check_lattice(&lattice)?;
        let mut pinned = vec![true; lattice.vertex_count()];
        for tet in lattice.tets() {
            for &v in tet {
                pinned[v as usize] = false;
            }
        }
        for tri in lattice.boundary_triangles() {
            for v in tri {
                pinned[v as usize] = true;
            }
        }
        let region = SoftRegion { lattice, pinned };
        region.check_free()?;
        Ok(region)
    }

    /// A region with the given pinned vertices (indices into the lattice) and every
    /// other vertex free, the boundary included (the drawn mesh is then continuous at
    /// the region's edge only where the boundary is pinned). Vertices no tet uses are
    /// pinned as well. Errors as [`SoftRegion::new`], and a pinned index out of range.
    pub fn with_pinned(lattice: TetMesh, pinned: &[usize]) -> Result<Self> {
        check_lattice(&lattice)?;
        let n = lattice.vertex_count();
        let mut flags = vec![true; n];
        for tet in lattice.tets() {
            for &v in tet {
                flags[v as usize] = false;
            }
        }
        for &p in pinned {
            let flag = flags.get_mut(p).ok_or_else(|| {
                Error::invalid_parameter(
                    "pinned",
                    format!("pinned vertex {p} is out of range: the lattice has {n} vertices"),
                )
            })?;
            *flag = true;
        }
        let region = SoftRegion {
            lattice,
            pinned: flags,
        };
        region.check_free()?;
        Ok(region)
    }

    /// The box `center ± half_extent` (metres, world coordinates at the rest pose) as a
    /// lattice of `resolution[0] x resolution[1] x resolution[2]` cubes of six tets each
    /// ([`sinew_geometry::generate::tet_box`]), its surface pinned. `skin_rest` are the
    /// rest positions of the skin it is meant for: a box that holds none of them is an
    /// error (it would move nothing that is drawn). A resolution below 2 along an axis
    /// leaves no interior vertex, which is an error too.
    pub fn around(
        skin_rest: &[Vec3],
        center: DVec3,
        half_extent: DVec3,
        resolution: [usize; 3],
    ) -> Result<Self> {
        if !center.is_finite() {
            return Err(Error::invalid_parameter(
                "center",
                format!("the box center {center} is not finite"),
            ));
        }
        if !(half_extent.is_finite() && half_extent.min_element() > 0.0) {
            return Err(Error::invalid_parameter(
                "half_extent",
                format!("the box's half extents must be positive and finite, got {half_extent}"),
            ));
        }
        let (lo, hi) = (center - half_extent, center + half_extent);
        let inside = skin_rest
            .iter()
            .filter(|p| {
                let p = p.as_dvec3();
                p.cmpge(lo).all() && p.cmple(hi).all()
            })
            .count();
        if inside == 0 {
            return Err(Error::invalid_parameter(
                "center",
                format!(
                    "the box {lo} .. {hi} holds none of the {} skin vertices",
                    skin_rest.len()
                ),
            ));
        }
        let mut lattice = tet_box(2.0 * half_extent, resolution)?;
        for p in lattice.positions_mut() {
            *p += lo;
        }
        Self::new(lattice)
    }

    fn check_free(&self) -> Result<()> {
        if self.pinned.iter().all(|&p| p) {
            return Err(Error::invalid_parameter(
                "lattice",
                format!(
                    "the lattice has no interior (free) vertex: all {} vertices are pinned \
                     (a box needs a resolution of at least 2 along every axis)",
                    self.pinned.len()
                ),
            ));
        }
        Ok(())
    }

    /// The lattice at the rest pose.
    pub fn lattice(&self) -> &TetMesh {
        &self.lattice
    }

    /// Per lattice vertex: whether it follows its target exactly.
    pub fn pinned(&self) -> &[bool] {
        &self.pinned
    }

    /// Number of free (simulated) vertices.
    pub fn free_count(&self) -> usize {
        self.pinned.iter().filter(|&&p| !p).count()
    }

    /// The diagonal of the lattice's bounding box (m), the region's size.
    pub fn diagonal(&self) -> f64 {
        self.lattice.bounds().map_or(0.0, |b| b.diagonal())
    }
}

/// What one frame of [`LatticeDynamics::step`] produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// `max_i |d_i|` (m).
    pub max_deviation: f64,
    /// `min_t det D_s(x) / det D_s(x^rest)` over the tets at `x = s + d`.
    pub min_volume_ratio: f64,
    /// Tets whose volume ratio is at or below zero (inverted or flat).
    pub inverted: usize,
    /// `E = 1/2 d'^T M d' + 1/2 d^T K d` (J).
    pub energy: f64,
}

/// The deviation dynamics on a lattice with prescribed targets (see the module
/// documentation). Built once; [`LatticeDynamics::step`] advances one frame.
pub struct LatticeDynamics {
    rest: Vec<DVec3>,
    tets: Vec<[u32; 4]>,
    /// `det D_s(x^rest)` per tet (positive).
    rest_det: Vec<f64>,
    /// Lattice index of each free vertex.
    free: Vec<u32>,
    /// Free index of each lattice vertex (`u32::MAX` for a pinned one).
    free_of: Vec<u32>,
    /// Lumped mass of each free vertex (kg).
    mass: Vec<f64>,
    /// `K` restricted to the free vertices.
    stiffness: CsrMatrix<f64>,
    system: SparseCholesky,
    frame_dt: f64,
    substeps: usize,
    h: f64,
    damping: f64,
    frequency_bound: f64,
    // State over the free vertices: deviation, its velocity and acceleration.
    d: Vec<DVec3>,
    v: Vec<DVec3>,
    a: Vec<DVec3>,
    /// The skin's acceleration at the last frame and at the new one (free vertices).
    skin_acc_prev: Vec<DVec3>,
    skin_acc: Vec<DVec3>,
    // Workspaces (free vertices).
    predicted: Vec<DVec3>,
    rhs: Vec<DVec3>,
    next_a: Vec<DVec3>,
    // Lattice-wide: the last two frames' targets, the deviation and the positions.
    targets: Vec<DVec3>,
    prev_targets: Vec<DVec3>,
    deviation: Vec<DVec3>,
    positions: Vec<DVec3>,
    /// Frames seen since construction or the last reset (saturating at 2).
    history: u8,
    frames: usize,
    report: StepReport,
}

impl std::fmt::Debug for LatticeDynamics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LatticeDynamics")
            .field("vertices", &self.rest.len())
            .field("tets", &self.tets.len())
            .field("free", &self.free.len())
            .field("substep", &self.h)
            .finish()
    }
}

fn edge_det(p: [DVec3; 4]) -> f64 {
    (p[1] - p[0]).dot((p[2] - p[0]).cross(p[3] - p[0]))
}

impl LatticeDynamics {
    /// Assembles `M` and `K` of `region`'s lattice and factors
    /// `S = (1 + alpha h/2) M + h^2/4 K` over its free vertices for the substep
    /// `h = frame_dt / params.substeps`.
    ///
    /// Errors: invalid parameters or `frame_dt` (named), a degenerate or inverted rest
    /// tet ([`Error::DegenerateRestElement`], [`Error::InvertedRestElement`]), or a
    /// system that is not positive definite (a free part of the lattice with no pinned
    /// vertex and, since the mass makes `S` definite anyway, only through rounding).
    pub fn new(region: &SoftRegion, params: &SoftTissueParams, frame_dt: f64) -> Result<Self> {
        params.validate()?;
        if !(frame_dt.is_finite() && frame_dt > 0.0) {
            return Err(Error::invalid_parameter(
                "frame_dt",
                format!("the frame step must be positive and finite (s), got {frame_dt}"),
            ));
        }
        let lattice = &region.lattice;
        check_lattice(lattice)?;
        region.check_free()?;
        let report = lattice.validate();
        let volumes = lattice.signed_volumes();
        if let Some(&t) = report.degenerate_elements.first() {
            return Err(Error::DegenerateRestElement {
                element: t,
                volume: volumes[t],
            });
        }
        if let Some(&t) = report.inverted_elements.first() {
            return Err(Error::InvertedRestElement {
                element: t,
                volume: volumes[t],
            });
        }
        let n = lattice.vertex_count();
        let mut free = Vec::new();
        let mut free_of = vec![u32::MAX; n];
        for (i, &p) in region.pinned.iter().enumerate() {
            if !p {
                free_of[i] = free.len() as u32;
                free.push(i as u32);
            }
        }
        let nf = free.len();
        let mass_all = tet_mass_diagonal(lattice, MassKind::Barycentric)?;
        let mass: Vec<f64> = free
            .iter()
            .map(|&i| params.density * mass_all[i as usize])
            .collect();
        // K = -mu L (the cotangent Laplacian is negative semidefinite), free rows and
        // columns only; S = (1 + alpha h / 2) M + h^2/4 K on the same pattern.
        let laplacian = tet_cotangent_laplacian(lattice)?;
        let h = frame_dt / params.substeps as f64;
        let mu = params.shear_modulus;
        let mut k_coo = CooMatrix::new(nf, nf);
        let mut s_coo = CooMatrix::new(nf, nf);
        for (fi, &i) in free.iter().enumerate() {
            let row = laplacian.row(i as usize);
            let mut diagonal_seen = false;
            for (&j, &value) in row.col_indices().iter().zip(row.values()) {
                let fj = free_of[j];
                if fj == u32::MAX {
                    continue;
                }
                let k = -mu * value;
                k_coo.push(fi, fj as usize, k);
                let mut s = 0.25 * h * h * k;
                if fj as usize == fi {
                    s += (1.0 + 0.5 * params.damping * h) * mass[fi];
                    diagonal_seen = true;
                }
                s_coo.push(fi, fj as usize, s);
            }
            if !diagonal_seen {
                k_coo.push(fi, fi, 0.0);
                s_coo.push(fi, fi, (1.0 + 0.5 * params.damping * h) * mass[fi]);
            }
        }
        let stiffness = CsrMatrix::from(&k_coo);
        let s_matrix = CsrMatrix::from(&s_coo);
        let mut system = SparseCholesky::with_options(
            &s_matrix,
            &CholeskyOptions {
                // Small systems: one thread, and no rayon job per solve.
                solve_threads: 1,
                ..CholeskyOptions::default()
            },
        )?;
        // Gershgorin on M^-1 K: omega_max^2 <= max_i sum_j |K_ij| / M_ii.
        let (offsets, _, values) = stiffness.csr_data();
        let frequency_bound = (0..nf)
            .map(|i| {
                values[offsets[i]..offsets[i + 1]]
                    .iter()
                    .map(|v| v.abs())
                    .sum::<f64>()
                    / mass[i]
            })
            .fold(0.0, f64::max)
            .sqrt();
        let zeros = vec![DVec3::ZERO; nf];
        let mut next_a = vec![DVec3::ZERO; nf];
        // Sizes the solve's workspaces, so that stepping allocates nothing.
        system.solve_vec3(&zeros, &mut next_a)?;
        let rest = lattice.positions().to_vec();
        let rest_det = (0..lattice.tet_count())
            .map(|t| edge_det(lattice.corners(t)))
            .collect();
        Ok(LatticeDynamics {
            tets: lattice.tets().to_vec(),
            rest_det,
            free,
            free_of,
            mass,
            stiffness,
            system,
            frame_dt,
            substeps: params.substeps,
            h,
            damping: params.damping,
            frequency_bound,
            d: zeros.clone(),
            v: zeros.clone(),
            a: zeros.clone(),
            skin_acc_prev: zeros.clone(),
            skin_acc: zeros.clone(),
            predicted: zeros.clone(),
            rhs: zeros,
            next_a,
            targets: rest.clone(),
            prev_targets: rest.clone(),
            deviation: vec![DVec3::ZERO; n],
            positions: rest.clone(),
            rest,
            history: 0,
            frames: 0,
            report: StepReport {
                max_deviation: 0.0,
                min_volume_ratio: 1.0,
                inverted: 0,
                energy: 0.0,
            },
        })
    }

    /// Advances one frame to the lattice targets `targets` (one per lattice vertex, the
    /// skinned positions at the frame's end; see the module documentation for how the
    /// first two frames start the skin's history). Allocation-free.
    ///
    /// Errors: a target count other than the lattice's vertex count
    /// ([`Error::DimensionMismatch`]) or a non-finite target ([`Error::NonFinite`]);
    /// the state is unchanged then.
    pub fn step(&mut self, targets: &[DVec3]) -> Result<StepReport> {
        if targets.len() != self.rest.len() {
            return Err(Error::DimensionMismatch {
                what: "lattice targets (one per lattice vertex)",
                expected: self.rest.len(),
                got: targets.len(),
            });
        }
        if let Some(index) = targets.iter().position(|t| !t.is_finite()) {
            return Err(Error::NonFinite {
                what: "lattice targets",
                index,
            });
        }
        match self.history {
            0 => {
                self.prev_targets.copy_from_slice(targets);
                self.skin_acc.fill(DVec3::ZERO);
            }
            1 => self.skin_acc.fill(DVec3::ZERO),
            _ => {
                let inv_h2 = 1.0 / (self.frame_dt * self.frame_dt);
                for (acc, &i) in self.skin_acc.iter_mut().zip(&self.free) {
                    let i = i as usize;
                    *acc = (targets[i] - 2.0 * self.targets[i] + self.prev_targets[i]) * inv_h2;
                }
            }
        }
        if self.history == 0 {
            self.targets.copy_from_slice(targets);
        }
        for k in 1..=self.substeps {
            self.substep(k as f64 / self.substeps as f64);
        }
        self.skin_acc_prev.copy_from_slice(&self.skin_acc);
        self.prev_targets.copy_from_slice(&self.targets);
        self.targets.copy_from_slice(targets);
        self.history = (self.history + 1).min(2);
        self.frames += 1;
        self.finish_frame();
        Ok(self.report)
    }

    /// One Newmark substep ending at the fraction `theta` of the frame.
    fn substep(&mut self, theta: f64) {
        let h = self.h;
        let alpha = self.damping;
        for i in 0..self.d.len() {
            self.predicted[i] = self.d[i] + h * self.v[i] + 0.25 * h * h * self.a[i];
        }
        crate::linalg::multiply_vec3(&self.stiffness, &self.predicted, &mut self.rhs);
        for i in 0..self.d.len() {
            let skin = self.skin_acc_prev[i].lerp(self.skin_acc[i], theta);
            let m = self.mass[i];
            self.rhs[i] = -m * skin - alpha * m * (self.v[i] + 0.5 * h * self.a[i]) - self.rhs[i];
        }
        self.system
            .solve_vec3(&self.rhs, &mut self.next_a)
            .expect("internal invariant: the system was factored and sized at construction");
        for i in 0..self.d.len() {
            let sum = self.a[i] + self.next_a[i];
            self.d[i] += h * self.v[i] + 0.25 * h * h * sum;
            self.v[i] += 0.5 * h * sum;
            self.a[i] = self.next_a[i];
        }
    }

    /// Scatters the deviation, forms `x = s + d` and the frame's report.
    fn finish_frame(&mut self) {
        let mut max_deviation = 0.0f64;
        for (&i, d) in self.free.iter().zip(&self.d) {
            self.deviation[i as usize] = *d;
            max_deviation = max_deviation.max(d.length());
        }
        for ((x, s), d) in self
            .positions
            .iter_mut()
            .zip(&self.targets)
            .zip(&self.deviation)
        {
            *x = *s + *d;
        }
        let mut min_ratio = f64::INFINITY;
        let mut inverted = 0;
        for (tet, &rest) in self.tets.iter().zip(&self.rest_det) {
            let p = tet.map(|v| self.positions[v as usize]);
            let ratio = edge_det(p) / rest;
            min_ratio = min_ratio.min(ratio);
            inverted += usize::from(ratio.is_nan() || ratio <= 0.0);
        }
        self.report = StepReport {
            max_deviation,
            min_volume_ratio: min_ratio,
            inverted,
            energy: self.energy(),
        };
    }

    /// Forgets the state and the skin's history: `d = d' = 0`, the next frame starts
    /// over as the first.
    pub fn reset(&mut self) {
        for buffer in [
            &mut self.d,
            &mut self.v,
            &mut self.a,
            &mut self.skin_acc_prev,
            &mut self.skin_acc,
            &mut self.deviation,
        ] {
            buffer.fill(DVec3::ZERO);
        }
        self.history = 0;
        self.frames = 0;
        self.positions.copy_from_slice(&self.targets);
        self.report = StepReport {
            max_deviation: 0.0,
            min_volume_ratio: 1.0,
            inverted: 0,
            energy: 0.0,
        };
    }

    /// The deviation energy `E = 1/2 d'^T M d' + 1/2 d^T K d` (J) of the current state.
    pub fn energy(&self) -> f64 {
        let (offsets, columns, values) = self.stiffness.csr_data();
        let mut potential = 0.0;
        let mut kinetic = 0.0;
        for i in 0..self.d.len() {
            let mut kd = DVec3::ZERO;
            for e in offsets[i]..offsets[i + 1] {
                kd += values[e] * self.d[columns[e]];
            }
            potential += self.d[i].dot(kd);
            kinetic += self.mass[i] * self.v[i].length_squared();
        }
        0.5 * (kinetic + potential)
    }

    /// The report of the last frame (zeros and a volume ratio of 1 before the first).
    pub fn report(&self) -> StepReport {
        self.report
    }

    /// `max_i |d_i|` (m) after the last frame.
    pub fn max_deviation(&self) -> f64 {
        self.report.max_deviation
    }

    /// `min_t det D_s(x) / det D_s(x^rest)` after the last frame; at or below zero a
    /// tet has inverted.
    pub fn min_volume_ratio(&self) -> f64 {
        self.report.min_volume_ratio
    }

    /// The deviation `d` of every lattice vertex (zero at the pinned ones).
    pub fn deviation(&self) -> &[DVec3] {
        &self.deviation
    }

    /// The lattice at `x = s + d`.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// The last frame's targets `s`.
    pub fn targets(&self) -> &[DVec3] {
        &self.targets
    }

    /// The lattice's rest positions.
    pub fn rest(&self) -> &[DVec3] {
        &self.rest
    }

    /// The lattice's tets.
    pub fn tets(&self) -> &[[u32; 4]] {
        &self.tets
    }

    /// Number of lattice vertices.
    pub fn vertex_count(&self) -> usize {
        self.rest.len()
    }

    /// Number of free (simulated) vertices.
    pub fn free_count(&self) -> usize {
        self.free.len()
    }

    /// Whether lattice vertex `i` is free (`None` out of range).
    pub fn is_free(&self, i: usize) -> Option<bool> {
        self.free_of.get(i).map(|&f| f != u32::MAX)
    }

    /// Total mass of the free vertices (kg).
    pub fn free_mass(&self) -> f64 {
        self.mass.iter().sum()
    }

    /// The frame step `H` (s).
    pub fn frame_dt(&self) -> f64 {
        self.frame_dt
    }

    /// The Newmark substep `h = H / substeps` (s).
    pub fn substep_dt(&self) -> f64 {
        self.h
    }

    /// The damping rate `alpha` (1/s).
    pub fn damping(&self) -> f64 {
        self.damping
    }

    /// An upper bound on the lattice's highest angular frequency (rad/s),
    /// `omega_max^2 <= max_i sum_j |K_ij| / M_ii` (Gershgorin on `M^-1 K`). Modes up to
    /// `omega` lose energy at no less than `alpha / (1 + h^2 omega^2 / 4)` to first
    /// order (see the module documentation).
    pub fn frequency_bound(&self) -> f64 {
        self.frequency_bound
    }

    /// Frames stepped since construction or the last reset.
    pub fn frames(&self) -> usize {
        self.frames
    }
}

/// A uniform grid of buckets over a box, for the nearest-vertex and point-in-tet
/// queries of the constructors.
struct Grid {
    lo: DVec3,
    cell: f64,
    dims: [usize; 3],
    offsets: Vec<usize>,
    items: Vec<u32>,
}

impl Grid {
    /// Buckets `count` items with bounds `bounds(item)` into about `target` cells over
    /// `lo .. hi`.
    fn new(
        lo: DVec3,
        hi: DVec3,
        target: usize,
        count: usize,
        bounds: impl Fn(usize) -> (DVec3, DVec3),
    ) -> Grid {
        let extent = (hi - lo).max(DVec3::splat(1e-12));
        let longest = extent.max_element();
        let cell = (extent.x * extent.y * extent.z / target.max(1) as f64)
            .cbrt()
            .max(longest / 128.0);
        let dims =
            [extent.x, extent.y, extent.z].map(|e| ((e / cell).ceil() as usize).clamp(1, 128));
        let mut grid = Grid {
            lo,
            cell,
            dims,
            offsets: vec![0; dims[0] * dims[1] * dims[2] + 1],
            items: Vec::new(),
        };
        for pass in 0..2 {
            if pass == 1 {
                for c in 1..grid.offsets.len() {
                    grid.offsets[c] += grid.offsets[c - 1];
                }
                grid.items = vec![0; grid.offsets[grid.offsets.len() - 1]];
            }
            for item in 0..count {
                let (a, b) = bounds(item);
                let (ca, cb) = (grid.cell_of(a), grid.cell_of(b));
                for k in ca[2]..=cb[2] {
                    for j in ca[1]..=cb[1] {
                        for i in ca[0]..=cb[0] {
                            let c = grid.index([i, j, k]);
                            if pass == 0 {
                                grid.offsets[c + 1] += 1;
                            } else {
                                grid.offsets[c] += 1;
                                grid.items[grid.offsets[c] - 1] = item as u32;
                            }
                        }
                    }
                }
            }
            if pass == 1 {
                // The fill advanced each start to the next cell's; shift back.
                for c in (1..grid.offsets.len()).rev() {
                    grid.offsets[c] = grid.offsets[c - 1];
                }
                grid.offsets[0] = 0;
            }
        }
        grid
    }

    /// The cell holding `p`, clamped to the grid.
    fn cell_of(&self, p: DVec3) -> [usize; 3] {
        let q = (p - self.lo) / self.cell;
        let mut c = [0; 3];
        for axis in 0..3 {
            let v = q[axis].floor();
            c[axis] = if v.is_nan() || v < 0.0 {
                0
            } else {
                (v as usize).min(self.dims[axis] - 1)
            };
        }
        c
    }

    fn index(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    fn items(&self, c: [usize; 3]) -> &[u32] {
        let i = self.index(c);
        &self.items[self.offsets[i]..self.offsets[i + 1]]
    }

    /// The `k` points of `points` nearest to `p` (squared distance, index), nearest
    /// first, into `best`; fewer when there are fewer points.
    fn nearest(&self, points: &[DVec3], p: DVec3, k: usize, best: &mut Vec<(f64, u32)>) {
        best.clear();
        let c = self.cell_of(p);
        let max_ring = self.dims.iter().copied().max().unwrap_or(1);
        for ring in 0..=max_ring {
            let lo = c.map(|v| v.saturating_sub(ring));
            let hi = [0, 1, 2].map(|a| (c[a] + ring).min(self.dims[a] - 1));
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        let chebyshev =
                            x.abs_diff(c[0]).max(y.abs_diff(c[1])).max(z.abs_diff(c[2]));
                        if chebyshev != ring {
                            continue;
                        }
                        for &item in self.items([x, y, z]) {
                            let d2 = points[item as usize].distance_squared(p);
                            if best.len() == k && d2 >= best[k - 1].0 {
                                continue;
                            }
                            let at = best.partition_point(|&(e, _)| e <= d2);
                            if best.len() == k {
                                best.pop();
                            }
                            best.insert(at, (d2, item));
                        }
                    }
                }
            }
            // Points in the rings beyond are at least `ring * cell` away.
            let reach = ring as f64 * self.cell;
            if best.len() == k && best[k - 1].0 <= reach * reach {
                break;
            }
        }
    }
}

/// Skinned targets of a lattice: influences transferred from a skin and linear blend
/// skinning with the relative matrices `A_j = M_j(t) M_j(rest)^-1` (see the module
/// documentation).
#[derive(Clone, Debug)]
pub struct LatticeSkin {
    rest: Vec<DVec3>,
    /// `LATTICE_INFLUENCES` slots per lattice vertex (weight 0 in unused slots).
    joints: Vec<u32>,
    weights: Vec<f64>,
    rest_inverse: Vec<DMat4>,
    relative: Vec<DAffine3>,
}

impl LatticeSkin {
    /// Transfers `influences` of the skin's rest vertices `skin_rest` to the lattice's
    /// rest vertices `lattice_rest`, blending the `neighbors` nearest skin vertices,
    /// and inverts the rest skinning matrices `rest_matrices` (`M_j(rest)`, one per
    /// joint of the skin).
    ///
    /// Errors: counts that disagree (skin vertices and influences, matrices and the
    /// influences' joints), non-finite positions or matrices, a singular rest matrix, no
    /// skin vertex, `neighbors == 0`, or a lattice vertex whose transferred weights sum
    /// to zero.
    pub fn new(
        lattice_rest: &[DVec3],
        skin_rest: &[Vec3],
        influences: &Influences,
        rest_matrices: &[Mat4],
        neighbors: usize,
    ) -> Result<Self> {
        if skin_rest.is_empty() {
            return Err(Error::invalid_parameter(
                "skin_rest",
                "the skin has no vertices to transfer influences from",
            ));
        }
        if neighbors == 0 {
            return Err(Error::invalid_parameter(
                "neighbors",
                "the influence transfer needs at least one skin vertex per lattice vertex, got 0",
            ));
        }
        if influences.vertex_count() != skin_rest.len() {
            return Err(Error::DimensionMismatch {
                what: "skin influences (one per rest skin vertex)",
                expected: skin_rest.len(),
                got: influences.vertex_count(),
            });
        }
        if rest_matrices.len() != influences.joint_count() {
            return Err(Error::DimensionMismatch {
                what: "rest skinning matrices (one per joint of the skin)",
                expected: influences.joint_count(),
                got: rest_matrices.len(),
            });
        }
        if let Some(index) = skin_rest.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "rest skin positions",
                index,
            });
        }
        if let Some(index) = lattice_rest.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "lattice rest positions",
                index,
            });
        }
        let mut rest_inverse = Vec::with_capacity(rest_matrices.len());
        for (j, m) in rest_matrices.iter().enumerate() {
            if !m.is_finite() {
                return Err(Error::NonFinite {
                    what: "rest skinning matrices",
                    index: j,
                });
            }
            let m = m.as_dmat4();
            let linear = DMat3::from_mat4(m);
            let scale = (linear.x_axis.length_squared()
                + linear.y_axis.length_squared()
                + linear.z_axis.length_squared())
                / 3.0;
            let det = linear.determinant();
            if det.is_nan() || det.abs() <= 1e-12 * scale.powf(1.5) {
                return Err(Error::invalid_parameter(
                    "rest_matrices",
                    format!("the rest skinning matrix of joint {j} is singular (det {det})"),
                ));
            }
            rest_inverse.push(m.inverse());
        }
        let points: Vec<DVec3> = skin_rest.iter().map(|p| p.as_dvec3()).collect();
        let (lo, hi) = points.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let grid = Grid::new(lo, hi, points.len(), points.len(), |i| {
            (points[i], points[i])
        });
        let scale = (hi - lo).length().max(f64::MIN_POSITIVE);
        let width = LATTICE_INFLUENCES;
        let mut joints = vec![0u32; lattice_rest.len() * width];
        let mut weights = vec![0.0f64; lattice_rest.len() * width];
        let mut best = Vec::with_capacity(neighbors + 1);
        let mut r: Vec<f64> = Vec::with_capacity(neighbors + 1);
        let mut shepard: Vec<f64> = Vec::with_capacity(neighbors);
        let mut blend: Vec<(u32, f64)> = Vec::new();
        for (i, &x) in lattice_rest.iter().enumerate() {
            grid.nearest(&points, x, neighbors + 1, &mut best);
            r.clear();
            r.extend(best.iter().map(|&(d2, _)| d2.sqrt()));
            let used = best.len().min(neighbors);
            let far = if best.len() > neighbors {
                r[neighbors]
            } else {
                f64::INFINITY
            };
            // Modified Shepard weights W_m = ((R - r_m)_+ / (R r_m))^2.
            shepard.clear();
            shepard.resize(used, 0.0);
            if r[0] <= 1e-12 * scale {
                shepard.fill(0.0);
                shepard[0] = 1.0;
            } else {
                for (w, &rm) in shepard.iter_mut().zip(&r) {
                    *w = if far.is_finite() {
                        ((far - rm).max(0.0) / (far * rm)).powi(2)
                    } else {
                        1.0 / (rm * rm)
                    };
                }
                if shepard.iter().sum::<f64>() <= 0.0 {
                    // All `used` vertices as far as the next one: equal weights.
                    shepard.fill(1.0);
                }
            }
            let total: f64 = shepard.iter().sum();
            blend.clear();
            for (&w, &(_, p)) in shepard.iter().zip(&best) {
                let (js, ws) = influences
                    .vertex(p as usize)
                    .expect("internal invariant: the influences have one row per skin vertex");
                for (&j, &wj) in js.iter().zip(ws) {
                    if wj == 0.0 {
                        continue;
                    }
                    let share = w / total * f64::from(wj);
                    match blend.iter_mut().find(|(bj, _)| *bj == j) {
                        Some((_, acc)) => *acc += share,
                        None => blend.push((j, share)),
                    }
                }
            }
            blend.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()).then(a.0.cmp(&b.0)));
            blend.truncate(width);
            let sum: f64 = blend.iter().map(|(_, w)| w).sum();
            if sum.is_nan() || sum.abs() <= 1e-9 {
                return Err(Error::invalid_parameter(
                    "influences",
                    format!(
                        "lattice vertex {i} gets skin weights that sum to {sum} from its \
                         nearest skin vertices"
                    ),
                ));
            }
            for (slot, &(j, w)) in blend.iter().enumerate() {
                joints[i * width + slot] = j;
                weights[i * width + slot] = w / sum;
            }
        }
        let relative = vec![DAffine3::IDENTITY; rest_inverse.len()];
        Ok(LatticeSkin {
            rest: lattice_rest.to_vec(),
            joints,
            weights,
            rest_inverse,
            relative,
        })
    }

    /// The lattice targets `s_i = sum_j w_ij A_j x_i^rest` for the skinning matrices
    /// `matrices` (`M_j(t)`, one per joint), into `out` (one per lattice vertex).
    /// Allocation-free.
    pub fn targets(&mut self, matrices: &[Mat4], out: &mut [DVec3]) -> Result<()> {
        if matrices.len() != self.rest_inverse.len() {
            return Err(Error::DimensionMismatch {
                what: "skinning matrices (one per joint of the skin)",
                expected: self.rest_inverse.len(),
                got: matrices.len(),
            });
        }
        if out.len() != self.rest.len() {
            return Err(Error::DimensionMismatch {
                what: "lattice targets (one per lattice vertex)",
                expected: self.rest.len(),
                got: out.len(),
            });
        }
        for (j, ((a, m), inv)) in self
            .relative
            .iter_mut()
            .zip(matrices)
            .zip(&self.rest_inverse)
            .enumerate()
        {
            if !m.is_finite() {
                return Err(Error::NonFinite {
                    what: "skinning matrices",
                    index: j,
                });
            }
            *a = DAffine3::from_mat4(m.as_dmat4() * *inv);
        }
        let width = LATTICE_INFLUENCES;
        for (i, (o, x)) in out.iter_mut().zip(&self.rest).enumerate() {
            let mut s = DVec3::ZERO;
            for slot in i * width..(i + 1) * width {
                let w = self.weights[slot];
                if w != 0.0 {
                    s += w * self.relative[self.joints[slot] as usize].transform_point3(*x);
                }
            }
            *o = s;
        }
        Ok(())
    }

    /// Joints and weights of lattice vertex `i` (unused slots have weight 0).
    pub fn vertex(&self, i: usize) -> Option<(&[u32], &[f64])> {
        let range = i * LATTICE_INFLUENCES..(i + 1) * LATTICE_INFLUENCES;
        Some((self.joints.get(range.clone())?, self.weights.get(range)?))
    }

    /// Number of joints of the skin.
    pub fn joint_count(&self) -> usize {
        self.rest_inverse.len()
    }

    /// Number of lattice vertices.
    pub fn vertex_count(&self) -> usize {
        self.rest.len()
    }
}

/// One embedded skin vertex: its tet's corners and barycentric coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Embedded {
    vertex: u32,
    corners: [u32; 4],
    beta: [f64; 4],
}

/// The drawn mesh's vertices inside the lattice, with their tets and barycentric
/// coordinates at the rest pose: `drawn_v = skinned_v + sum_k beta_k d_(tet_k)`.
#[derive(Clone, Debug)]
pub struct SurfaceEmbedding {
    vertex_count: usize,
    lattice_vertices: usize,
    embedded: Vec<Embedded>,
}

/// Barycentric coordinates of `p` in the tet with corners `c`.
fn barycentric(c: [DVec3; 4], p: DVec3) -> Option<[f64; 4]> {
    let m = DMat3::from_cols(c[1] - c[0], c[2] - c[0], c[3] - c[0]);
    let det = m.determinant();
    if !det.is_normal() {
        return None;
    }
    let l = m.inverse() * (p - c[0]);
    Some([1.0 - l.x - l.y - l.z, l.x, l.y, l.z])
}

impl SurfaceEmbedding {
    /// Finds the lattice tet holding each rest vertex of `skin_rest` (the one where it
    /// is deepest inside when it lies on shared faces). Errors: an empty lattice or
    /// non-finite positions.
    pub fn new(lattice: &TetMesh, skin_rest: &[Vec3]) -> Result<Self> {
        check_lattice(lattice)?;
        if let Some(index) = skin_rest.iter().position(|p| !p.is_finite()) {
            return Err(Error::NonFinite {
                what: "rest skin positions",
                index,
            });
        }
        let bounds = lattice
            .bounds()
            .expect("internal invariant: the lattice has vertices");
        let (lo, hi) = (bounds.min, bounds.max);
        let corners: Vec<[DVec3; 4]> = (0..lattice.tet_count())
            .map(|t| lattice.corners(t))
            .collect();
        let grid = Grid::new(lo, hi, corners.len().div_ceil(2), corners.len(), |t| {
            let c = corners[t];
            (
                c[0].min(c[1]).min(c[2].min(c[3])),
                c[0].max(c[1]).max(c[2].max(c[3])),
            )
        });
        let margin = 1e-9 * (hi - lo).length();
        let mut embedded = Vec::new();
        for (v, p) in skin_rest.iter().enumerate() {
            let p = p.as_dvec3();
            if p.cmplt(lo - margin).any() || p.cmpgt(hi + margin).any() {
                continue;
            }
            let mut found: Option<(f64, usize, [f64; 4])> = None;
            for &t in grid.items(grid.cell_of(p)) {
                let Some(beta) = barycentric(corners[t as usize], p) else {
                    continue;
                };
                let depth = beta.iter().copied().fold(f64::INFINITY, f64::min);
                if depth >= -INSIDE_TOLERANCE && found.is_none_or(|(best, _, _)| depth > best) {
                    found = Some((depth, t as usize, beta));
                }
            }
            if let Some((_, t, beta)) = found {
                embedded.push(Embedded {
                    vertex: v as u32,
                    corners: lattice.tets()[t],
                    beta,
                });
            }
        }
        Ok(SurfaceEmbedding {
            vertex_count: skin_rest.len(),
            lattice_vertices: lattice.vertex_count(),
            embedded,
        })
    }

    /// `out = skinned`, plus `sum_k beta_k d_(tet_k)` at the embedded vertices, for the
    /// lattice deviation `deviation` (one per lattice vertex). Allocation-free.
    pub fn apply(&self, deviation: &[DVec3], skinned: &[Vec3], out: &mut [Vec3]) -> Result<()> {
        if out.len() != skinned.len() {
            return Err(Error::DimensionMismatch {
                what: "output positions (one per skinned vertex)",
                expected: skinned.len(),
                got: out.len(),
            });
        }
        out.copy_from_slice(skinned);
        self.apply_in_place(deviation, out)
    }

    /// Adds `sum_k beta_k d_(tet_k)` to the embedded vertices of `positions` (the
    /// skinned mesh) in place. Allocation-free.
    pub fn apply_in_place(&self, deviation: &[DVec3], positions: &mut [Vec3]) -> Result<()> {
        if positions.len() != self.vertex_count {
            return Err(Error::DimensionMismatch {
                what: "skinned positions (one per vertex of the embedded mesh)",
                expected: self.vertex_count,
                got: positions.len(),
            });
        }
        if deviation.len() != self.lattice_vertices {
            return Err(Error::DimensionMismatch {
                what: "lattice deviation (one per lattice vertex)",
                expected: self.lattice_vertices,
                got: deviation.len(),
            });
        }
        for e in &self.embedded {
            let mut offset = DVec3::ZERO;
            for (&c, &b) in e.corners.iter().zip(&e.beta) {
                offset += b * deviation[c as usize];
            }
            positions[e.vertex as usize] += offset.as_vec3();
        }
        Ok(())
    }

    /// Number of mesh vertices inside the lattice.
    pub fn embedded_count(&self) -> usize {
        self.embedded.len()
    }

    /// Number of vertices of the mesh (embedded or not).
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// The embedded vertices, in increasing order.
    pub fn embedded_vertices(&self) -> impl Iterator<Item = usize> + '_ {
        self.embedded.iter().map(|e| e.vertex as usize)
    }
}

/// A soft-tissue layer on one skinned mesh: lattice targets from the skin
/// ([`LatticeSkin`]), the deviation dynamics ([`LatticeDynamics`]) and the mapping back
/// to the drawn mesh ([`SurfaceEmbedding`]). See the module documentation.
#[derive(Debug)]
pub struct SoftTissue {
    skin: LatticeSkin,
    dynamics: LatticeDynamics,
    embedding: SurfaceEmbedding,
    targets: Vec<DVec3>,
    skin_index: Option<usize>,
    region_size: f64,
}

impl SoftTissue {
    /// A layer over `region` for the skin whose rest vertices are `skin_rest`, with
    /// `influences` and rest skinning matrices `rest_matrices` (the pose the lattice was
    /// made in), stepped every `frame_dt` seconds.
    ///
    /// Errors: those of [`LatticeSkin::new`], [`LatticeDynamics::new`] and
    /// [`SurfaceEmbedding::new`].
    pub fn new(
        region: &SoftRegion,
        skin_rest: &[Vec3],
        influences: &Influences,
        rest_matrices: &[Mat4],
        params: &SoftTissueParams,
        frame_dt: f64,
    ) -> Result<Self> {
        params.validate()?;
        let dynamics = LatticeDynamics::new(region, params, frame_dt)?;
        let skin = LatticeSkin::new(
            region.lattice.positions(),
            skin_rest,
            influences,
            rest_matrices,
            params.neighbors,
        )?;
        let embedding = SurfaceEmbedding::new(&region.lattice, skin_rest)?;
        Ok(SoftTissue {
            targets: region.lattice.positions().to_vec(),
            skin,
            dynamics,
            embedding,
            skin_index: None,
            region_size: region.diagonal(),
        })
    }

    /// A layer on primitive `primitive` of `character` (an index into
    /// [`GltfCharacter::primitives`]), taking the character's current evaluation as the
    /// rest pose: its posed positions as the rest skin and its skinning matrices as
    /// `M_j(rest)`. Evaluate the character in the pose `region` was made for first
    /// (usually `evaluate(None, 0.0, ..)`). Errors: a primitive that does not exist or is
    /// not skinned, and those of [`SoftTissue::new`].
    pub fn on_character(
        character: &GltfCharacter,
        primitive: usize,
        region: &SoftRegion,
        params: &SoftTissueParams,
        frame_dt: f64,
    ) -> Result<Self> {
        let posed = character.primitives().get(primitive).ok_or_else(|| {
            Error::invalid_parameter(
                "primitive",
                format!(
                    "primitive {primitive} does not exist: the character has {}",
                    character.primitives().len()
                ),
            )
        })?;
        let (skin, influences) = character.skin_influences(primitive).ok_or_else(|| {
            Error::invalid_parameter("primitive", format!("primitive {primitive} is not skinned"))
        })?;
        let matrices = character.skinning_matrices(skin).ok_or_else(|| {
            Error::invalid_parameter("primitive", format!("skin {skin} does not exist"))
        })?;
        let mut layer = Self::new(
            region,
            &posed.positions,
            influences,
            matrices,
            params,
            frame_dt,
        )?;
        layer.skin_index = Some(skin);
        Ok(layer)
    }

    /// Advances one frame to the pose given by the skinning matrices `matrices`
    /// (`M_j(t)`, one per joint of the skin). Allocation-free.
    pub fn step(&mut self, matrices: &[Mat4]) -> Result<StepReport> {
        self.skin.targets(matrices, &mut self.targets)?;
        self.dynamics.step(&self.targets)
    }

    /// [`SoftTissue::step`] with the skinning matrices of `character`'s last evaluation
    /// (the skin this layer was built on by [`SoftTissue::on_character`]).
    pub fn step_character(&mut self, character: &GltfCharacter) -> Result<StepReport> {
        let skin = self.skin_index.ok_or_else(|| {
            Error::invalid_parameter(
                "character",
                "this layer was not built with SoftTissue::on_character; call step with the skin's matrices",
            )
        })?;
        let matrices = character.skinning_matrices(skin).ok_or_else(|| {
            Error::invalid_parameter("character", format!("the character has no skin {skin}"))
        })?;
        self.skin.targets(matrices, &mut self.targets)?;
        self.dynamics.step(&self.targets)
    }

    /// The drawn mesh: `out = skinned_positions` plus the interpolated deviation at the
    /// embedded vertices. Allocation-free.
    pub fn apply_to_surface(&self, skinned_positions: &[Vec3], out: &mut [Vec3]) -> Result<()> {
        self.embedding
            .apply(self.dynamics.deviation(), skinned_positions, out)
    }

    /// [`SoftTissue::apply_to_surface`] in place.
    pub fn apply_in_place(&self, positions: &mut [Vec3]) -> Result<()> {
        self.embedding
            .apply_in_place(self.dynamics.deviation(), positions)
    }

    /// Forgets the motion (see [`LatticeDynamics::reset`]).
    pub fn reset(&mut self) {
        self.dynamics.reset();
    }

    /// The deviation dynamics (state, energy, diagnostics).
    pub fn dynamics(&self) -> &LatticeDynamics {
        &self.dynamics
    }

    /// The lattice's skinned targets.
    pub fn skin(&self) -> &LatticeSkin {
        &self.skin
    }

    /// The drawn mesh's embedding.
    pub fn embedding(&self) -> &SurfaceEmbedding {
        &self.embedding
    }

    /// The skin this layer follows when built by [`SoftTissue::on_character`].
    pub fn skin_index(&self) -> Option<usize> {
        self.skin_index
    }

    /// The diagonal of the lattice's rest bounding box (m).
    pub fn region_size(&self) -> f64 {
        self.region_size
    }

    /// `max_i |d_i|` after the last frame (m).
    pub fn max_deviation(&self) -> f64 {
        self.dynamics.max_deviation()
    }

    /// The smallest tet volume ratio after the last frame.
    pub fn min_volume_ratio(&self) -> f64 {
        self.dynamics.min_volume_ratio()
    }

    /// The deviation energy of the current state (J).
    pub fn energy(&self) -> f64 {
        self.dynamics.energy()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::SkinWeights;
    use glam::DQuat;

    const H: f64 = 1.0 / 60.0;

    fn cube(n: usize) -> SoftRegion {
        SoftRegion::new(tet_box(DVec3::splat(0.2), [n, n, n]).unwrap()).unwrap()
    }

    fn params(damping: f64, substeps: usize) -> SoftTissueParams {
        SoftTissueParams {
            damping,
            substeps,
            ..SoftTissueParams::default()
        }
    }

    /// A pseudo-random vector per index, components in [-1, 1].
    fn noise(i: usize) -> DVec3 {
        let f = |k: f64| 2.0 * (((i as f64 + 1.0) * k).sin() * 43758.5453).fract().abs() - 1.0;
        DVec3::new(f(12.9898), f(78.233), f(37.719))
    }

    /// Targets moving at constant velocity for `moving` frames, then held.
    fn translate_then_hold(
        rest: &[DVec3],
        velocity: DVec3,
        moving: usize,
        n: usize,
    ) -> Vec<Vec<DVec3>> {
        (0..n)
            .map(|f| {
                let offset = velocity * (f.min(moving) as f64 * H);
                rest.iter().map(|x| *x + offset).collect()
            })
            .collect()
    }

    /// `K` is symmetric with a positive diagonal and `d^T K d > 0` for nonzero `d` (the
    /// cotangent Laplacian's sign was flipped), and the boundary of a box is pinned.
    #[test]
    fn stiffness_is_positive_definite_on_the_free_vertices() {
        let region = cube(4);
        assert_eq!(region.free_count(), 27);
        let mut dynamics = LatticeDynamics::new(&region, &params(0.0, 1), H).unwrap();
        let k = &dynamics.stiffness;
        for (i, row) in k.row_iter().enumerate() {
            for (&j, &v) in row.col_indices().iter().zip(row.values()) {
                let t = k.get_entry(j, i).unwrap().into_value();
                assert!(
                    (v - t).abs() <= 1e-12 * v.abs(),
                    "K[{i}][{j}] = {v}, K[{j}][{i}] = {t}"
                );
                if i == j {
                    assert!(v > 0.0, "K[{i}][{i}] = {v}");
                }
            }
        }
        for trial in 0..5 {
            for (i, d) in dynamics.d.iter_mut().enumerate() {
                *d = noise(i + 100 * trial);
            }
            assert!(dynamics.energy() > 0.0);
        }
    }

    /// Under a constant-velocity translation `s'' = 0`, so the lattice follows its
    /// targets without lag: only the rounding of the second differences remains.
    #[test]
    fn constant_velocity_translation_leaves_no_lag() {
        let region = cube(4);
        let mut dynamics = LatticeDynamics::new(&region, &params(2.0, 4), H).unwrap();
        let frames = translate_then_hold(
            region.lattice().positions(),
            DVec3::new(1.3, -0.4, 2.0),
            200,
            120,
        );
        for targets in &frames {
            let report = dynamics.step(targets).unwrap();
            assert!(report.max_deviation <= 1e-12, "{report:?}");
            assert!((report.min_volume_ratio - 1.0).abs() <= 1e-9, "{report:?}");
        }
        for (x, s) in dynamics.positions().iter().zip(frames.last().unwrap()) {
            assert!((*x - *s).length() <= 1e-12);
        }
    }

    /// Without damping, Newmark's average acceleration conserves
    /// `E = 1/2 d'^T M d' + 1/2 d^T K d` once the skin's acceleration is zero (two frames
    /// after the stop: the stop frame and the one interpolating from it), to rounding
    /// (1e-12 relative over 378 frames; measured about 1e-15).
    #[test]
    fn undamped_newmark_conserves_the_deviation_energy() {
        let region = cube(4);
        let mut dynamics = LatticeDynamics::new(&region, &params(0.0, 2), H).unwrap();
        let frames = translate_then_hold(
            region.lattice().positions(),
            DVec3::new(0.0, 1.5, 0.5),
            20,
            400,
        );
        let mut energies = Vec::new();
        for (f, targets) in frames.iter().enumerate() {
            let report = dynamics.step(targets).unwrap();
            if f >= 22 {
                energies.push(report.energy);
            }
        }
        let e0 = energies[0];
        assert!(e0 > 1e-6, "the stop excites the layer: E = {e0}");
        let drift = energies.iter().map(|e| (e - e0).abs()).fold(0.0, f64::max);
        eprintln!(
            "E = {e0:.6e} J, largest drift {drift:.2e} J over {} frames",
            energies.len()
        );
        assert!(drift <= 1e-12 * e0, "energy drift {drift:e} of {e0:e}");
    }

    /// With damping `alpha`, the free energy decays as `exp(-alpha t)`: the fitted slope
    /// of `ln E` over 3 s lies within 1% of `-alpha` when the substep resolves the
    /// lattice's modes (`h omega_max` about 0.07 here, so even the highest mode decays
    /// at `alpha / (1 + 0.0013)`); the rest of the 1% covers the oscillation of `ln E`
    /// within each period (amplitude about `alpha / (2 omega_1)`, `omega_1` some 30
    /// rad/s, averaged over a dozen periods in the window; measured: 0.03%).
    #[test]
    fn damping_decays_the_energy_at_alpha() {
        let region = cube(4);
        for alpha in [2.0, 6.0] {
            let mut dynamics = LatticeDynamics::new(&region, &params(alpha, 16), H).unwrap();
            let h_omega = dynamics.substep_dt() * dynamics.frequency_bound();
            assert!(h_omega < 0.5, "h omega_max = {h_omega}");
            let frames = translate_then_hold(
                region.lattice().positions(),
                DVec3::new(0.7, 1.5, -0.5),
                20,
                22 + 180,
            );
            let mut samples = Vec::new();
            for (f, targets) in frames.iter().enumerate() {
                let report = dynamics.step(targets).unwrap();
                if f >= 22 {
                    samples.push((f as f64 * H, report.energy.ln()));
                }
            }
            let n = samples.len() as f64;
            let (mt, me) = samples
                .iter()
                .fold((0.0, 0.0), |(a, b), (t, e)| (a + t / n, b + e / n));
            let slope = samples
                .iter()
                .map(|(t, e)| (t - mt) * (e - me))
                .sum::<f64>()
                / samples.iter().map(|(t, _)| (t - mt).powi(2)).sum::<f64>();
            eprintln!("alpha {alpha}: ln E slope {slope:.4}, h omega_max {h_omega:.3}");
            assert!(
                (slope + alpha).abs() <= 0.01 * alpha,
                "alpha {alpha}: slope {slope}"
            );
        }
    }

    /// `K` commutes with rotations, so turning and moving the whole motion rigidly turns
    /// the response: targets `R s_n + c` give deviations `R d_n`.
    #[test]
    fn the_response_turns_with_the_motion() {
        let region = cube(3);
        let rest = region.lattice().positions();
        let wobble = |f: usize| -> Vec<DVec3> {
            let t = f as f64 * H;
            let q = DQuat::from_rotation_z(0.8 * (3.0 * t).sin());
            let c = DVec3::new((5.0 * t).sin(), 0.3 * t * t, 0.0);
            rest.iter().map(|x| q * *x + c).collect()
        };
        let r = DQuat::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 1.1);
        let shift = DVec3::new(-3.0, 0.5, 7.0);
        let mut plain = LatticeDynamics::new(&region, &params(1.0, 3), H).unwrap();
        let mut turned = LatticeDynamics::new(&region, &params(1.0, 3), H).unwrap();
        let mut largest = 0.0f64;
        for f in 0..90 {
            let s = wobble(f);
            let rs: Vec<DVec3> = s.iter().map(|x| r * *x + shift).collect();
            plain.step(&s).unwrap();
            turned.step(&rs).unwrap();
            largest = largest.max(plain.max_deviation());
            for (a, b) in plain.deviation().iter().zip(turned.deviation()) {
                assert!(
                    (r * *a - *b).length() <= 1e-9 * largest.max(1e-9),
                    "frame {f}"
                );
            }
        }
        eprintln!("largest lag {largest:.3e} m");
        assert!(largest > 1e-4, "the wobble lags: {largest}");
    }

    /// Two joints over points of a box: at the rest matrices the targets are the rest
    /// lattice, and moving every joint by one rigid motion `G` moves it by `G`.
    #[test]
    fn lattice_targets_are_rest_at_rest_and_rigid_under_a_rigid_skeleton() {
        let region = cube(3);
        let points: Vec<Vec3> = (0..200)
            .map(|i| (DVec3::splat(0.1) + 0.15 * noise(i)).as_vec3())
            .collect();
        let dense: Vec<f64> = points
            .iter()
            .flat_map(|p| {
                let w = (p.x as f64 / 0.25).clamp(0.0, 1.0);
                [1.0 - w, w]
            })
            .collect();
        let weights = SkinWeights::from_dense(points.len(), 2, &dense).unwrap();
        let influences = Influences::from_sparse(&weights, 4).unwrap();
        let rest_matrices = [
            Mat4::from_rotation_translation(
                glam::Quat::from_rotation_y(0.4),
                Vec3::new(0.1, 0.0, 0.0),
            ),
            Mat4::from_scale_rotation_translation(
                Vec3::splat(1.2),
                glam::Quat::from_rotation_x(-0.3),
                Vec3::new(0.0, 0.5, 0.0),
            ),
        ];
        let lattice = region.lattice().positions();
        let mut skin = LatticeSkin::new(lattice, &points, &influences, &rest_matrices, 8).unwrap();
        for i in 0..skin.vertex_count() {
            let (_, w) = skin.vertex(i).unwrap();
            assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        let mut out = vec![DVec3::ZERO; lattice.len()];
        skin.targets(&rest_matrices, &mut out).unwrap();
        for (o, x) in out.iter().zip(lattice) {
            assert!((*o - *x).length() < 1e-6, "{o} vs {x}");
        }
        let g = Mat4::from_rotation_translation(
            glam::Quat::from_axis_angle(Vec3::new(0.3, 1.0, 0.2).normalize(), 0.9),
            Vec3::new(0.4, -0.2, 1.0),
        );
        let moved = rest_matrices.map(|m| g * m);
        skin.targets(&moved, &mut out).unwrap();
        let g = g.as_dmat4();
        for (o, x) in out.iter().zip(lattice) {
            let expected = g.transform_point3(*x);
            assert!((*o - expected).length() < 1e-6, "{o} vs {expected}");
        }
        let mut short = vec![DVec3::ZERO; 3];
        assert!(matches!(
            skin.targets(&moved, &mut short),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            skin.targets(&moved[..1], &mut out),
            Err(Error::DimensionMismatch { .. })
        ));
    }

    /// Barycentric interpolation reproduces a linear deviation field `d(x) = B x + c`
    /// at the embedded vertices and leaves the others alone.
    #[test]
    fn the_embedding_interpolates_the_deviation() {
        let region = cube(3);
        let lattice = region.lattice();
        let points: Vec<Vec3> = (0..300)
            .map(|i| (DVec3::splat(0.1) + 0.16 * noise(i)).as_vec3())
            .collect();
        let embedding = SurfaceEmbedding::new(lattice, &points).unwrap();
        let b = glam::DMat3::from_cols(noise(1), noise(2), noise(3)) * 0.01;
        let c = DVec3::new(0.001, -0.002, 0.003);
        let deviation: Vec<DVec3> = lattice.positions().iter().map(|x| b * *x + c).collect();
        let mut out = vec![Vec3::ZERO; points.len()];
        embedding.apply(&deviation, &points, &mut out).unwrap();
        let inside = |p: Vec3| p.cmpge(Vec3::ZERO).all() && p.cmple(Vec3::splat(0.2)).all();
        let embedded: Vec<usize> = embedding.embedded_vertices().collect();
        assert!(
            embedded.len() > 50 && embedded.len() < points.len(),
            "{} of {} embedded, {} inside",
            embedded.len(),
            points.len(),
            points.iter().filter(|p| inside(**p)).count()
        );
        for (v, (p, o)) in points.iter().zip(&out).enumerate() {
            if embedded.contains(&v) {
                assert!(inside(*p));
                let expected = p.as_dvec3() + b * p.as_dvec3() + c;
                assert!((o.as_dvec3() - expected).length() < 1e-7, "vertex {v}");
            } else {
                assert!(!inside(*p), "vertex {v} at {p} is inside but not embedded");
                assert_eq!(o, p);
            }
        }
    }

    #[test]
    fn bad_input_is_rejected_with_its_name() {
        let region = cube(3);
        let name = |p: SoftTissueParams| match LatticeDynamics::new(&region, &p, H) {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("{other:?}"),
        };
        let base = SoftTissueParams::default();
        assert_eq!(
            name(SoftTissueParams {
                shear_modulus: -1.0,
                ..base
            }),
            "shear_modulus"
        );
        assert_eq!(
            name(SoftTissueParams {
                shear_modulus: f64::NAN,
                ..base
            }),
            "shear_modulus"
        );
        assert_eq!(
            name(SoftTissueParams {
                density: 0.0,
                ..base
            }),
            "density"
        );
        assert_eq!(
            name(SoftTissueParams {
                damping: -0.1,
                ..base
            }),
            "damping"
        );
        assert_eq!(
            name(SoftTissueParams {
                substeps: 0,
                ..base
            }),
            "substeps"
        );
        assert_eq!(
            name(SoftTissueParams {
                neighbors: 0,
                ..base
            }),
            "neighbors"
        );
        assert!(matches!(
            LatticeDynamics::new(&region, &base, 0.0),
            Err(Error::InvalidParameter {
                name: "frame_dt",
                ..
            })
        ));
        // A single cube: every vertex is on the boundary.
        let one = SoftRegion::new(tet_box(DVec3::ONE, [1, 1, 1]).unwrap());
        assert!(matches!(
            one,
            Err(Error::InvalidParameter {
                name: "lattice",
                ..
            })
        ));
        let empty = SoftRegion::new(TetMesh::default());
        assert!(matches!(
            empty,
            Err(Error::InvalidParameter {
                name: "lattice",
                ..
            })
        ));
        let all = (0..region.lattice().vertex_count()).collect::<Vec<_>>();
        assert!(SoftRegion::with_pinned(region.lattice().clone(), &all).is_err());
        assert!(matches!(
            SoftRegion::with_pinned(region.lattice().clone(), &[10_000]),
            Err(Error::InvalidParameter { name: "pinned", .. })
        ));
        let mut dynamics = LatticeDynamics::new(&region, &base, H).unwrap();
        let mut targets = region.lattice().positions().to_vec();
        assert!(matches!(
            dynamics.step(&targets[1..]),
            Err(Error::DimensionMismatch {
                expected: 64,
                got: 63,
                ..
            })
        ));
        targets[5].y = f64::INFINITY;
        assert!(matches!(
            dynamics.step(&targets),
            Err(Error::NonFinite { index: 5, .. })
        ));
        assert_eq!(dynamics.frames(), 0);
    }
}
