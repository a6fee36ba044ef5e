//! The assembled FEM system of a tet mesh: elastic energy, forces and the sparse Hessian,
//! lumped masses, gravity, ground contact and Dirichlet constraints.
//!
//! The unknowns are the node positions `x` (three per node). The potential is
//!
//! ```text
//! Psi(x) = sum_e W_e psi(F_e(x))  -  f_ext . x  +  sum_v k/2 max(0, h - y_v)^2
//! ```
//!
//! (elasticity, gravity `f_ext = m_v g` with the lumped masses `m_v = rho sum_e W_e / 4`,
//! and a quadratic penalty against the ground plane `y = h`). Time steppers add an
//! [`Inertia`] term `c/2 sum_v m_v |x_v - z_v|^2`.
//!
//! The Hessian's sparsity pattern (CSR, both triangles, 3x3 blocks per pair of nodes that
//! share a tet) is built once, with a scatter map per element (for each of its 16 node
//! pairs the value index of the block). Assembly is owner-computes (`Partition`): each
//! rayon worker owns a slab of nodes (equal counts along the rest shape's longest axis),
//! evaluates every element touching one of them in element order (one call of
//! [`Hyperelastic::element_terms`] gives the energy, the stress and the stiffness
//! blocks) and adds into the gradient entries and Hessian rows it owns, so every value
//! receives its contributions in element order, as in a sequential scatter: race-free,
//! deterministic and independent of the thread count. Where the slabs would make the
//! workers evaluate too many elements twice (thin slabs on many threads), the elements
//! are evaluated in parallel into a buffer instead and each 3x3 block gathers its
//! contributions (the same sums in the same order). Fixed (Dirichlet) nodes
//! keep their rows and columns in the pattern; [`FemSystem::hessian`] replaces them by
//! identity rows and columns, so the matrix stays positive definite and the symbolic
//! Cholesky analysis of the pattern is reused by every Newton step.

use glam::{DMat3, DVec3};
use nalgebra_sparse::CsrMatrix;
use rayon::prelude::*;
use sinew_geometry::TetMesh;

use super::element::TetElements;
use super::energy::Hyperelastic;
use super::material::Material;
use crate::error::{Error, Result};
use crate::parallel::{Join, PartitionedMut, RayonJoin};

/// A ground plane `y = height` pushing nodes up with a quadratic penalty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ground {
    /// Height of the plane (m).
    pub height: f64,
    /// Penalty stiffness per node (N/m): energy `k/2 (height - y)^2` below the plane.
    pub stiffness: f64,
}

/// Physical parameters of [`FemSystem::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FemParams {
    /// Mass density (kg/m^3), for the lumped masses and gravity.
    pub density: f64,
    /// Gravitational acceleration (m/s^2).
    pub gravity: DVec3,
    /// Optional ground plane.
    pub ground: Option<Ground>,
}

impl Default for FemParams {
    fn default() -> Self {
        FemParams {
            density: 1000.0,
            gravity: DVec3::ZERO,
            ground: None,
        }
    }
}

/// A Dirichlet condition: node `vertex` held at `position`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fixed {
    /// The node.
    pub vertex: usize,
    /// Its prescribed position.
    pub position: DVec3,
}

/// The inertia term of an incremental potential, `weight/2 sum_v m_v |x_v - target_v|^2`
/// (implicit Euler: `weight = 1/h^2`, `target = x_n + h v_n`), with an optional
/// stiffness-proportional damping term.
#[derive(Clone, Copy, Debug)]
pub struct Inertia<'a> {
    /// Per node target positions.
    pub target: &'a [DVec3],
    /// Weight (1/s^2).
    pub weight: f64,
    /// Stiffness-proportional Rayleigh damping of the step, if any.
    pub damping: Option<StiffnessDamping<'a>>,
}

impl<'a> Inertia<'a> {
    /// The inertia term alone (no stiffness damping).
    pub fn new(target: &'a [DVec3], weight: f64) -> Self {
        Inertia {
            target,
            weight,
            damping: None,
        }
    }
}

/// The dissipation of stiffness-proportional Rayleigh damping in an implicit Euler step,
/// `weight/2 (x - start)^T K (x - start)` with `K` a fixed stiffness matrix on the
/// system's Hessian pattern ([`FemSystem::stiffness_values`] at the step's start) and
/// `weight = beta / h`: its gradient `weight K (x - start)` is the damping force
/// `-beta K v` at `v = (x - start) / h`.
#[derive(Clone, Copy, Debug)]
pub struct StiffnessDamping<'a> {
    /// The values of `K` on [`FemSystem::hessian_matrix`]'s pattern.
    pub stiffness: &'a [f64],
    /// The positions at the step's start.
    pub start: &'a [DVec3],
    /// `beta / h` (dimensionless).
    pub weight: f64,
}

/// Per-element quantities of the deformed state, for statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StrainStats {
    /// Largest Frobenius norm of the Green strain `E = (F^T F - I)/2` over the elements.
    pub max_strain: f64,
    /// Smallest `det F`.
    pub min_det: f64,
    /// Number of elements with `det F <= 0`.
    pub inverted: usize,
}

/// The assembled system; see the module documentation.
#[derive(Clone, Debug)]
pub struct FemSystem {
    elements: TetElements,
    material: Material,
    /// `psi(I)`: nonzero for the Stable Neo-Hookean energies.
    rest_density: f64,
    rest: Vec<DVec3>,
    mass: Vec<f64>,
    gravity: DVec3,
    /// `f_ext`: gravity `m_v g` plus the nodal loads.
    external: Vec<DVec3>,
    ground: Option<Ground>,
    fixed: Vec<Fixed>,
    is_fixed: Vec<bool>,
    hessian: CsrMatrix<f64>,
    /// The scatter map inverted into a gather of 3x3 blocks (a CSR of contributions):
    /// the Hessian block number `k` (node `v`'s blocks are `node_blocks[v]..node_blocks[v
    /// + 1]`, one per neighbour in column order) is the sum of the element blocks
    /// `block_sources[block_source_offsets[k]..block_source_offsets[k + 1]]`, in element
    /// order. A source is `2 (10 e + p) + t`: upper block `p` (see [`upper_block`]) of
    /// element `e`, transposed when `t = 1` (a block below the element's diagonal).
    node_blocks: Vec<usize>,
    block_source_offsets: Vec<usize>,
    block_sources: Vec<u32>,
    /// The same for the gradient: node `v` sums the element-gradient entries
    /// `4 e + i` listed in `gradient_sources[gradient_source_offsets[v]..]`.
    gradient_source_offsets: Vec<usize>,
    gradient_sources: Vec<u32>,
    /// Value index of each diagonal entry, per degree of freedom.
    diagonal: Vec<usize>,
    /// Value indices of off-diagonal entries in a fixed row or a fixed column.
    constrained_entries: Vec<usize>,
    element_energy: Vec<f64>,
    /// The element forces and the ten upper 3x3 blocks of every element Hessian, for
    /// the gather: empty (720 bytes per element saved) unless a pass without the
    /// owner-computes split has run.
    element_gradient: Vec<[DVec3; 4]>,
    element_hessian: Vec<[f64; UPPER_LEN]>,
    /// Per element and node pair `(i, j)` (index `4 i + j`), the value index of entry
    /// `(0, 0)` of its 3x3 block in the CSR values (rows of node `i` follow at the row
    /// length of node `i`): the scatter map of [`FemSystem::owner_pass`].
    value_base: Vec<[u32; 16]>,
    /// The owner-computes partition for the current thread count, built on first use.
    partition: Option<Partition>,
    /// A stamp of the objective, fresh from [`next_revision`] at construction and at
    /// every change of the loads or a Dirichlet target: a solver may reuse a gradient it
    /// computed at the same stamp (unique across systems, so one solver used with two
    /// systems never mistakes one for the other; a clone shares the stamp only while it
    /// has the same objective).
    revision: u64,
    /// A stamp of what a prefactored extension of the Dirichlet displacement depends on
    /// (the rest shape, the material and the fixed set), fresh from [`next_revision`] at
    /// construction only: none of them changes afterwards.
    layout: u64,
}

/// A process-wide counter of objective stamps ([`FemSystem`]'s `revision`).
fn next_revision() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// An owner-computes split of the assembly over `parts` workers. The nodes are cut into
/// `parts` slabs of equal count along the longest axis of the rest shape's bounding box
/// (a spatial cut, so that few elements straddle two slabs whatever the node numbering:
/// a mesher's order can be anything). Part `t` owns the nodes of its slab (their gradient
/// entries and Hessian rows) and evaluates every element that touches one of them, in
/// ascending order, adding only into what it owns. Every value then receives its
/// contributions in element order, as in a sequential scatter, so the result does not
/// depend on the split; elements on a slab boundary are evaluated once per part that they
/// touch.
#[derive(Clone, Debug)]
struct Partition {
    parts: usize,
    /// The part owning each node.
    owner: Vec<u32>,
    /// The nodes each part owns, ascending.
    nodes: Vec<Vec<u32>>,
    elements: Vec<Vec<u32>>,
    /// The part owning each element's first node: the one that writes its energy.
    first_owner: Vec<u32>,
    /// Whether the duplicated work is small enough for the split to pay (at most a
    /// quarter more element evaluations than elements); otherwise the assembly runs in
    /// the element-parallel pass and the gather.
    usable: bool,
}

impl Partition {
    fn new(tets: &[[u32; 4]], rest: &[DVec3], parts: usize) -> Self {
        let n = rest.len();
        let (lo, hi) = rest.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let extent = hi - lo;
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        // Nodes by their coordinate on the axis (ties by index: deterministic).
        let mut order: Vec<u32> = (0..n as u32).collect();
        order.sort_by(|&a, &b| {
            rest[a as usize][axis]
                .total_cmp(&rest[b as usize][axis])
                .then(a.cmp(&b))
        });
        let mut owner = vec![0u32; n];
        let mut nodes = vec![Vec::new(); parts];
        for (rank, &v) in order.iter().enumerate() {
            let t = rank * parts / n.max(1);
            owner[v as usize] = t as u32;
            nodes[t].push(v);
        }
        for list in &mut nodes {
            list.sort_unstable();
        }
        let mut elements = vec![Vec::new(); parts];
        for (e, tet) in tets.iter().enumerate() {
            let mut seen = [u32::MAX; 4];
            for (k, &v) in tet.iter().enumerate() {
                let t = owner[v as usize];
                if !seen[..k].contains(&t) {
                    elements[t as usize].push(e as u32);
                }
                seen[k] = t;
            }
        }
        let evaluated: usize = elements.iter().map(Vec::len).sum();
        let first_owner = tets.iter().map(|tet| owner[tet[0] as usize]).collect();
        Partition {
            parts,
            owner,
            nodes,
            first_owner,
            usable: 4 * evaluated <= 5 * tets.len(),
            elements,
        }
    }
}

/// Elements per task of the element-parallel pass.
const ELEMENT_CHUNK: usize = 64;
/// Nodes per task of the Hessian gather.
const NODE_CHUNK: usize = 64;

/// What a [`FemSystem::owner_pass`] computes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Pass {
    Gradient,
    Hessian,
    Both,
}

fn fixed_error(message: String) -> Error {
    Error::InvalidParameter {
        name: "fixed",
        message,
    }
}

impl FemSystem {
    /// Builds the system of `mesh` (its positions are the rest shape) for `material`.
    /// Errors: bad rest elements (see [`TetElements::new`]), a non-positive density,
    /// non-finite gravity or ground, out-of-range fixed vertices.
    pub fn new(
        mesh: &TetMesh,
        material: Material,
        params: &FemParams,
        fixed: &[Fixed],
    ) -> Result<Self> {
        if !(params.density.is_finite() && params.density > 0.0) {
            return Err(Error::invalid_parameter(
                "density",
                format!(
                    "the density must be positive and finite, got {}",
                    params.density
                ),
            ));
        }
        if !params.gravity.is_finite() {
            return Err(Error::invalid_parameter(
                "gravity",
                "gravity must be finite",
            ));
        }
        if let Some(g) = params.ground
            && !(g.height.is_finite() && g.stiffness.is_finite() && g.stiffness >= 0.0)
        {
            return Err(Error::invalid_parameter(
                "ground",
                "the ground height must be finite and its stiffness finite and non-negative",
            ));
        }
        let elements = TetElements::new(mesh)?;
        let n = mesh.vertex_count();
        let mut is_fixed = vec![false; n];
        for (k, f) in fixed.iter().enumerate() {
            if f.vertex >= n {
                return Err(fixed_error(format!(
                    "fixed[{k}]: vertex {} is out of range (the mesh has {n})",
                    f.vertex
                )));
            }
            if !f.position.is_finite() {
                return Err(fixed_error(format!(
                    "fixed[{k}]: the position is not finite"
                )));
            }
            is_fixed[f.vertex] = true;
        }
        let mut mass = vec![0.0; n];
        for (tet, &w) in elements.tets().iter().zip(elements.volumes()) {
            for &v in tet {
                mass[v as usize] += params.density * w / 4.0;
            }
        }

        // Node adjacency (each node is its own neighbour), sorted.
        let mut neighbours: Vec<Vec<u32>> = (0..n as u32).map(|v| vec![v]).collect();
        for tet in elements.tets() {
            for &a in tet {
                for &b in tet {
                    neighbours[a as usize].push(b);
                }
            }
        }
        for list in &mut neighbours {
            list.sort_unstable();
            list.dedup();
        }
        let mut offsets = Vec::with_capacity(3 * n + 1);
        offsets.push(0usize);
        let mut columns = Vec::new();
        for list in &neighbours {
            for _a in 0..3 {
                for &w in list {
                    for c in 0..3 {
                        columns.push(3 * w as usize + c);
                    }
                }
                offsets.push(columns.len());
            }
        }
        let nnz = columns.len();
        let mut diagonal = vec![0; 3 * n];
        let mut constrained_entries = Vec::new();
        for (v, list) in neighbours.iter().enumerate() {
            for a in 0..3 {
                let row = 3 * v + a;
                for (k, &w) in list.iter().enumerate() {
                    for c in 0..3 {
                        let index = offsets[row] + 3 * k + c;
                        let col = 3 * w as usize + c;
                        if col == row {
                            diagonal[row] = index;
                        } else if is_fixed[v] || is_fixed[w as usize] {
                            constrained_entries.push(index);
                        }
                    }
                }
            }
        }
        let m = elements.len();
        // A gather source is `2 (10 e + p) + t` (see `block_sources`).
        if m.checked_mul(2 * 10).is_none_or(|c| c > u32::MAX as usize) {
            return Err(Error::invalid_parameter(
                "mesh",
                format!("{m} tetrahedra: too many for the 32-bit assembly map"),
            ));
        }
        // Scatter map (per element and node pair, the slot of node j in node i's list),
        // then inverted by a counting sort into the gather lists.
        let mut block_slot = Vec::with_capacity(m);
        for tet in elements.tets() {
            let mut slots = [0u32; 16];
            for i in 0..4 {
                let list = &neighbours[tet[i] as usize];
                for j in 0..4 {
                    // Present by construction.
                    slots[4 * i + j] = list.binary_search(&tet[j]).unwrap_or(0) as u32;
                }
            }
            block_slot.push(slots);
        }
        let mut node_blocks = Vec::with_capacity(n + 1);
        node_blocks.push(0usize);
        for list in &neighbours {
            node_blocks.push(node_blocks.last().copied().unwrap_or(0) + list.len());
        }
        let blocks = node_blocks[n];
        let block_of = |tet: &[u32; 4], slots: &[u32; 16], i: usize, j: usize| {
            node_blocks[tet[i] as usize] + slots[4 * i + j] as usize
        };
        let mut block_source_offsets = vec![0usize; blocks + 1];
        for (tet, slots) in elements.tets().iter().zip(&block_slot) {
            for i in 0..4 {
                for j in 0..4 {
                    block_source_offsets[block_of(tet, slots, i, j) + 1] += 1;
                }
            }
        }
        for k in 0..blocks {
            block_source_offsets[k + 1] += block_source_offsets[k];
        }
        let mut cursor = block_source_offsets.clone();
        let mut block_sources = vec![0u32; 16 * m];
        for (e, (tet, slots)) in elements.tets().iter().zip(&block_slot).enumerate() {
            for i in 0..4 {
                for j in 0..4 {
                    let k = block_of(tet, slots, i, j);
                    // Block (i, j) is the upper block (i, j), or the transpose of the
                    // upper block (j, i).
                    let source =
                        2 * (10 * e + upper_block(i.min(j), i.max(j))) + usize::from(i > j);
                    block_sources[cursor[k]] = source as u32;
                    cursor[k] += 1;
                }
            }
        }
        let mut gradient_source_offsets = vec![0usize; n + 1];
        for tet in elements.tets() {
            for &v in tet {
                gradient_source_offsets[v as usize + 1] += 1;
            }
        }
        for v in 0..n {
            gradient_source_offsets[v + 1] += gradient_source_offsets[v];
        }
        let mut cursor = gradient_source_offsets.clone();
        let mut gradient_sources = vec![0u32; 4 * m];
        for (e, tet) in elements.tets().iter().enumerate() {
            for (i, &v) in tet.iter().enumerate() {
                gradient_sources[cursor[v as usize]] = (4 * e + i) as u32;
                cursor[v as usize] += 1;
            }
        }
        if nnz > u32::MAX as usize {
            return Err(Error::invalid_parameter(
                "mesh",
                format!("{nnz} Hessian entries: too many for the 32-bit assembly map"),
            ));
        }
        let value_base = elements
            .tets()
            .iter()
            .zip(&block_slot)
            .map(|(tet, slots)| {
                std::array::from_fn(|ij| {
                    (offsets[3 * tet[ij / 4] as usize] + 3 * slots[ij] as usize) as u32
                })
            })
            .collect();
        let hessian = CsrMatrix::try_from_csr_data(3 * n, 3 * n, offsets, columns, vec![0.0; nnz])
            .map_err(|e| Error::LinearAlgebra(format!("Hessian pattern: {e}")))?;
        let external = mass.iter().map(|&m| m * params.gravity).collect();
        Ok(FemSystem {
            elements,
            material,
            rest_density: material.psi(DMat3::IDENTITY),
            rest: mesh.positions().to_vec(),
            mass,
            gravity: params.gravity,
            external,
            ground: params.ground,
            fixed: fixed.to_vec(),
            is_fixed,
            hessian,
            node_blocks,
            block_source_offsets,
            block_sources,
            gradient_source_offsets,
            gradient_sources,
            diagonal,
            constrained_entries,
            element_energy: vec![0.0; m],
            element_gradient: Vec::new(),
            element_hessian: Vec::new(),
            value_base,
            partition: None,
            revision: next_revision(),
            layout: next_revision(),
        })
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.rest.len()
    }

    /// The elements.
    pub fn elements(&self) -> &TetElements {
        &self.elements
    }

    /// The material.
    pub fn material(&self) -> &Material {
        &self.material
    }

    /// Rest positions.
    pub fn rest_positions(&self) -> &[DVec3] {
        &self.rest
    }

    /// Lumped node masses (kg).
    pub fn masses(&self) -> &[f64] {
        &self.mass
    }

    /// The Dirichlet conditions.
    pub fn fixed(&self) -> &[Fixed] {
        &self.fixed
    }

    /// Whether node `v` is fixed.
    pub fn is_fixed(&self, v: usize) -> bool {
        self.is_fixed[v]
    }

    /// Gravity.
    pub fn gravity(&self) -> DVec3 {
        self.gravity
    }

    /// The external nodal forces `f_ext` (gravity plus loads, N).
    pub fn external_forces(&self) -> &[DVec3] {
        &self.external
    }

    /// Euclidean norm of the external forces on the free nodes (N): the force scale that
    /// solver tolerances are relative to (with the initial residual).
    pub fn external_force_norm(&self) -> f64 {
        self.external
            .iter()
            .enumerate()
            .filter(|(v, _)| !self.is_fixed[*v])
            .map(|(_, f)| f.length_squared())
            .sum::<f64>()
            .sqrt()
    }

    /// Sets nodal loads (N, one per node) in addition to gravity:
    /// `f_ext = m_v g + loads_v`.
    pub fn set_loads(&mut self, loads: &[DVec3]) -> Result<()> {
        self.check_len("loads", loads.len())?;
        if let Some(node) = loads.iter().position(|f| !f.is_finite()) {
            return Err(Error::NonFinite {
                what: "loads",
                index: node,
            });
        }
        for v in 0..loads.len() {
            self.external[v] = self.mass[v] * self.gravity + loads[v];
        }
        self.revision = next_revision();
        Ok(())
    }

    /// The ground plane, if any.
    pub fn ground(&self) -> Option<Ground> {
        self.ground
    }

    /// The Hessian of the last [`FemSystem::hessian`] call (Dirichlet rows and columns
    /// replaced by identity), on the fixed pattern.
    pub fn hessian_matrix(&self) -> &CsrMatrix<f64> {
        &self.hessian
    }

    /// Value indices of the diagonal entries per degree of freedom (`3 v + axis`).
    pub fn diagonal_indices(&self) -> &[usize] {
        &self.diagonal
    }

    /// Sets the fixed nodes of `x` to their prescribed positions.
    pub fn apply_fixed(&self, x: &mut [DVec3]) {
        for f in &self.fixed {
            x[f.vertex] = f.position;
        }
    }

    /// Moves every Dirichlet target to `from + t (to - from)` (one entry per condition,
    /// in the order of [`FemSystem::fixed`]); `t >= 1` sets `to` exactly. The targets of
    /// a load step at fraction `t` of a prescribed displacement.
    pub(crate) fn set_fixed_between(&mut self, from: &[DVec3], to: &[DVec3], t: f64) {
        for ((slot, &a), &b) in self.fixed.iter_mut().zip(from).zip(to) {
            slot.position = if t >= 1.0 { b } else { a + t * (b - a) };
        }
        self.revision = next_revision();
    }

    /// The stamp of the rest shape, material and fixed set (see `layout`).
    pub(crate) fn layout(&self) -> u64 {
        self.layout
    }

    /// The element where the material is undefined at `x` (Neo-Hookean with
    /// `det F <= 0`) with the smallest `det F`, and that `det F`; `None` when the energy
    /// is defined everywhere (always, for the models defined under inversion). Ties go to
    /// the lowest index, so the answer does not depend on the thread count.
    pub fn most_inverted(&self, x: &[DVec3]) -> Result<Option<(usize, f64)>> {
        self.check_len("positions", x.len())?;
        let el = &self.elements;
        let material = &self.material;
        Ok((0..el.len())
            .into_par_iter()
            .with_min_len(256)
            .filter_map(|e| {
                let f = el.deformation_gradient(e, x);
                (!material.psi(f).is_finite()).then(|| (e, f.determinant()))
            })
            .reduce_with(smaller_det))
    }

    /// Changes the prescribed position of the `k`-th Dirichlet condition.
    pub fn set_fixed_position(&mut self, k: usize, position: DVec3) -> Result<()> {
        if !position.is_finite() {
            return Err(fixed_error(format!(
                "fixed[{k}]: the position is not finite"
            )));
        }
        let slot = self
            .fixed
            .get_mut(k)
            .ok_or_else(|| fixed_error(format!("fixed[{k}] does not exist")))?;
        slot.position = position;
        self.revision = next_revision();
        Ok(())
    }

    /// The lengths of an inertia term's target and of its stiffness damping.
    fn check_inertia(&self, inertia: Option<&Inertia>) -> Result<()> {
        let Some(i) = inertia else {
            return Ok(());
        };
        self.check_len("inertia target", i.target.len())?;
        if let Some(d) = i.damping {
            self.check_len("damping start positions", d.start.len())?;
            if d.stiffness.len() != self.hessian.nnz() {
                return Err(Error::DimensionMismatch {
                    what: "damping stiffness values (the Hessian pattern)",
                    expected: self.hessian.nnz(),
                    got: d.stiffness.len(),
                });
            }
        }
        Ok(())
    }

    fn check_len(&self, what: &'static str, len: usize) -> Result<()> {
        if len != self.rest.len() {
            return Err(Error::DimensionMismatch {
                what,
                expected: self.rest.len(),
                got: len,
            });
        }
        Ok(())
    }

    /// The elastic energy `sum_e W_e psi(F_e)` alone (`+inf` where a material is
    /// undefined, e.g. an inverted Neo-Hookean element).
    pub fn elastic_energy(&self, x: &[DVec3]) -> Result<f64> {
        self.check_len("positions", x.len())?;
        let el = &self.elements;
        let material = &self.material;
        Ok((0..el.len())
            .into_par_iter()
            .map(|e| el.volumes()[e] * material.psi(el.deformation_gradient(e, x)))
            .sum())
    }

    /// The external potential: `-f_ext . (x - X)` (measured from the rest positions `X`)
    /// plus the ground penalty.
    pub fn external_energy(&self, x: &[DVec3]) -> f64 {
        let mut e = 0.0;
        for (v, &p) in x.iter().enumerate() {
            e -= self.external[v].dot(p - self.rest[v]);
            if let Some(g) = self.ground {
                let d = g.height - p.y;
                if d > 0.0 {
                    e += 0.5 * g.stiffness * d * d;
                }
            }
        }
        e
    }

    /// The stamp of the objective: it changes whenever the loads or a Dirichlet target
    /// do, so an energy or gradient computed at the same stamp and the same
    /// positions (and inertia term) is still exact.
    pub(crate) fn revision(&self) -> u64 {
        self.revision
    }

    /// Adds `scale` times the inertia term's gradient `c M (x - z)` (and the stiffness
    /// damping's `b K (x - x_n)`) to `gradient` and returns `scale` times their energy.
    pub(crate) fn add_inertia(
        &self,
        x: &[DVec3],
        inertia: &Inertia,
        scale: f64,
        gradient: &mut [DVec3],
    ) -> f64 {
        let weight = scale * inertia.weight;
        for v in 0..x.len() {
            gradient[v] += weight * self.mass[v] * (x[v] - inertia.target[v]);
        }
        let mut energy = scale * self.inertia_energy(x, Some(inertia));
        if let Some(d) = inertia.damping {
            energy += scale * self.damping_terms(x, &d, Some((scale, gradient)));
        }
        energy
    }

    /// Adds the stiffness damping's gradient `b K (x - x_n)` to `gradient`.
    pub(crate) fn add_damping(
        &self,
        x: &[DVec3],
        damping: &StiffnessDamping,
        gradient: &mut [DVec3],
    ) {
        self.damping_terms(x, damping, Some((1.0, gradient)));
    }

    /// The stiffness damping's energy `b/2 u^T K u`, `u = x - x_n`, adding
    /// `scale b K u` to the gradient when one is given.
    fn damping_terms(
        &self,
        x: &[DVec3],
        d: &StiffnessDamping,
        mut gradient: Option<(f64, &mut [DVec3])>,
    ) -> f64 {
        let offsets = self.hessian.row_offsets();
        let columns = self.hessian.col_indices();
        let mut energy = 0.0;
        for v in 0..x.len() {
            let mut ku = DVec3::ZERO;
            for a in 0..3 {
                let row = 3 * v + a;
                let mut sum = 0.0;
                for k in offsets[row]..offsets[row + 1] {
                    let c = columns[k];
                    sum += d.stiffness[k] * (x[c / 3][c % 3] - d.start[c / 3][c % 3]);
                }
                ku[a] = sum;
            }
            energy += 0.5 * d.weight * ku.dot(x[v] - d.start[v]);
            if let Some((scale, g)) = gradient.as_mut() {
                g[v] += *scale * d.weight * ku;
            }
        }
        energy
    }

    fn inertia_energy(&self, x: &[DVec3], inertia: Option<&Inertia>) -> f64 {
        inertia.map_or(0.0, |i| {
            x.iter()
                .zip(i.target)
                .zip(&self.mass)
                .map(|((p, t), m)| 0.5 * i.weight * m * (*p - *t).length_squared())
                .sum()
        })
    }

    /// The definiteness-fixed elastic stiffness at `x` (element tangents only: no
    /// ground, inertia or Dirichlet rows) written to `out` on the pattern of
    /// [`FemSystem::hessian_matrix`]: the `K` of [`StiffnessDamping`]. Overwrites the
    /// assembled Hessian, which the next assembly rebuilds.
    pub fn stiffness_values(&mut self, x: &[DVec3], out: &mut Vec<f64>) -> Result<()> {
        self.check_len("positions", x.len())?;
        self.element_hessian(x, true, &RayonJoin)?;
        out.clear();
        out.extend_from_slice(self.hessian.values());
        Ok(())
    }

    /// The objective `Psi(x)` plus the inertia term: energy only (line searches).
    /// `+inf` where the material is undefined; never NaN for finite `x`.
    ///
    /// Constants are dropped so that the value is small near rest and line-search
    /// differences stay above rounding: each element contributes
    /// `W_e (psi(F_e) - psi(I))` (the Stable Neo-Hookean energies are not zero at rest)
    /// and the external work is measured from the rest positions. The gradient and
    /// Hessian are those of [`FemSystem::elastic_energy`] plus the external terms.
    pub fn objective(&self, x: &[DVec3], inertia: Option<&Inertia>) -> Result<f64> {
        self.check_len("positions", x.len())?;
        self.check_inertia(inertia)?;
        let el = &self.elements;
        let material = &self.material;
        let rest = self.rest_density;
        let elastic: f64 = (0..el.len())
            .into_par_iter()
            .map(|e| el.volumes()[e] * (material.psi(el.deformation_gradient(e, x)) - rest))
            .sum();
        let damping = inertia
            .and_then(|i| i.damping)
            .map_or(0.0, |d| self.damping_terms(x, &d, None));
        let e = elastic + self.external_energy(x) + self.inertia_energy(x, inertia) + damping;
        Ok(if e.is_nan() { f64::INFINITY } else { e })
    }

    /// The objective (as [`FemSystem::objective`]) and its gradient (written to
    /// `gradient`, fixed nodes included; solvers ignore those). Fails with
    /// [`Error::InvertedElement`] where the material's stress is undefined.
    pub fn gradient(
        &mut self,
        x: &[DVec3],
        inertia: Option<&Inertia>,
        gradient: &mut [DVec3],
    ) -> Result<f64> {
        self.gradient_joined(x, inertia, gradient, &RayonJoin)
    }

    /// [`FemSystem::gradient`] with a two-way split run by `join`.
    pub(crate) fn gradient_joined(
        &mut self,
        x: &[DVec3],
        inertia: Option<&Inertia>,
        gradient: &mut [DVec3],
        join: &impl Join,
    ) -> Result<f64> {
        self.check_len("positions", x.len())?;
        self.check_inertia(inertia)?;
        self.check_len("gradient", gradient.len())?;
        if self.owner_partition() {
            self.owner_pass(x, Pass::Gradient, false, gradient, join)?;
        } else {
            self.element_pass(x, Pass::Gradient, false)?;
            self.gather_gradient(gradient);
        }
        Ok(self.gradient_terms(x, inertia, gradient))
    }

    /// The objective, its gradient and its Hessian (definiteness-fixed element tangents
    /// when `projected`) at `x` in one pass over the elements, which shares the
    /// deformation gradient and the material's invariants between the three
    /// ([`Hyperelastic::element_terms`]): what [`FemSystem::gradient`] followed by
    /// [`FemSystem::hessian`] computes, for less.
    pub fn assemble(
        &mut self,
        x: &[DVec3],
        inertia: Option<&Inertia>,
        projected: bool,
        gradient: &mut [DVec3],
    ) -> Result<f64> {
        self.check_len("positions", x.len())?;
        self.check_inertia(inertia)?;
        self.check_len("gradient", gradient.len())?;
        if self.owner_partition() {
            self.owner_pass(x, Pass::Both, projected, gradient, &RayonJoin)?;
        } else {
            self.element_pass(x, Pass::Both, projected)?;
            self.gather_gradient(gradient);
            self.gather_hessian();
        }
        let energy = self.gradient_terms(x, inertia, gradient);
        self.hessian_terms(x, inertia, true);
        Ok(energy)
    }

    /// Makes the following assemblies (on the current thread count) take the
    /// owner-computes split (`owner`, even where it duplicates much element work) or the
    /// element-parallel pass and the gather.
    #[cfg(test)]
    pub(crate) fn force_split(&mut self, owner: bool) {
        let parts = rayon::current_num_threads().max(1);
        let mut partition = Partition::new(self.elements.tets(), &self.rest, parts);
        partition.usable = owner;
        self.partition = Some(partition);
    }

    /// The owner-computes split's element evaluations per element on the current thread
    /// count (1 means no element is evaluated twice).
    #[cfg(test)]
    pub(crate) fn owner_split_duplication(&mut self) -> f64 {
        self.owner_partition();
        self.partition.as_ref().map_or(0.0, |p| {
            p.elements.iter().map(Vec::len).sum::<usize>() as f64 / self.elements.len() as f64
        })
    }

    /// Builds the owner-computes partition for the current rayon thread count if there
    /// is none for it (an allocation only when the count changes); whether to use it.
    fn owner_partition(&mut self) -> bool {
        let parts = rayon::current_num_threads().max(1);
        if self.partition.as_ref().is_none_or(|p| p.parts != parts) {
            self.partition = Some(Partition::new(self.elements.tets(), &self.rest, parts));
        }
        self.partition.as_ref().is_some_and(|p| p.usable)
    }

    /// The owner-computes assembly ([`Partition`]): every part evaluates its elements in
    /// order and adds their forces and stiffness blocks straight into the gradient
    /// entries and Hessian rows of the nodes it owns, with no intermediate element
    /// buffers (the element energies are written by the part owning the element's first
    /// node). The sums come out bit for bit as from the gather.
    fn owner_pass(
        &mut self,
        x: &[DVec3],
        pass: Pass,
        projected: bool,
        gradient: &mut [DVec3],
        join: &impl Join,
    ) -> Result<()> {
        let Some(partition) = self.partition.as_ref() else {
            return Err(Error::LinearAlgebra("no assembly partition".into()));
        };
        let (want_gradient, want_hessian) = (pass != Pass::Hessian, pass != Pass::Gradient);
        let el = &self.elements;
        let material = &self.material;
        let rest = self.rest_density;
        let external = &self.external;
        let value_base = &self.value_base;
        let (row_offsets, _, values) = self.hessian.csr_data_mut();
        // Node v's gradient entry and Hessian rows (`row_offsets[3 v]..row_offsets[3 v +
        // 3]`) belong to the part owning v, element e's energy to the part owning its
        // first node: each part claims its own and writes nothing else.
        let owner = &partition.owner[..];
        let parts = partition.parts;
        let values = PartitionedMut::owned_groups(values, row_offsets, 3, owner, parts);
        let gradients = want_gradient.then(|| PartitionedMut::owned(gradient, owner, parts));
        let energies = want_gradient.then(|| {
            PartitionedMut::owned(&mut self.element_energy, &partition.first_owner, parts)
        });
        let part = |t: usize| -> Result<()> {
            let mine = t as u32;
            let mut rows = values.claim(t);
            let mut gradients = gradients.as_ref().map(|g| g.claim(t));
            let mut energies = energies.as_ref().map(|e| e.claim(t));
            for &v in &partition.nodes[t] {
                let v = v as usize;
                if want_hessian {
                    rows.group(v).fill(0.0);
                }
                if let Some(gradients) = &mut gradients {
                    *gradients.get(v) = -external[v];
                }
            }
            let mut blocks = [0.0; UPPER_LEN];
            for &e in &partition.elements[t] {
                let e = e as usize;
                let tet = el.tets()[e];
                let f = el.deformation_gradient(e, x);
                let w = el.volumes()[e];
                let g = el.gradients(e);
                let (psi, pk1) = if want_hessian {
                    material.element_terms(f, g, w, projected, &mut blocks)
                } else {
                    material.energy_and_stress(f)
                }
                .map_err(|u| inverted(e, u))?;
                if let Some(energies) = &mut energies
                    && owner[tet[0] as usize] == mine
                {
                    *energies.get(e) = w * (psi - rest);
                }
                for (i, &v) in tet.iter().enumerate() {
                    let v = v as usize;
                    if owner[v] != mine {
                        continue;
                    }
                    if let Some(gradients) = &mut gradients {
                        *gradients.get(v) += pk1 * g[i] * w;
                    }
                    if want_hessian {
                        let own = rows.group(v);
                        let first = row_offsets[3 * v];
                        let stride = row_offsets[3 * v + 1] - first;
                        for j in 0..4 {
                            let base = value_base[e][4 * i + j] as usize - first;
                            let start = 9 * upper_block(i.min(j), i.max(j));
                            let b = oriented(&blocks[start..start + 9], i > j);
                            for a in 0..3 {
                                let row = &mut own[base + a * stride..base + a * stride + 3];
                                for c in 0..3 {
                                    row[c] += b[3 * a + c];
                                }
                            }
                        }
                    }
                }
            }
            Ok(())
        };
        // Two parts (two threads) through `join`: a solver's spinning pair, where the
        // pass runs once per iteration, costs far less than waking a rayon worker.
        if partition.parts == 2 {
            let (a, b) = join.join(|| part(0), || part(1));
            a.and(b)
        } else {
            (0..partition.parts).into_par_iter().try_for_each(part)
        }
    }

    /// The element-parallel pass of the gather: every element's energy and forces
    /// (`Gradient`), stiffness blocks (`Hessian`) or all three into the element buffers
    /// (allocated on first use).
    fn element_pass(&mut self, x: &[DVec3], pass: Pass, projected: bool) -> Result<()> {
        let (want_gradient, want_hessian) = (pass != Pass::Hessian, pass != Pass::Gradient);
        let m = self.elements.len();
        if want_gradient {
            self.element_gradient.resize(m, [DVec3::ZERO; 4]);
        }
        if want_hessian {
            self.element_hessian.resize(m, [0.0; UPPER_LEN]);
        }
        let el = &self.elements;
        let material = &self.material;
        let rest = self.rest_density;
        // Chunks of elements, each written by the one task that claims it.
        let parts = m.div_ceil(ELEMENT_CHUNK).max(1);
        let (gradients, hessians) = (
            if want_gradient { m } else { 0 },
            if want_hessian { m } else { 0 },
        );
        let energies = PartitionedMut::even(&mut self.element_energy, parts, ELEMENT_CHUNK);
        let forces = PartitionedMut::even(
            &mut self.element_gradient[..gradients],
            parts,
            ELEMENT_CHUNK,
        );
        let blocks =
            PartitionedMut::even(&mut self.element_hessian[..hessians], parts, ELEMENT_CHUNK);
        (0..parts).into_par_iter().try_for_each(|k| {
            let (mut energy, mut force, mut block) =
                (energies.claim(k), forces.claim(k), blocks.claim(k));
            let elements = energy.range();
            let (energy, force, block) = (energy.slice(), force.slice(), block.slice());
            for (i, e) in elements.enumerate() {
                let f = el.deformation_gradient(e, x);
                let (w, g) = (el.volumes()[e], el.gradients(e));
                let (psi, pk1) = if want_hessian {
                    material.element_terms(f, g, w, projected, &mut block[i])
                } else {
                    material.energy_and_stress(f)
                }
                .map_err(|u| inverted(e, u))?;
                if want_gradient {
                    energy[i] = w * (psi - rest);
                    element_forces(pk1, g, w, &mut force[i]);
                }
            }
            Ok(())
        })
    }

    /// Gathers the element forces of the element-parallel pass into `gradient`, with
    /// the external forces.
    fn gather_gradient(&self, gradient: &mut [DVec3]) {
        let element_gradient = self.element_gradient.as_flattened();
        let (offsets, sources) = (&self.gradient_source_offsets, &self.gradient_sources);
        let external = &self.external;
        gradient
            .par_iter_mut()
            .with_min_len(256)
            .enumerate()
            .for_each(|(v, out)| {
                let mut sum = -external[v];
                for &s in &sources[offsets[v]..offsets[v + 1]] {
                    sum += element_gradient[s as usize];
                }
                *out = sum;
            });
    }

    /// Sums the element energies and adds the external, ground and inertia terms to the
    /// objective and to `gradient`; returns the objective.
    fn gradient_terms(
        &self,
        x: &[DVec3],
        inertia: Option<&Inertia>,
        gradient: &mut [DVec3],
    ) -> f64 {
        let mut energy: f64 = self.element_energy.iter().sum();
        energy += self.external_energy(x);
        if let Some(g) = self.ground {
            for (v, p) in x.iter().enumerate() {
                let d = g.height - p.y;
                if d > 0.0 {
                    gradient[v].y -= g.stiffness * d;
                }
            }
        }
        if let Some(i) = inertia {
            energy += self.add_inertia(x, i, 1.0, gradient);
        }
        energy
    }

    /// Assembles the Hessian of the objective at `x` into [`FemSystem::hessian_matrix`]:
    /// element tangents (definiteness-fixed when `projected`), the ground penalty, the
    /// inertia term, then identity rows and columns for fixed nodes.
    pub fn hessian(
        &mut self,
        x: &[DVec3],
        inertia: Option<&Inertia>,
        projected: bool,
    ) -> Result<()> {
        self.hessian_joined(x, inertia, projected, &RayonJoin)
    }

    /// [`FemSystem::hessian`] with a two-way split run by `join`.
    pub(crate) fn hessian_joined(
        &mut self,
        x: &[DVec3],
        inertia: Option<&Inertia>,
        projected: bool,
        join: &impl Join,
    ) -> Result<()> {
        self.check_len("positions", x.len())?;
        self.check_inertia(inertia)?;
        self.element_hessian(x, projected, join)?;
        self.hessian_terms(x, inertia, true);
        Ok(())
    }

    /// [`FemSystem::hessian`] without the ground penalty: the matrix a solver that adds
    /// the ground stiffness of its own contact set starts from.
    pub(crate) fn hessian_without_ground(
        &mut self,
        x: &[DVec3],
        inertia: Option<&Inertia>,
        projected: bool,
    ) -> Result<()> {
        self.check_len("positions", x.len())?;
        self.check_inertia(inertia)?;
        self.element_hessian(x, projected, &RayonJoin)?;
        self.hessian_terms(x, inertia, false);
        Ok(())
    }

    /// The element tangents alone, assembled into the Hessian values.
    fn element_hessian(&mut self, x: &[DVec3], projected: bool, join: &impl Join) -> Result<()> {
        if self.owner_partition() {
            // The gradient is not computed in this pass: no slice is needed for it.
            self.owner_pass(x, Pass::Hessian, projected, &mut [], join)
        } else {
            self.element_pass(x, Pass::Hessian, projected)?;
            self.gather_hessian();
            Ok(())
        }
    }

    /// Gathers the element blocks of the element-parallel pass into the CSR values
    /// (parallel over nodes and deterministic: each block sums its contributions in
    /// element order, the order of a sequential scatter).
    fn gather_hessian(&mut self) {
        let blocks = self.element_hessian.as_flattened();
        let (node_blocks, offsets, sources) = (
            &self.node_blocks,
            &self.block_source_offsets,
            &self.block_sources,
        );
        let (row_offsets, _, values) = self.hessian.csr_data_mut();
        // Chunks of nodes, each chunk's rows (a contiguous range of values) written by
        // the one task that claims it.
        let n = node_blocks.len() - 1;
        let chunks: Vec<usize> = (0..=n.div_ceil(NODE_CHUNK))
            .map(|c| row_offsets[3 * (c * NODE_CHUNK).min(n)])
            .collect();
        let values = PartitionedMut::ranges(values, &chunks);
        (0..values.parts()).into_par_iter().for_each(|c| {
            let mut part = values.claim(c);
            let first = part.range().start;
            let values = part.slice();
            for v in c * NODE_CHUNK..((c + 1) * NODE_CHUNK).min(n) {
                let base = row_offsets[3 * v];
                let row = row_offsets[3 * v + 1] - base;
                // Node v's three rows.
                let out = &mut values[base - first..base - first + 3 * row];
                for (slot, k) in (node_blocks[v]..node_blocks[v + 1]).enumerate() {
                    let mut sum = [0.0f64; 9];
                    for &s in &sources[offsets[k]..offsets[k + 1]] {
                        let start = 9 * (s as usize >> 1);
                        let b = oriented(&blocks[start..start + 9], s & 1 == 1);
                        for q in 0..9 {
                            sum[q] += b[q];
                        }
                    }
                    for a in 0..3 {
                        out[a * row + 3 * slot..a * row + 3 * slot + 3]
                            .copy_from_slice(&sum[3 * a..3 * a + 3]);
                    }
                }
            }
        });
    }

    /// Adds the ground and inertia diagonals to the assembled Hessian and writes the
    /// identity rows and columns of fixed nodes.
    fn hessian_terms(&mut self, x: &[DVec3], inertia: Option<&Inertia>, ground: bool) {
        let values = self.hessian.values_mut();
        if let Some(g) = self.ground.filter(|_| ground) {
            for (v, p) in x.iter().enumerate() {
                if g.height - p.y > 0.0 {
                    values[self.diagonal[3 * v + 1]] += g.stiffness;
                }
            }
        }
        if let Some(i) = inertia {
            for v in 0..x.len() {
                for a in 0..3 {
                    values[self.diagonal[3 * v + a]] += i.weight * self.mass[v];
                }
            }
            if let Some(d) = i.damping {
                for (value, k) in values.iter_mut().zip(d.stiffness) {
                    *value += d.weight * k;
                }
            }
        }
        for &k in &self.constrained_entries {
            values[k] = 0.0;
        }
        for f in &self.fixed {
            for a in 0..3 {
                values[self.diagonal[3 * f.vertex + a]] = 1.0;
            }
        }
    }

    /// Adds `amount` to the diagonal of the free rows of the assembled Hessian (a
    /// Levenberg shift, or a regularization of floating rigid modes).
    pub fn shift_diagonal(&mut self, amount: f64) {
        let values = self.hessian.values_mut();
        for (dof, &k) in self.diagonal.iter().enumerate() {
            if !self.is_fixed[dof / 3] {
                values[k] += amount;
            }
        }
    }

    /// Sets the gradient of fixed nodes to zero (their positions are not unknowns).
    pub fn zero_fixed(&self, v: &mut [DVec3]) {
        for f in &self.fixed {
            v[f.vertex] = DVec3::ZERO;
        }
    }

    /// Green-strain, `det F` and inversion statistics of the state `x`.
    pub fn strain_stats(&self, x: &[DVec3]) -> Result<StrainStats> {
        self.check_len("positions", x.len())?;
        let el = &self.elements;
        Ok((0..el.len())
            .into_par_iter()
            .map(|e| {
                let f = el.deformation_gradient(e, x);
                let green = (f.transpose() * f - DMat3::IDENTITY) * 0.5;
                let det = f.determinant();
                StrainStats {
                    max_strain: super::energy::ddot(green, green).sqrt(),
                    min_det: det,
                    inverted: usize::from(det <= 0.0),
                }
            })
            .reduce(
                || StrainStats {
                    max_strain: 0.0,
                    min_det: f64::INFINITY,
                    inverted: 0,
                },
                |a, b| StrainStats {
                    max_strain: a.max_strain.max(b.max_strain),
                    min_det: a.min_det.min(b.min_det),
                    inverted: a.inverted + b.inverted,
                },
            ))
    }
}

/// The (element, det F) pair with the smaller `det F` (NaN counts as smallest), the
/// lower index on ties.
fn smaller_det(a: (usize, f64), b: (usize, f64)) -> (usize, f64) {
    let key = |p: (usize, f64)| if p.1.is_nan() { f64::NEG_INFINITY } else { p.1 };
    match key(a).total_cmp(&key(b)) {
        std::cmp::Ordering::Less => a,
        std::cmp::Ordering::Greater => b,
        std::cmp::Ordering::Equal => {
            if a.0 <= b.0 {
                a
            } else {
                b
            }
        }
    }
}

fn inverted(element: usize, u: super::energy::Undefined) -> Error {
    Error::InvertedElement {
        element,
        det: u.det,
    }
}

/// A stored upper 3x3 block (row-major), or its transpose for the block below the
/// element's diagonal: the block `(i, j)` of an element Hessian is the upper block
/// `(min, max)`, transposed when `i > j`.
#[inline]
fn oriented(block: &[f64], transposed: bool) -> [f64; 9] {
    std::array::from_fn(|q| {
        let (a, c) = (q / 3, q % 3);
        if transposed {
            block[3 * c + a]
        } else {
            block[q]
        }
    })
}

/// The element forces `W P g_i` (the gradient of `W psi(F)` with respect to node `i`).
#[inline]
fn element_forces(p: DMat3, g: &[DVec3; 4], w: f64, out: &mut [DVec3; 4]) {
    for i in 0..4 {
        out[i] = p * g[i] * w;
    }
}

/// Number of stored entries of an element Hessian in [`element_stiffness_upper`]: ten
/// 3x3 blocks.
pub(crate) const UPPER_LEN: usize = 90;

/// The number `p` of the upper block `(i, j)`, `i <= j < 4`, of an element Hessian:
/// `(0,0), (0,1), (0,2), (0,3), (1,1), (1,2), (1,3), (2,2), (2,3), (3,3)`.
#[inline]
pub(crate) const fn upper_block(i: usize, j: usize) -> usize {
    // Row i starts after the 4 + 3 + ... + (5 - i) blocks of the rows above.
    i * 4 - i * (i.saturating_sub(1)) / 2 + (j - i)
}

/// The element stiffness `W B^T K B` (12x12, row-major into `out`) from the 9x9 tangent
/// `k` over column-major `vec(F)` and the shape-function gradients `g`: the blocks of
/// [`element_stiffness_upper`], mirrored. For tests.
#[cfg(test)]
pub(crate) fn element_stiffness(
    k: &super::energy::Mat9,
    g: &[DVec3; 4],
    w: f64,
    out: &mut [f64; 144],
) {
    let mut upper = [0.0; UPPER_LEN];
    element_stiffness_upper(k, g, w, &mut upper);
    for i in 0..4 {
        for j in i..4 {
            let block = &upper[9 * upper_block(i, j)..9 * upper_block(i, j) + 9];
            for a in 0..3 {
                for b in 0..3 {
                    out[(3 * i + a) * 12 + 3 * j + b] = block[3 * a + b];
                    out[(3 * j + b) * 12 + 3 * i + a] = block[3 * a + b];
                }
            }
        }
    }
}

/// The upper 3x3 blocks `(i, j)`, `i <= j`, of the element stiffness `W B^T K B` (block
/// [`upper_block`]`(i, j)` at `9 p`, row-major), from the symmetric 9x9 tangent `k` over
/// column-major `vec(F)` and the shape-function gradients `g`.
///
/// With `F = sum_i x_i g_i^T`, `dF/dx_i[a] = e_a g_i^T`, so `B` is never formed: block
/// `(i, j)` of the stiffness is the contraction
/// `H[3 i + a][3 j + a'] = W sum_{b,b'} g_i[b] K[3b + a][3b' + a'] g_j[b']`
/// (Sifakis and Barbič 2012, §4). It is computed in two steps,
/// `t_i[a][c] = sum_b g_i[b] K[3b + a][c]` (a 3x9 matrix per node; `t_0 = -(t_1 + t_2 +
/// t_3)` because `g_0 = -(g_1 + g_2 + g_3)`) and `H_ij[a][a'] = W sum_b' t_i[a][3b' + a']
/// g_j[b']`, for the ten blocks `i <= j` only: `H` is symmetric when `K` is, and the
/// blocks `j < i` are the transposes.
pub(crate) fn element_stiffness_upper(
    k: &super::energy::Mat9,
    g: &[DVec3; 4],
    w: f64,
    out: &mut [f64; UPPER_LEN],
) {
    // nalgebra stores column-major: K[(r, c)] = ks[9 c + r].
    let ks = k.as_slice();
    let mut t = [[0.0f64; 27]; 4];
    for i in 1..4 {
        let gi = g[i];
        let ti = &mut t[i];
        for c in 0..9 {
            let kc = &ks[9 * c..9 * c + 9];
            for a in 0..3 {
                ti[9 * a + c] = gi.x * kc[a] + gi.y * kc[3 + a] + gi.z * kc[6 + a];
            }
        }
    }
    for q in 0..27 {
        t[0][q] = -(t[1][q] + t[2][q] + t[3][q]);
    }
    let mut p = 0;
    for i in 0..4 {
        let ti = &t[i];
        for gj in &g[i..] {
            let gj = *gj * w;
            let block = &mut out[9 * p..9 * p + 9];
            for a in 0..3 {
                let row = &ti[9 * a..9 * a + 9];
                for a2 in 0..3 {
                    block[3 * a + a2] = row[a2] * gj.x + row[3 + a2] * gj.y + row[6 + a2] * gj.z;
                }
            }
            p += 1;
        }
    }
}

/// The dense reference for [`element_stiffness`]: `W B^T K B` with the 9x12 matrix
/// `B = dvec(F)/dx` written out (`B[3b + a][3i + a] = g_i[b]`). For tests.
#[cfg(test)]
pub(crate) fn element_stiffness_dense(
    k: &super::energy::Mat9,
    g: &[DVec3; 4],
    w: f64,
) -> nalgebra::SMatrix<f64, 12, 12> {
    let mut b = nalgebra::SMatrix::<f64, 9, 12>::zeros();
    for i in 0..4 {
        for a in 0..3 {
            for bb in 0..3 {
                b[(3 * bb + a, 3 * i + a)] = g[i][bb];
            }
        }
    }
    b.transpose() * k * b * w
}

/// Per-element and per-vertex measures of a deformed state (what a viewer colours or
/// reports), beside the statistics of [`FemSystem::strain_stats`].
impl FemSystem {
    /// `det F` of every element at `x`: the ratio `J = v / V` of its deformed to its rest
    /// volume (for a linear tet `F = Ds Dm^-1`, so `det F = det Ds / det Dm`; Bonet and
    /// Wood 2008, ch. 3, volume change). `J < 0`: the element is inverted.
    pub fn element_det_f(&self, x: &[DVec3]) -> Result<Vec<f64>> {
        self.check_len("positions", x.len())?;
        let el = &self.elements;
        Ok((0..el.len())
            .into_par_iter()
            .with_min_len(256)
            .map(|e| el.deformation_gradient(e, x).determinant())
            .collect())
    }

    /// The Frobenius norm `|E|` of the Green strain `E = (F^T F - I) / 2` of every
    /// element at `x` (zero for every rigid motion).
    pub fn element_green_strain(&self, x: &[DVec3]) -> Result<Vec<f64>> {
        self.check_len("positions", x.len())?;
        let el = &self.elements;
        Ok((0..el.len())
            .into_par_iter()
            .with_min_len(256)
            .map(|e| {
                let f = el.deformation_gradient(e, x);
                let green = (f.transpose() * f - DMat3::IDENTITY) * 0.5;
                super::energy::ddot(green, green).sqrt()
            })
            .collect())
    }

    /// The strain energy stored at `x`, measured from the rest shape:
    /// `sum_e W_e (psi(F_e) - psi(I))`, the elastic part of [`FemSystem::objective`]
    /// (zero at rest for every model, the Stable Neo-Hookean ones included, whose
    /// `psi(I)` is not zero; `+inf` where the material is undefined).
    pub fn strain_energy(&self, x: &[DVec3]) -> Result<f64> {
        self.check_len("positions", x.len())?;
        let el = &self.elements;
        let material = &self.material;
        let rest = self.rest_density;
        Ok((0..el.len())
            .into_par_iter()
            .map(|e| el.volumes()[e] * (material.psi(el.deformation_gradient(e, x)) - rest))
            .sum())
    }

    /// Per-element values carried to the vertices: at every vertex the unweighted mean of
    /// the values of its elements (in element order, so the result does not depend on
    /// the thread count); `isolated` at a vertex in no element. `per_element` holds one
    /// value per element, as [`FemSystem::element_det_f`] gives.
    pub fn vertex_average(&self, per_element: &[f64], isolated: f64) -> Result<Vec<f64>> {
        let el = &self.elements;
        if per_element.len() != el.len() {
            return Err(Error::DimensionMismatch {
                what: "per-element values",
                expected: el.len(),
                got: per_element.len(),
            });
        }
        let n = self.rest.len();
        let (mut sum, mut count) = (vec![0.0; n], vec![0u32; n]);
        for (tet, &value) in el.tets().iter().zip(per_element) {
            for &v in tet {
                sum[v as usize] += value;
                count[v as usize] += 1;
            }
        }
        Ok(sum
            .iter()
            .zip(&count)
            .map(|(&s, &c)| if c > 0 { s / f64::from(c) } else { isolated })
            .collect())
    }

    /// `det F` at the vertices: [`FemSystem::vertex_average`] of
    /// [`FemSystem::element_det_f`], 1 (no volume change) at a vertex in no element.
    pub fn vertex_det_f(&self, x: &[DVec3]) -> Result<Vec<f64>> {
        self.vertex_average(&self.element_det_f(x)?, 1.0)
    }

    /// The mean displacement `1/|S| sum_{v in S} (x_v - X_v)` of the vertex set `S`
    /// (`vertices`, not empty) from the rest shape: the deflection of a beam's tip, say.
    pub fn mean_displacement(&self, x: &[DVec3], vertices: &[usize]) -> Result<DVec3> {
        self.check_len("positions", x.len())?;
        if vertices.is_empty() {
            return Err(Error::invalid_parameter(
                "vertices",
                "the mean displacement needs at least one vertex",
            ));
        }
        let mut sum = DVec3::ZERO;
        for &v in vertices {
            let (Some(&p), Some(&rest)) = (x.get(v), self.rest.get(v)) else {
                return Err(Error::invalid_parameter(
                    "vertices",
                    format!("vertex {v} is out of range ({} nodes)", self.rest.len()),
                ));
            };
            sum += p - rest;
        }
        Ok(sum / vertices.len() as f64)
    }
}

#[cfg(test)]
mod measure_tests {
    use super::*;
    use crate::fem::{Lame, Model};
    use sinew_geometry::generate::tet_box;

    fn unit_box() -> (TetMesh, FemSystem) {
        let mesh = tet_box(DVec3::ONE, [2, 2, 2]).expect("box");
        let lame = Lame::from_young_poisson(1e6, 0.3).expect("Lamé");
        let material = Material::new(Model::Linear, lame).expect("material");
        let system = FemSystem::new(&mesh, material, &FemParams::default(), &[]).expect("system");
        (mesh, system)
    }

    #[test]
    fn det_f_is_one_at_rest_and_the_volume_ratio_of_a_scaling() {
        let (mesh, system) = unit_box();
        let rest = mesh.positions().to_vec();
        let map = |scale: DVec3| -> Vec<DVec3> { rest.iter().map(|p| *p * scale).collect() };
        for (x, ratio) in [
            (rest.clone(), 1.0),
            (map(DVec3::new(2.0, 1.0, 0.5)), 1.0),
            (map(DVec3::new(2.0, 1.5, 1.0)), 3.0),
        ] {
            let per_element = system.element_det_f(&x).expect("det F");
            assert_eq!(per_element.len(), mesh.tet_count());
            assert!(per_element.iter().all(|d| (d - ratio).abs() < 1e-12));
            let per_vertex = system.vertex_det_f(&x).expect("det F");
            assert_eq!(per_vertex.len(), mesh.vertex_count());
            assert!(per_vertex.iter().all(|d| (d - ratio).abs() < 1e-12));
            let stats = system.strain_stats(&x).expect("stats");
            assert!((stats.min_det - ratio).abs() < 1e-12);
        }
        // A reflection inverts every element.
        let mirrored = map(DVec3::new(-1.0, 1.0, 1.0));
        let det = system.element_det_f(&mirrored).expect("det F");
        assert!(det.iter().all(|d| (d + 1.0).abs() < 1e-12));
        assert!(system.element_det_f(&rest[1..]).is_err());
    }

    #[test]
    fn green_strain_vanishes_under_rotation_and_is_exact_for_a_stretch() {
        let (mesh, system) = unit_box();
        let rotation = DMat3::from_rotation_y(0.7) * DMat3::from_rotation_x(-0.4);
        let rotated: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|p| rotation * *p + DVec3::new(1.0, 2.0, 3.0))
            .collect();
        let strain = system.element_green_strain(&rotated).expect("strain");
        assert!(strain.iter().all(|e| e.abs() < 1e-12), "{strain:?}");
        // x -> (s x, y, z): E = diag((s^2 - 1) / 2, 0, 0).
        let s = 1.3;
        let stretched: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|p| DVec3::new(s * p.x, p.y, p.z))
            .collect();
        let strain = system.element_green_strain(&stretched).expect("strain");
        let exact = 0.5 * (s * s - 1.0);
        assert!(strain.iter().all(|e| (e - exact).abs() < 1e-12));
        let stats = system.strain_stats(&stretched).expect("stats");
        assert!((stats.max_strain - exact).abs() < 1e-12);
    }

    #[test]
    fn the_strain_energy_is_zero_at_rest_for_every_model() {
        let mesh = tet_box(DVec3::ONE, [2, 2, 2]).expect("box");
        let rest = mesh.positions().to_vec();
        let stretched: Vec<DVec3> = rest
            .iter()
            .map(|p| *p * DVec3::new(1.2, 1.0, 1.0))
            .collect();
        let lame = Lame::from_young_poisson(1e6, 0.3).expect("Lamé");
        for model in Model::ALL {
            let material = Material::new(model, lame).expect("material");
            let system =
                FemSystem::new(&mesh, material, &FemParams::default(), &[]).expect("system");
            assert_eq!(
                system.strain_energy(&rest).expect("energy"),
                0.0,
                "{model:?}"
            );
            let stored = system.strain_energy(&stretched).expect("energy");
            let difference = system.elastic_energy(&stretched).expect("energy")
                - system.elastic_energy(&rest).expect("energy");
            assert!(stored > 0.0, "{model:?}: {stored}");
            assert!((stored - difference).abs() <= 1e-12 * stored, "{model:?}");
        }
    }

    #[test]
    fn vertex_averages_and_mean_displacements() {
        let (mesh, system) = unit_box();
        // Element e carries e: every vertex gets the mean index of its elements.
        let values: Vec<f64> = (0..mesh.tet_count()).map(|e| e as f64).collect();
        let averaged = system.vertex_average(&values, -1.0).expect("average");
        for (v, &a) in averaged.iter().enumerate() {
            let incident: Vec<f64> = mesh
                .tets()
                .iter()
                .enumerate()
                .filter(|(_, t)| t.contains(&(v as u32)))
                .map(|(e, _)| e as f64)
                .collect();
            let mean = incident.iter().sum::<f64>() / incident.len() as f64;
            assert!((a - mean).abs() < 1e-12, "vertex {v}: {a} vs {mean}");
        }
        assert!(matches!(
            system.vertex_average(&values[1..], 0.0),
            Err(Error::DimensionMismatch { .. })
        ));
        let shift = DVec3::new(0.1, -0.2, 0.3);
        let moved: Vec<DVec3> = mesh.positions().iter().map(|p| *p + shift).collect();
        let mean = system.mean_displacement(&moved, &[0, 3, 7]).expect("mean");
        assert!((mean - shift).length() < 1e-15);
        assert!(system.mean_displacement(&moved, &[]).is_err());
        assert!(
            system
                .mean_displacement(&moved, &[mesh.vertex_count()])
                .is_err()
        );
    }
}
