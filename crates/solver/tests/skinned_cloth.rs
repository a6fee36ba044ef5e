//! A cape on CesiumMan walking for 10 s: finite, never deeper than 1 mm inside a body
//! capsule after any substep, its top row on the skin; and the capsules fitted to the
//! skin.

use glam::Vec3;
use sinew_geometry::io::gltf_skin;
use sinew_solver::motion::skinned_cloth::{
    Attachment, BodyCapsules, CapeOptions, CapsuleFitOptions, cape,
};
use sinew_solver::rig::{GltfCharacter, SkinningMethod};
use sinew_testsupport::testdata;

fn cesium_man() -> Option<GltfCharacter> {
    let path = testdata::file("assets/gltf/CesiumMan.glb")?;
    Some(GltfCharacter::new(gltf_skin::read(&path).unwrap()).unwrap())
}

#[test]
fn capsules_fit_inside_the_skin() {
    let Some(mut character) = cesium_man() else {
        return;
    };
    let body = BodyCapsules::fit(&mut character, &CapsuleFitOptions::default()).unwrap();
    let world = character.joint_world().to_vec();
    let mut segments = vec![[Vec3::ZERO; 2]; body.len()];
    body.segments(&world, &mut segments);
    // CesiumMan's 19 joints: 18 bones, and the leaves (head, hands, toes).
    assert!(body.len() >= 15, "{} capsules", body.len());
    let mut inside = 0usize;
    let posed = &character.primitives()[0].positions;
    for &x in posed {
        if body.penetration(&segments, 0.0, x) > 0.0 {
            inside += 1;
        }
    }
    for (c, [a, b]) in body.capsules().iter().zip(&segments) {
        println!(
            "capsule {:>2} -> {:>2}: length {:.3} m, radius {:.3} m from {} vertices",
            c.a.joint,
            c.b.joint,
            a.distance(*b),
            c.radius,
            c.vertices
        );
        assert!(c.radius > 0.005 && c.radius < 0.2, "radius {}", c.radius);
    }
    let fraction = inside as f64 / posed.len() as f64;
    println!(
        "skin vertices inside a capsule: {inside} of {} ({:.1}%)",
        posed.len(),
        100.0 * fraction
    );
    // The lower quartile of each bone's distances: most of the skin stays outside.
    assert!(fraction < 0.35, "{fraction}");
}

#[test]
fn cape_on_walking_cesium_man() {
    let Some(mut character) = cesium_man() else {
        return;
    };
    let body = BodyCapsules::fit(&mut character, &CapsuleFitOptions::default()).unwrap();
    let options = CapeOptions::default();
    character
        .evaluate(Some(0), 0.0, SkinningMethod::Linear)
        .unwrap();
    let mut cloth = cape(&character, body, &options).unwrap();
    assert_eq!(cloth.len(), options.columns * options.rows);
    cloth.set_measure_penetration(true);
    let duration = character.scene().animation.clips[0].duration();
    let dt = options.stepping.frame_dt;
    let frames = (10.0 / dt).round() as usize;
    let mut lowest = f32::INFINITY;
    // Frames where some free particle rests on a capsule (within 0.5 mm of its
    // inflated surface): the check below is about a cape that does touch the body.
    let mut touching = 0usize;
    for f in 1..=frames {
        let t = (f as f64 * dt) as f32 % duration;
        character
            .evaluate(Some(0), t, SkinningMethod::Linear)
            .unwrap();
        cloth.step(&character).unwrap();
        assert!(
            cloth.positions().iter().all(|x| x.is_finite()),
            "NaN at frame {f}"
        );
        lowest = cloth.positions().iter().map(|x| x.y).fold(lowest, f32::min);
        let thickness = options.stepping.thickness;
        let pinned: Vec<usize> = cloth.attachments().iter().map(|&(i, _)| i).collect();
        let touches = cloth.positions().iter().enumerate().any(|(i, x)| {
            !pinned.contains(&i)
                && cloth
                    .body()
                    .penetration(cloth.capsule_segments(), thickness + 5e-4, (*x).into())
                    > 0.0
        });
        touching += usize::from(touches);
        if f % 60 == 0 {
            // The pinned row is where its attachments are.
            for &(i, a) in cloth.attachments() {
                let Attachment::Skin(_) = a else {
                    panic!("the cape hangs from the skin")
                };
                let x: Vec3 = cloth.positions()[i].into();
                assert!(x.distance(a.position(&character)) < 1e-4, "pin {i}");
            }
        }
    }
    println!(
        "{frames} frames, {touching} with the cape touching the body, deepest penetration {:.4} mm, lowest particle at {lowest:.3} m",
        1e3 * cloth.deepest_penetration()
    );
    assert!(touching > frames / 2, "the cape rests on the body");
    assert!(cloth.deepest_penetration() <= 1e-3);
    // It hangs: the cape reaches down below the hips.
    assert!(lowest < 0.5, "{lowest}");
}

/// A small flag pinned to CesiumMan's chest bone (`Attachment::Bone`) above a floor the
/// system brings itself: the pins ride with the bone, and the floor, kept beside the
/// body's capsules, holds the flag up while the capsules move.
#[test]
fn bone_pins_ride_with_the_bone_and_the_systems_floor_stays() {
    use glam::DVec3;
    use sinew_solver::motion::skinned_cloth::{JointPoint, SkinnedCloth, SkinnedClothOptions};
    use sinew_solver::sim::{ClothParams, Collider, Shape, cloth_grid};
    let Some(mut character) = cesium_man() else {
        return;
    };
    let body = BodyCapsules::fit(&mut character, &CapsuleFitOptions::default()).unwrap();
    character
        .evaluate(Some(0), 0.0, SkinningMethod::Linear)
        .unwrap();
    let nodes = character.scene().animation.nodes();
    let chest = nodes.find("node_12").unwrap();
    let world = character.joint_world()[chest];
    let at = world.w_axis.truncate();
    // A 6 x 6 flag, 0.3 m square, in a vertical plane 0.25 m behind the chest (-X),
    // its top row on the chest bone.
    let params = ClothParams {
        mass: 0.002,
        ..Default::default()
    };
    let mut system = cloth_grid(6, 6, 0.3, 0.3, &params).unwrap();
    let origin = at + Vec3::new(-0.25, 0.0, -0.15);
    for p in system.particles.pos.iter_mut() {
        *p = (origin + Vec3::new(0.0, p.y as f32, p.x as f32)).as_dvec3();
    }
    let floor = at.y - 0.2;
    system.colliders.push(
        Collider::new(Shape::Plane {
            point: DVec3::new(0.0, f64::from(floor), 0.0),
            normal: DVec3::Y,
        })
        .unwrap(),
    );
    let inverse = world.inverse();
    let pins: Vec<(usize, Attachment)> = (0..6)
        .map(|c| {
            let x: Vec3 = system.particles.pos[c].as_vec3();
            (
                c,
                Attachment::Bone(JointPoint {
                    joint: chest,
                    local: inverse.transform_point3(x),
                }),
            )
        })
        .collect();
    let triangles = sinew_geometry::generate::grid(6, 6, 1.0, 1.0)
        .unwrap()
        .triangles()
        .to_vec();
    let mut flag = SkinnedCloth::new(
        system,
        triangles,
        pins,
        body,
        &character,
        SkinnedClothOptions::default(),
    )
    .unwrap();
    let duration = character.scene().animation.clips[0].duration();
    let mut lowest = f32::INFINITY;
    for f in 1..=240 {
        character
            .evaluate(
                Some(0),
                (f as f32 / 60.0) % duration,
                SkinningMethod::Linear,
            )
            .unwrap();
        flag.step(&character).unwrap();
        for &(i, a) in flag.attachments() {
            let x: Vec3 = flag.positions()[i].into();
            assert!(
                x.distance(a.position(&character)) < 1e-4,
                "pin {i} at frame {f}"
            );
        }
        lowest = flag.positions().iter().map(|x| x.y).fold(lowest, f32::min);
    }
    println!(
        "flag: lowest particle {:.4} m above the floor",
        lowest - floor
    );
    // The flag is 0.3 m long and the floor 0.2 m below its top: it rests on the floor.
    assert!(
        lowest >= floor - 1e-4,
        "{lowest} below the floor at {floor}"
    );
    assert!(lowest < floor + 0.02, "the flag reaches the floor");
}
