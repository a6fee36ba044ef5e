//! The cotangent Laplacian and lumped mass matrices of a mesh, with the numbers that say
//! whether they are right: `L 1 = 0`, symmetry, negative weights from obtuse angles,
//! total mass = surface area, and a smoothness check (`-x^T L x` is the Dirichlet energy,
//! which for the coordinate functions equals twice the surface area).
//!
//! `cargo run --release --example 01_cotan_laplacian [MESH]` (an icosphere without MESH).

use std::time::Instant;

use sinew::geometry::operators::{self, MassKind};
use sinew::geometry::{TriMesh, generate, io};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mesh: TriMesh = match std::env::args().nth(1) {
        Some(path) => io::read_tri_mesh(std::path::Path::new(&path))?,
        None => generate::icosphere(1.0, 6)?,
    };
    println!(
        "mesh: {} vertices, {} triangles, area {:.6}",
        mesh.vertex_count(),
        mesh.triangle_count(),
        mesh.area()
    );
    for warning in mesh.validate().warnings() {
        println!("warning: {warning}");
    }

    let start = Instant::now();
    let l = operators::cotangent_laplacian(&mesh)?;
    let assembly = start.elapsed();
    let uniform = operators::uniform_laplacian(&mesh);
    let off_diagonal: Vec<f64> = l
        .triplet_iter()
        .filter(|(i, j, _)| i != j)
        .map(|(_, _, &v)| v)
        .collect();
    let negative = off_diagonal.iter().filter(|&&v| v < 0.0).count();
    let (min, max) = off_diagonal
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let ones = vec![1.0; mesh.vertex_count()];
    let row_sum = operators::multiply(&l, &ones)?
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let transpose = l.transpose();
    let asymmetry = l
        .triplet_iter()
        .zip(transpose.triplet_iter())
        .map(|((_, _, a), (_, _, b))| (a - b).abs())
        .fold(0.0f64, f64::max);
    println!(
        "cotangent Laplacian: {} nonzeros, assembled in {:.2} ms",
        l.nnz(),
        assembly.as_secs_f64() * 1e3
    );
    println!(
        "  off-diagonal weights in [{min:.4}, {max:.4}], {negative} negative (edges opposite obtuse angles)"
    );
    println!("  max |L 1| = {row_sum:.3e}, max |L - L^T| = {asymmetry:.3e}");
    println!("uniform Laplacian: {} nonzeros", uniform.nnz());

    // Dirichlet energy of the coordinate functions: -sum_c x_c^T L x_c = 2 * area.
    let mut dirichlet = 0.0;
    for c in 0..3 {
        let x: Vec<f64> = mesh.positions().iter().map(|p| p[c]).collect();
        let lx = operators::multiply(&l, &x)?;
        dirichlet -= x.iter().zip(&lx).map(|(a, b)| a * b).sum::<f64>();
    }
    println!(
        "  Dirichlet energy of the coordinates {dirichlet:.6} = 2 x area {:.6}",
        2.0 * mesh.area()
    );

    for kind in [MassKind::Barycentric, MassKind::Voronoi] {
        let m = operators::mass_diagonal(&mesh, kind)?;
        let total: f64 = m.iter().sum();
        let (lo, hi) = m.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
        println!(
            "{kind:?} mass: total {total:.6} (area {:.6}), per vertex in [{lo:.3e}, {hi:.3e}]",
            mesh.area()
        );
    }
    Ok(())
}
