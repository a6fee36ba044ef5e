//! Linear tetrahedra: rest shape matrices, volumes and shape-function gradients.
//!
//! A linear tetrahedron with rest corners `X0..X3` and deformed corners `x0..x3` has a
//! constant deformation gradient `F = Ds Dm^-1`, with the edge matrices
//! `Dm = [X1 - X0, X2 - X0, X3 - X0]` and `Ds = [x1 - x0, x2 - x0, x3 - x0]` (Sifakis and
//! Barbič 2012, "FEM simulation of 3D deformable solids", §4). Equivalently
//! `F = sum_i x_i g_i^T` with the shape-function gradients `g_i` (rest frame): `g_1..g_3`
//! are the rows of `Dm^-1` and `g_0 = -(g_1 + g_2 + g_3)`. With one quadrature point the
//! element energy is `W psi(F)`, `W = det(Dm) / 6` the rest volume, its gradient with
//! respect to node `i` is `W P g_i`, and its Hessian block `(i, j)` is
//! `W sum_{b,b'} g_i[b] g_j[b'] dP_{.b}/dF_{.b'}`.

use glam::{DMat3, DVec3};
use sinew_geometry::TetMesh;

use crate::error::{Error, Result};

/// The precomputed rest data of every tetrahedron of a mesh.
#[derive(Clone, Debug)]
pub struct TetElements {
    tets: Vec<[u32; 4]>,
    dm_inv: Vec<DMat3>,
    volume: Vec<f64>,
    gradients: Vec<[DVec3; 4]>,
}

impl TetElements {
    /// Precomputes `Dm^-1`, the rest volumes and the shape-function gradients of every
    /// tetrahedron of `mesh` (its positions are the rest shape). Inverted rest tets
    /// ([`Error::InvertedRestElement`]) and zero-volume ones
    /// ([`Error::DegenerateRestElement`], `|6 V| <= 1e-12 l^3` with `l` the longest
    /// edge) are errors naming the element.
    pub fn new(mesh: &TetMesh) -> Result<Self> {
        let tets = mesh.tets().to_vec();
        let mut dm_inv = Vec::with_capacity(tets.len());
        let mut volume = Vec::with_capacity(tets.len());
        let mut gradients = Vec::with_capacity(tets.len());
        for t in 0..tets.len() {
            let [x0, x1, x2, x3] = mesh.corners(t);
            let dm = DMat3::from_cols(x1 - x0, x2 - x0, x3 - x0);
            let det = dm.determinant();
            let longest = [x1 - x0, x2 - x0, x3 - x0, x2 - x1, x3 - x1, x3 - x2]
                .iter()
                .map(|e| e.length())
                .fold(0.0, f64::max);
            if det.is_nan() || det.abs() <= 1e-12 * longest.powi(3) {
                return Err(Error::DegenerateRestElement {
                    element: t,
                    volume: det / 6.0,
                });
            }
            if det < 0.0 {
                return Err(Error::InvertedRestElement {
                    element: t,
                    volume: det / 6.0,
                });
            }
            let inv = dm.inverse();
            let rows = inv.transpose();
            let (g1, g2, g3) = (rows.x_axis, rows.y_axis, rows.z_axis);
            dm_inv.push(inv);
            volume.push(det / 6.0);
            gradients.push([-(g1 + g2 + g3), g1, g2, g3]);
        }
        Ok(TetElements {
            tets,
            dm_inv,
            volume,
            gradients,
        })
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.tets.len()
    }

    /// True when there are no elements.
    pub fn is_empty(&self) -> bool {
        self.tets.is_empty()
    }

    /// The elements' vertex indices.
    #[inline]
    pub fn tets(&self) -> &[[u32; 4]] {
        &self.tets
    }

    /// Rest volumes.
    #[inline]
    pub fn volumes(&self) -> &[f64] {
        &self.volume
    }

    /// Inverse rest edge matrices `Dm^-1`.
    pub fn dm_inverses(&self) -> &[DMat3] {
        &self.dm_inv
    }

    /// Shape-function gradients `g_0..g_3` of element `e` (rest frame).
    #[inline]
    pub fn gradients(&self, e: usize) -> &[DVec3; 4] {
        &self.gradients[e]
    }

    /// The deformation gradient `F = Ds Dm^-1` of element `e` at positions `x`.
    #[inline]
    pub fn deformation_gradient(&self, e: usize, x: &[DVec3]) -> DMat3 {
        let [a, b, c, d] = self.tets[e];
        let x0 = x[a as usize];
        let ds = DMat3::from_cols(x[b as usize] - x0, x[c as usize] - x0, x[d as usize] - x0);
        ds * self.dm_inv[e]
    }
}
