//! The candy-wrapper artefact: linear blend skinning against dual quaternion skinning on
//! a generated two-bone arm with automatic (bone-heat) weights, the forearm twisted about
//! its own axis from 0 to 180 degrees. For each twist: the area of the cross-section at
//! the elbow and the volume of the whole arm, as ratios to the rest shape.
//!
//! `cargo run --release --example 09_lbs_vs_dqs [-- OUT_DIR]` (with a folder, writes the
//! 180-degree LBS and DQS arms as OBJ).

use sinew::geometry::glam::{DVec3, Mat4, Quat, Vec3};
use sinew::geometry::{TriMesh, generate, io};
use sinew::solver::rig::{
    BoneHeatOptions, BonePalette, BoneSegment, Influences, bone_heat_weights, dual_quaternion_skin,
    linear_blend_skin,
};

/// Signed volume enclosed by a closed triangle mesh (divergence theorem).
fn volume(positions: &[Vec3], triangles: &[[u32; 3]]) -> f32 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// Area of the closed polygon `points` projected on the y-z plane.
fn section_area(points: &[Vec3]) -> f32 {
    let n = points.len();
    (0..n)
        .map(|k| {
            let (p, q) = (points[k], points[(k + 1) % n]);
            p.y * q.z - q.y * p.z
        })
        .sum::<f32>()
        .abs()
        * 0.5
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out_dir = std::env::args().nth(1).map(std::path::PathBuf::from);
    let segments = 32;
    let arm = generate::capsule_arm(2.0, 0.15, 2, 16, segments)?;
    let bones: Vec<BoneSegment> = arm
        .bones
        .iter()
        .map(|&[a, b]| BoneSegment {
            head: arm.joints[a],
            tail: arm.joints[b],
        })
        .collect();
    let start = std::time::Instant::now();
    let (weights, report) = bone_heat_weights(&arm.mesh, &bones, &BoneHeatOptions::default())?;
    println!(
        "arm: {} vertices; bone-heat weights in {:.1} ms (partition of unity to {:.1e})",
        arm.mesh.vertex_count(),
        start.elapsed().as_secs_f64() * 1e3,
        report.partition_error
    );
    let influences = Influences::from_sparse(&weights, 2)?;
    let rest: Vec<Vec3> = arm.mesh.positions().iter().map(|p| p.as_vec3()).collect();
    let elbow: Vec<usize> = (0..rest.len())
        .filter(|&v| (rest[v].x - 1.0).abs() < 1e-6)
        .collect();
    let ring = |p: &[Vec3]| elbow.iter().map(|&v| p[v]).collect::<Vec<_>>();
    let rest_area = section_area(&ring(&rest));
    let rest_volume = volume(&rest, arm.mesh.triangles());

    println!("\ntwist (deg) | elbow section LBS | DQS    | arm volume LBS | DQS");
    println!("------------+-------------------+--------+----------------+-------");
    let (mut lbs, mut dqs) = (vec![Vec3::ZERO; rest.len()], vec![Vec3::ZERO; rest.len()]);
    for degrees in [0.0f32, 30.0, 60.0, 90.0, 120.0, 150.0, 180.0] {
        let matrices = [
            Mat4::IDENTITY,
            Mat4::from_quat(Quat::from_rotation_x(degrees.to_radians())),
        ];
        // One palette, filled once, feeds both methods.
        let mut palette = BonePalette::new(2);
        palette.set_matrices(&matrices)?;
        linear_blend_skin(&rest, &influences, &palette, &mut lbs)?;
        dual_quaternion_skin(&rest, &influences, &palette, &mut dqs)?;
        println!(
            "{degrees:>11.0} | {:>17.4} | {:>6.4} | {:>14.4} | {:>6.4}",
            section_area(&ring(&lbs)) / rest_area,
            section_area(&ring(&dqs)) / rest_area,
            volume(&lbs, arm.mesh.triangles()) / rest_volume,
            volume(&dqs, arm.mesh.triangles()) / rest_volume,
        );
    }
    println!(
        "\nLBS blends matrices: at weight 1/2 a twist of theta scales the radius by cos(theta/2),"
    );
    println!(
        "so the section shrinks to cos^2(theta/2) (0.5 at 90, 0 at 180 degrees). DQS blends rigid"
    );
    println!("motions and keeps it.");
    if let Some(dir) = out_dir {
        std::fs::create_dir_all(&dir)?;
        for (name, p) in [("lbs_180.obj", &lbs), ("dqs_180.obj", &dqs)] {
            let mesh = TriMesh::new(
                p.iter().map(|v| v.as_dvec3()).collect::<Vec<DVec3>>(),
                arm.mesh.triangles().to_vec(),
            )?;
            io::obj::write_file(&dir.join(name), &mesh)?;
            println!("wrote {}", dir.join(name).display());
        }
    }
    Ok(())
}
