//! Bounded biharmonic weights (Jacobson, Baran, Popović and Sorkine 2011) on a generated
//! hand: a palm block with five fingers of four bones each (20 bones), voxelized and cut
//! into tetrahedra, the bones running along grid lines so that the mesh has vertices on
//! them. Prints the check figures: bounds, boundary conditions, partition of unity, the
//! active-set steps and the time taken.
//!
//! `cargo run --release --example 23_bbw [-- --small]` (`--small`: the three-bone bent
//! arm of the libigl comparison instead of the hand).
//!
//! `cargo run --release --example 23_bbw -- --write DIR` writes both meshes as MEDIT
//! `.mesh` files with their TGF skeletons (`bbw_arm.*`, `bbw_hand.*`): the inputs of
//! `tools/bbw-reference/` (the libigl reference weights and timing). The generators are
//! shared with `benches/bbw.rs`, which includes this file.

#![allow(dead_code)] // the bench uses the generators only

use std::fmt::Write as _;
use std::path::Path;

use sinew::geometry::TetMesh;
use sinew::geometry::glam::DVec3;
use sinew::solver::rig::{
    BbwDomain, BbwHandle, BbwOptions, BoneSegment, PartitionOfUnity, bbw_boundary_conditions,
    bounded_biharmonic_weights,
};

/// A union of axis-aligned boxes of voxels, `[[x0, x1], [y0, y1], [z0, z1]]` in cells
/// (half-open), cut into tetrahedra: every cell in a box is kept, its corners become
/// vertices (numbered in the order `x` fastest, then `y`, then `z`, over the occupied
/// ones) and each cell is split into the six positively oriented tets of the Kuhn
/// subdivision along its main diagonal (conforming across faces), as
/// `sinew_geometry::generate::tet_box` does. `h` is the cell size.
pub fn voxel_tets(boxes: &[[[i64; 2]; 3]], h: f64) -> TetMesh {
    let lo = [0, 1, 2].map(|a| boxes.iter().map(|b| b[a][0]).min().unwrap_or(0));
    let hi = [0, 1, 2].map(|a| boxes.iter().map(|b| b[a][1]).max().unwrap_or(0));
    let size = [0, 1, 2].map(|a| (hi[a] - lo[a]).max(0) as usize);
    let inside = |c: [i64; 3]| {
        boxes
            .iter()
            .any(|b| (0..3).all(|a| b[a][0] <= c[a] && c[a] < b[a][1]))
    };
    let node_count = (size[0] + 1) * (size[1] + 1) * (size[2] + 1);
    let node = |p: [i64; 3]| {
        ((p[0] - lo[0]) as usize)
            + (size[0] + 1) * ((p[1] - lo[1]) as usize + (size[1] + 1) * (p[2] - lo[2]) as usize)
    };
    let mut cells = Vec::new();
    let mut used = vec![false; node_count];
    for z in lo[2]..hi[2] {
        for y in lo[1]..hi[1] {
            for x in lo[0]..hi[0] {
                if inside([x, y, z]) {
                    cells.push([x, y, z]);
                    for d in 0..8 {
                        used[node([x + (d & 1), y + ((d >> 1) & 1), z + ((d >> 2) & 1)])] = true;
                    }
                }
            }
        }
    }
    let mut index = vec![u32::MAX; node_count];
    let mut positions = Vec::new();
    for z in lo[2]..=hi[2] {
        for y in lo[1]..=hi[1] {
            for x in lo[0]..=hi[0] {
                let k = node([x, y, z]);
                if used[k] {
                    index[k] = positions.len() as u32;
                    positions.push(DVec3::new(x as f64, y as f64, z as f64) * h);
                }
            }
        }
    }
    const PATHS: [[usize; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut tets = Vec::with_capacity(6 * cells.len());
    for c in cells {
        for path in PATHS {
            let mut corner = c;
            let mut tet = [index[node(c)]; 4];
            for (step, &axis) in path.iter().enumerate() {
                corner[axis] += 1;
                tet[step + 1] = index[node(corner)];
            }
            let p = |v: u32| positions[v as usize];
            let volume =
                (p(tet[1]) - p(tet[0])).dot((p(tet[2]) - p(tet[0])).cross(p(tet[3]) - p(tet[0])));
            if volume < 0.0 {
                tet.swap(2, 3);
            }
            tets.push(tet);
        }
    }
    TetMesh::new(positions, tets).expect("the voxel mesh is valid by construction")
}

/// A mesh with its skeleton: joints, bones as `[tail, tip]` joint indices, and point
/// handles (joints of no bone).
pub struct Rig {
    /// The tet mesh.
    pub mesh: TetMesh,
    /// Joint positions.
    pub joints: Vec<DVec3>,
    /// Bones as `[tail, tip]` joint indices.
    pub bones: Vec<[usize; 2]>,
}

impl Rig {
    /// The handles: the bones in order, then the joints that belong to no bone (points).
    pub fn handles(&self) -> Vec<BbwHandle> {
        let mut handles: Vec<BbwHandle> = self
            .bones
            .iter()
            .map(|&[a, b]| {
                BbwHandle::Bone(BoneSegment {
                    head: self.joints[a],
                    tail: self.joints[b],
                })
            })
            .collect();
        for (j, &p) in self.joints.iter().enumerate() {
            if !self.bones.iter().any(|b| b.contains(&j)) {
                handles.push(BbwHandle::Point(p));
            }
        }
        handles
    }
}

/// The hand: a palm block of 28 x 22 x 6 cells and five fingers of 4 x 4 cells (lengths
/// 14, 22, 24, 22 and 18 cells), each with four bones (a metacarpal in the palm and three
/// phalanges) along its centre line; 20 bones, about 7k vertices and 32k tets. `h` is
/// the cell size (0.005: a hand of 14 x 23 cm).
pub fn hand(h: f64) -> Rig {
    let lengths = [14, 22, 24, 22, 18];
    let mut boxes = vec![[[0, 28], [0, 22], [0, 6]]];
    let mut joints = Vec::new();
    let mut bones = Vec::new();
    for (f, &len) in lengths.iter().enumerate() {
        let x0 = 6 * f as i64;
        boxes.push([[x0, x0 + 4], [22, 22 + len], [1, 5]]);
        let x = (x0 + 2) as f64;
        // Base, knuckle, two inner joints, tip (one cell inside the end).
        let a = len / 3;
        let b = (2 * len) / 3;
        let stops = [2, 22, 22 + a, 22 + b, 22 + len - 1];
        let first = joints.len();
        for y in stops {
            joints.push(DVec3::new(x, y as f64, 3.0) * h);
        }
        for k in 0..4 {
            bones.push([first + k, first + k + 1]);
        }
    }
    Rig {
        mesh: voxel_tets(&boxes, h),
        joints,
        bones,
    }
}

/// The bent arm of the libigl comparison: an upper arm of 12 x 4 x 4 cells along x and a
/// forearm of 4 x 10 x 4 cells rising along y from its end; bones (0,0,0) -> (8,0,0)
/// -> (8,8,0) -> (8,10,0) in cells, and a point handle at (2, -2, 2) (a corner of the
/// upper arm's surface). `h` is the cell size.
pub fn bent_arm(h: f64) -> Rig {
    let boxes = [[[-2, 10], [-2, 2], [-2, 2]], [[6, 10], [2, 12], [-2, 2]]];
    let joints = [
        [0.0, 0.0, 0.0],
        [8.0, 0.0, 0.0],
        [8.0, 8.0, 0.0],
        [8.0, 10.0, 0.0],
        [2.0, -2.0, 2.0],
    ]
    .map(|p| DVec3::from_array(p) * h)
    .to_vec();
    Rig {
        mesh: voxel_tets(&boxes, h),
        joints,
        bones: vec![[0, 1], [1, 2], [2, 3]],
    }
}

/// Writes a tet mesh as MEDIT `.mesh` (1-based, reference 0) and its skeleton as TGF.
pub fn write_rig(rig: &Rig, mesh_path: &Path, tgf_path: &Path) -> std::io::Result<()> {
    let mut s = String::from("MeshVersionFormatted 1\nDimension 3\nVertices\n");
    let _ = writeln!(s, "{}", rig.mesh.vertex_count());
    for p in rig.mesh.positions() {
        let _ = writeln!(s, "{:?} {:?} {:?} 0", p.x, p.y, p.z);
    }
    let _ = writeln!(s, "Tetrahedra\n{}", rig.mesh.tet_count());
    for t in rig.mesh.tets() {
        let _ = writeln!(s, "{} {} {} {} 0", t[0] + 1, t[1] + 1, t[2] + 1, t[3] + 1);
    }
    s.push_str("End\n");
    std::fs::write(mesh_path, s)?;
    let mut t = String::new();
    for (j, p) in rig.joints.iter().enumerate() {
        let _ = writeln!(t, "{} {:?} {:?} {:?}", j + 1, p.x, p.y, p.z);
    }
    t.push_str("#\n");
    for b in &rig.bones {
        let _ = writeln!(t, "{} {}", b[0] + 1, b[1] + 1);
    }
    t.push_str("#\n");
    std::fs::write(tgf_path, t)
}

/// Cell size of the bent arm (metres).
pub const ARM_CELL: f64 = 0.05;
/// Cell size of the hand (metres).
pub const HAND_CELL: f64 = 0.005;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(i) = args.iter().position(|a| a == "--write") {
        let dir = Path::new(args.get(i + 1).ok_or("--write needs a folder")?);
        std::fs::create_dir_all(dir)?;
        for (name, rig) in [
            ("bbw_arm", bent_arm(ARM_CELL)),
            ("bbw_hand", hand(HAND_CELL)),
        ] {
            let mesh = dir.join(format!("{name}.mesh"));
            write_rig(&rig, &mesh, &dir.join(format!("{name}.tgf")))?;
            println!(
                "wrote {} ({} vertices, {} tets, {} bones)",
                mesh.display(),
                rig.mesh.vertex_count(),
                rig.mesh.tet_count(),
                rig.bones.len()
            );
        }
        return Ok(());
    }
    let (name, rig) = if args.iter().any(|a| a == "--small") {
        ("bent arm", bent_arm(ARM_CELL))
    } else {
        ("hand", hand(HAND_CELL))
    };
    let handles = rig.handles();
    println!(
        "{name}: {} vertices, {} tets, {} handles",
        rig.mesh.vertex_count(),
        rig.mesh.tet_count(),
        handles.len()
    );
    let start = std::time::Instant::now();
    let (weights, report) = bounded_biharmonic_weights(
        BbwDomain::Tetrahedra(&rig.mesh),
        &handles,
        &BbwOptions::default(),
    )?;
    let seconds = start.elapsed().as_secs_f64();
    let (lo, hi) = weights
        .data
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &w| {
            (lo.min(w), hi.max(w))
        });
    // Boundary conditions recomputed and compared value by value.
    let diagonal = rig.mesh.bounds().map_or(1.0, |b| b.diagonal());
    let bc = bbw_boundary_conditions(rig.mesh.positions(), &handles, 1e-6 * diagonal)?;
    let m = handles.len();
    let bc_error = bc
        .vertices
        .iter()
        .enumerate()
        .flat_map(|(r, &v)| (0..m).map(move |h| (r, v, h)))
        .map(|(r, v, h)| (weights.data[v * m + h] - bc.values[r * m + h]).abs())
        .fold(0.0f64, f64::max);
    let total: usize = report.iterations.iter().sum();
    println!(
        "bounded biharmonic weights in {seconds:.2} s ({} threads): {} boundary vertices, \
         active-set steps per handle {}..{} ({total} in all)",
        rayon::current_num_threads(),
        report.boundary_vertices,
        report.iterations.iter().min().unwrap_or(&0),
        report.iterations.iter().max().unwrap_or(&0),
    );
    println!("bounds: min weight {lo:e}, max weight {hi:e} (must be within [0, 1])");
    println!("boundary conditions: largest deviation {bc_error:e} (must be 0)");
    println!(
        "partition of unity (as solved): largest |sum - 1| = {:.3e}; KKT residual {:.1e}",
        report.partition_error, report.kkt_residual
    );
    let normalized = BbwOptions {
        partition_of_unity: PartitionOfUnity::Normalize,
        ..Default::default()
    };
    let (w, _) =
        bounded_biharmonic_weights(BbwDomain::Tetrahedra(&rig.mesh), &handles, &normalized)?;
    let sum_error = w
        .data
        .chunks_exact(m)
        .map(|r| (r.iter().sum::<f64>() - 1.0).abs())
        .fold(0.0f64, f64::max);
    println!("partition of unity (normalized): largest |sum - 1| = {sum_error:.1e}");
    // The partition of unity as a constraint of one QP over all twenty bones.
    let constrained = BbwOptions {
        partition_of_unity: PartitionOfUnity::Constrained,
        ..Default::default()
    };
    let started = std::time::Instant::now();
    let (wc, coupled) =
        bounded_biharmonic_weights(BbwDomain::Tetrahedra(&rig.mesh), &handles, &constrained)?;
    let coupled_seconds = started.elapsed().as_secs_f64();
    let moved = wc
        .data
        .iter()
        .zip(&w.data)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f64, f64::max);
    println!(
        "partition of unity (constrained) in {coupled_seconds:.2} s: {} coupled steps, \
         largest |sum - 1| = {:.1e}, KKT residual {:.1e}; differs from the normalized \
         weights by up to {moved:.3}",
        coupled.partition_iterations, coupled.partition_error, coupled.kkt_residual
    );
    Ok(())
}
