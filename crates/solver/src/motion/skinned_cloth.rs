//! Cloth riding on a skinned character: a cape, a skirt or a flag whose pinned particles
//! follow the skin, colliding with capsules built from the skeleton.
//!
//! # Body capsules
//!
//! [`BodyCapsules::fit`] gives every bone of the skin (a skin joint whose parent is a
//! skin joint) one capsule around the segment between the two joints, and every leaf
//! joint that dominates vertices (a head, a hand, a foot) one capsule from the joint
//! along its parent bone to the farthest of those vertices. The radius is fitted to the
//! skin at the rest pose: every vertex is assigned to the capsules of its dominant joint
//! (the largest weight), to the one whose axis is nearest, and among the vertices whose
//! projection falls inside the axis (`0 < t < 1`) the radius is the `quantile` of their
//! distances to the axis (default the lower quartile, so the capsule lies inside the
//! skin where the skin is thin and bulges past it only where the limb is flattest).
//! A capsule's ends are stored in the frames of their joints, so it follows the bones
//! of any pose: `a = W_a p_a`, `b = W_b p_b`.
//!
//! # Attachments
//!
//! A pinned particle follows either a bone (a point fixed in the joint's frame) or the
//! skin ([`SkinAttachment`]): the nearest point `q = sum_k beta_k v_k` of a skinned
//! triangle, found in the pose the cloth is hung in, plus the particle's offset from it
//! in the triangle's frame `(e, n x e, n)` (`e` the first edge's direction, `n` the unit
//! normal), so the offset turns with the skin:
//!
//! ```text
//! x = sum_k beta_k v_k(t) + o_1 e(t) + o_2 (n(t) x e(t)) + o_3 n(t).
//! ```
//!
//! # Stepping
//!
//! [`SkinnedCloth::step`] advances one frame `dt` of the character's motion in `n`
//! substeps of XPBD ([`XpbdF32`], Macklin, Muller and Chentanez 2016, and the small
//! steps of Macklin et al. 2019, "Small steps in physics simulation"). The attachments'
//! targets and the capsules are known at the frame's start and end (the character is
//! evaluated once a frame) and interpolated linearly in between: before substep `k`
//! every pinned particle is put at `lerp(x_0, x_1, k / n)` with velocity
//! `(x_1 - x_0) / dt`, which carries it to the next substep's target, and the capsules
//! are moved to where they are at the substep's end, `lerp(a_0, a_1, (k + 1) / n)`,
//! before the substep's contacts are resolved ([`crate::sim::resolve_all`]: projection
//! to the surface, restitution and Coulomb friction, repeated while a projection out of
//! one capsule pushes the particle into an overlapping one). Capsules are inflated by
//! the cloth's `thickness`.
//!
//! The cost of a frame is the character's evaluation (not counted here) plus the
//! substeps: `n (iterations * constraints + particles * nearby capsules)` (the f32
//! contact pass tests each group of 32 particles only against the capsules whose bounds
//! reach it); the step allocates nothing itself.

use glam::{Mat4, Vec3, Vec3A};
use sinew_geometry::Skeleton;

use super::naming::{HumanJoint, NamingScheme};
use crate::error::{Error, Result};
use crate::rig::{GltfCharacter, SkinningMethod};
use crate::sim::realtime::XpbdF32;
use crate::sim::{ClothParams, Collider, MassSpringStepOptions, Shape, cloth_grid};

/// One end of a capsule: a point fixed in a joint's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointPoint {
    /// The joint, an index into [`GltfCharacter::joint_world`].
    pub joint: usize,
    /// The point in that joint's frame.
    pub local: Vec3,
}

impl JointPoint {
    /// Where the point is for the world matrices `world`.
    pub fn world(&self, world: &[Mat4]) -> Vec3 {
        world
            .get(self.joint)
            .map_or(Vec3::NAN, |m| m.transform_point3(self.local))
    }
}

/// A capsule that follows the bones: the points within `radius` of the segment `a b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneCapsule {
    /// One end of the axis.
    pub a: JointPoint,
    /// The other end.
    pub b: JointPoint,
    /// Radius (m, world units).
    pub radius: f32,
    /// How many skin vertices the radius was fitted to.
    pub vertices: usize,
}

/// How [`BodyCapsules::fit`] sizes the capsules.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CapsuleFitOptions {
    /// The quantile of the assigned vertices' distances to the axis taken as the radius,
    /// in `(0, 1]`. Default 0.25.
    pub quantile: f32,
    /// A capsule fitted to fewer vertices than this is dropped. Default 8.
    pub min_vertices: usize,
}

impl Default for CapsuleFitOptions {
    fn default() -> Self {
        CapsuleFitOptions {
            quantile: 0.25,
            min_vertices: 8,
        }
    }
}

/// The capsules of a skinned body (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct BodyCapsules {
    capsules: Vec<BoneCapsule>,
}

/// Distance of `x` to the segment `a b`, and the parameter `t` of the nearest point
/// before clamping to `[0, 1]`.
fn segment_distance(x: Vec3, a: Vec3, b: Vec3) -> (f32, f32) {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        (x - a).dot(ab) / len2
    } else {
        0.0
    };
    (x.distance(a + t.clamp(0.0, 1.0) * ab), t)
}

/// The skin joints of every skin, as node-skeleton joints, per skin.
fn skin_node_joints(character: &GltfCharacter) -> Result<Vec<Vec<usize>>> {
    let animation = &character.scene().animation;
    animation
        .skins
        .iter()
        .map(|skin| {
            skin.joints
                .iter()
                .map(|&node| {
                    animation.joint_of_node(node).ok_or_else(|| {
                        Error::invalid_parameter("skin", format!("joint node {node} is missing"))
                    })
                })
                .collect()
        })
        .collect()
}

impl BodyCapsules {
    /// Fits the capsules to `character`'s skin at its rest pose (the character is left
    /// evaluated at the rest pose).
    ///
    /// Errors: a character without a skinned primitive, an invalid quantile, or no
    /// capsule with enough vertices.
    pub fn fit(character: &mut GltfCharacter, options: &CapsuleFitOptions) -> Result<Self> {
        if !(options.quantile > 0.0 && options.quantile <= 1.0) {
            return Err(Error::invalid_parameter(
                "quantile",
                format!("must be in (0, 1], got {}", options.quantile),
            ));
        }
        character.evaluate(None, 0.0, SkinningMethod::Linear)?;
        let world = character.joint_world().to_vec();
        let nodes = character.scene().animation.nodes().clone();
        let skins = skin_node_joints(character)?;
        let joint_position = |j: usize| world[j].w_axis.truncate();
        // Candidate capsules, per dominant node joint.
        let mut capsules: Vec<BoneCapsule> = Vec::new();
        let mut of_joint: Vec<Vec<usize>> = vec![Vec::new(); nodes.joint_count()];
        let mut in_skin = vec![false; nodes.joint_count()];
        for joints in &skins {
            for &j in joints {
                in_skin[j] = true;
            }
        }
        for j in 0..nodes.joint_count() {
            if !in_skin[j] {
                continue;
            }
            let children: Vec<usize> = nodes
                .children(j)
                .iter()
                .copied()
                .filter(|&c| in_skin[c])
                .collect();
            for &c in &children {
                of_joint[j].push(capsules.len());
                capsules.push(BoneCapsule {
                    a: JointPoint {
                        joint: j,
                        local: Vec3::ZERO,
                    },
                    b: JointPoint {
                        joint: c,
                        local: Vec3::ZERO,
                    },
                    radius: 0.0,
                    vertices: 0,
                });
            }
            if children.is_empty() {
                // A leaf: along its parent bone, sized below from its vertices.
                if let Some(p) = nodes.parent(j).filter(|&p| in_skin[p]) {
                    let direction = (joint_position(j) - joint_position(p)).normalize_or_zero();
                    if direction != Vec3::ZERO {
                        of_joint[j].push(capsules.len());
                        capsules.push(BoneCapsule {
                            a: JointPoint {
                                joint: j,
                                local: Vec3::ZERO,
                            },
                            // A unit direction for now, in world space; made local below.
                            b: JointPoint {
                                joint: j,
                                local: direction,
                            },
                            radius: -1.0,
                            vertices: 0,
                        });
                    }
                }
            }
        }
        // Every skinned vertex, with its dominant node joint.
        let mut samples: Vec<(Vec3, usize)> = Vec::new();
        for (p, posed) in character.primitives().iter().enumerate() {
            let Some((skin, influences)) = character.skin_influences(p) else {
                continue;
            };
            for (v, &x) in posed.positions.iter().enumerate() {
                let Some((joints, weights)) = influences.vertex(v) else {
                    continue;
                };
                let best = (0..weights.len()).max_by(|&a, &b| weights[a].total_cmp(&weights[b]));
                if let Some(k) = best.filter(|&k| weights[k] > 0.0)
                    && let Some(&j) = skins[skin].get(joints[k] as usize)
                {
                    samples.push((x, j));
                }
            }
        }
        if samples.is_empty() {
            return Err(Error::invalid_parameter(
                "character",
                "has no skinned vertices to fit body capsules to",
            ));
        }
        // Leaf capsules reach the farthest projection of their vertices.
        for c in capsules.iter_mut().filter(|c| c.radius < 0.0) {
            let origin = joint_position(c.a.joint);
            let direction = c.b.local;
            let reach = samples
                .iter()
                .filter(|&&(_, j)| j == c.a.joint)
                .map(|&(x, _)| (x - origin).dot(direction))
                .fold(0.0f32, f32::max);
            let tip = origin + reach * direction;
            let inverse = world[c.a.joint].inverse();
            c.b.local = inverse.transform_point3(tip);
            c.radius = 0.0;
        }
        let mut distances: Vec<Vec<f32>> = vec![Vec::new(); capsules.len()];
        for &(x, j) in &samples {
            let nearest = of_joint[j]
                .iter()
                .map(|&c| {
                    let cap = &capsules[c];
                    let (d, t) = segment_distance(x, cap.a.world(&world), cap.b.world(&world));
                    (c, d, t)
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((c, d, t)) = nearest
                && t > 0.0
                && t < 1.0
            {
                distances[c].push(d);
            }
        }
        let mut fitted = Vec::new();
        for (mut capsule, mut d) in capsules.into_iter().zip(distances) {
            if d.len() < options.min_vertices.max(1) {
                continue;
            }
            d.sort_by(f32::total_cmp);
            let index = ((options.quantile * d.len() as f32).ceil() as usize).clamp(1, d.len());
            capsule.radius = d[index - 1];
            capsule.vertices = d.len();
            if capsule.radius > 0.0 {
                fitted.push(capsule);
            }
        }
        if fitted.is_empty() {
            return Err(Error::invalid_parameter(
                "character",
                format!(
                    "no bone has {} skin vertices along it to fit a capsule to",
                    options.min_vertices
                ),
            ));
        }
        Ok(BodyCapsules { capsules: fitted })
    }

    /// The capsules.
    pub fn capsules(&self) -> &[BoneCapsule] {
        &self.capsules
    }

    /// Number of capsules.
    pub fn len(&self) -> usize {
        self.capsules.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.capsules.is_empty()
    }

    /// The axis end points of every capsule for the world matrices `world`, into `out`.
    pub fn segments(&self, world: &[Mat4], out: &mut [[Vec3; 2]]) {
        for (c, o) in self.capsules.iter().zip(out.iter_mut()) {
            *o = [c.a.world(world), c.b.world(world)];
        }
    }

    /// How deep `x` lies inside the deepest capsule, inflated by `thickness`, for the
    /// segments `segments` (from [`BodyCapsules::segments`]); 0 outside all of them.
    pub fn penetration(&self, segments: &[[Vec3; 2]], thickness: f32, x: Vec3) -> f32 {
        self.capsules
            .iter()
            .zip(segments)
            .map(|(c, &[a, b])| c.radius + thickness - segment_distance(x, a, b).0)
            .fold(0.0, f32::max)
    }
}

/// A point bound to a skinned triangle (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinAttachment {
    /// Index into [`GltfCharacter::primitives`].
    pub primitive: usize,
    /// The triangle.
    pub triangle: usize,
    /// Barycentric coordinates of the nearest point.
    pub barycentric: [f32; 3],
    /// The offset from it in the triangle's frame `(e, n x e, n)`.
    pub offset: [f32; 3],
}

/// The frame `(e, n x e, n)` of a triangle, `None` when it is degenerate.
fn triangle_frame(p: [Vec3; 3]) -> Option<[Vec3; 3]> {
    let e = (p[1] - p[0]).normalize_or_zero();
    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
    (e != Vec3::ZERO && n != Vec3::ZERO).then(|| [e, n.cross(e), n])
}

/// The point of triangle `p` nearest to `x`, as barycentric coordinates (Ericson 2005,
/// "Real-time collision detection", section 5.1.5: the Voronoi regions of the corners,
/// then of the edges, then the face).
fn closest_on_triangle(x: Vec3, p: [Vec3; 3]) -> [f32; 3] {
    let [a, b, c] = p;
    let (ab, ac, ax) = (b - a, c - a, x - a);
    let (d1, d2) = (ab.dot(ax), ac.dot(ax));
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bx = x - b;
    let (d3, d4) = (ab.dot(bx), ac.dot(bx));
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cx = x - c;
    let (d5, d6) = (ab.dot(cx), ac.dot(cx));
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denominator = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denominator, vc * denominator);
    [1.0 - v - w, v, w]
}

impl SkinAttachment {
    /// Binds `point` to the nearest non-degenerate skinned triangle of `character` as
    /// it is posed now, among the triangles whose three vertices' dominant joints all
    /// pass `allowed` (a node-skeleton joint index; `|_| true` for any).
    ///
    /// Errors: no skinned triangle passes, a non-finite point.
    pub fn nearest(
        character: &GltfCharacter,
        point: Vec3,
        allowed: impl Fn(usize) -> bool,
    ) -> Result<Self> {
        if !point.is_finite() {
            return Err(Error::invalid_parameter("point", "is not finite"));
        }
        let skins = skin_node_joints(character)?;
        let mut best: Option<(f32, SkinAttachment)> = None;
        for (p, posed) in character.primitives().iter().enumerate() {
            let Some((skin, influences)) = character.skin_influences(p) else {
                continue;
            };
            let dominant = |v: u32| -> Option<usize> {
                let (joints, weights) = influences.vertex(v as usize)?;
                let k = (0..weights.len()).max_by(|&a, &b| weights[a].total_cmp(&weights[b]))?;
                skins[skin].get(joints[k] as usize).copied()
            };
            for (t, tri) in posed.triangles.iter().enumerate() {
                if !tri.iter().all(|&v| dominant(v).is_some_and(&allowed)) {
                    continue;
                }
                let corners = tri.map(|v| posed.positions[v as usize]);
                let Some(frame) = triangle_frame(corners) else {
                    continue;
                };
                let beta = closest_on_triangle(point, corners);
                let q = beta[0] * corners[0] + beta[1] * corners[1] + beta[2] * corners[2];
                let distance = point.distance_squared(q);
                if best.as_ref().is_none_or(|(d, _)| distance < *d) {
                    let d = point - q;
                    best = Some((
                        distance,
                        SkinAttachment {
                            primitive: p,
                            triangle: t,
                            barycentric: beta,
                            offset: [d.dot(frame[0]), d.dot(frame[1]), d.dot(frame[2])],
                        },
                    ));
                }
            }
        }
        best.map(|(_, a)| a).ok_or_else(|| {
            Error::invalid_parameter(
                "character",
                "has no skinned triangle to attach to (among the allowed joints)",
            )
        })
    }

    /// Where the attached point is on `character` as posed now (NaN when the triangle
    /// degenerated in this pose or the indices do not exist).
    pub fn position(&self, character: &GltfCharacter) -> Vec3 {
        let Some(posed) = character.primitives().get(self.primitive) else {
            return Vec3::NAN;
        };
        let Some(tri) = posed.triangles.get(self.triangle) else {
            return Vec3::NAN;
        };
        let corners = tri.map(|v| {
            posed
                .positions
                .get(v as usize)
                .copied()
                .unwrap_or(Vec3::NAN)
        });
        let Some(frame) = triangle_frame(corners) else {
            return Vec3::NAN;
        };
        let [b0, b1, b2] = self.barycentric;
        let [o0, o1, o2] = self.offset;
        b0 * corners[0]
            + b1 * corners[1]
            + b2 * corners[2]
            + o0 * frame[0]
            + o1 * frame[1]
            + o2 * frame[2]
    }
}

/// What a pinned particle of a [`SkinnedCloth`] follows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Attachment {
    /// A point of the skin.
    Skin(SkinAttachment),
    /// A point fixed in a joint's frame.
    Bone(JointPoint),
}

impl Attachment {
    /// Where the attached point is on `character` as posed now.
    pub fn position(&self, character: &GltfCharacter) -> Vec3 {
        match self {
            Attachment::Skin(s) => s.position(character),
            Attachment::Bone(b) => b.world(character.joint_world()),
        }
    }
}

/// How a [`SkinnedCloth`] steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinnedClothOptions {
    /// The frame step (s): the time between two evaluations of the character. Default
    /// 1/60.
    pub frame_dt: f64,
    /// XPBD substeps per frame. Default 8.
    pub substeps: usize,
    /// Constraint sweeps per substep. Default 2.
    pub iterations: usize,
    /// Half the cloth's thickness (m): the capsules are inflated by it. Default 3 mm.
    pub thickness: f32,
    /// Coulomb friction of the body. Default 0.3.
    pub friction: f64,
}

impl Default for SkinnedClothOptions {
    fn default() -> Self {
        SkinnedClothOptions {
            frame_dt: 1.0 / 60.0,
            substeps: 8,
            iterations: 2,
            thickness: 0.003,
            friction: 0.3,
        }
    }
}

/// Cloth whose pinned particles follow a skinned character, colliding with its body
/// capsules (see the module documentation).
#[derive(Clone, Debug)]
pub struct SkinnedCloth {
    cloth: XpbdF32,
    triangles: Vec<[u32; 3]>,
    attachments: Vec<(usize, Attachment)>,
    body: BodyCapsules,
    options: SkinnedClothOptions,
    /// Attachment targets at the start and at the end of the coming frame.
    from: Vec<Vec3A>,
    to: Vec<Vec3A>,
    /// Capsule axes at the start and at the end of the coming frame.
    segments_from: Vec<[Vec3; 2]>,
    segments_to: Vec<[Vec3; 2]>,
    segments_now: Vec<[Vec3; 2]>,
    measure: bool,
    deepest: f32,
    frames: usize,
}

impl SkinnedCloth {
    /// Builds the cloth: `system` at the character's current pose (its rest lengths are
    /// its current lengths), the particles of `attachments` pinned to what they follow
    /// (and put there), `body`'s capsules as colliders besides the system's own (a
    /// floor stays where it is; the capsules follow the bones).
    ///
    /// Errors: invalid options, an attachment index out of range or twice, an
    /// attachment whose point is not finite in the current pose, and the errors of
    /// [`XpbdF32::new`].
    pub fn new(
        mut system: crate::sim::MassSpringSystem,
        triangles: Vec<[u32; 3]>,
        attachments: Vec<(usize, Attachment)>,
        body: BodyCapsules,
        character: &GltfCharacter,
        options: SkinnedClothOptions,
    ) -> Result<Self> {
        if !(options.frame_dt.is_finite() && options.frame_dt > 0.0) {
            return Err(Error::invalid_parameter(
                "frame_dt",
                format!("must be positive, got {}", options.frame_dt),
            ));
        }
        if options.substeps == 0 {
            return Err(Error::invalid_parameter("substeps", "must be at least 1"));
        }
        if !(options.thickness.is_finite() && options.thickness >= 0.0) {
            return Err(Error::invalid_parameter(
                "thickness",
                format!("must be non-negative, got {}", options.thickness),
            ));
        }
        let n = system.particles.len();
        let mut seen = vec![false; n];
        for &(i, a) in &attachments {
            if i >= n || std::mem::replace(&mut seen[i], true) {
                return Err(Error::invalid_parameter(
                    "attachments",
                    format!("particle {i} is out of range ({n} particles) or attached twice"),
                ));
            }
            let x = a.position(character);
            if !x.is_finite() {
                return Err(Error::invalid_parameter(
                    "attachments",
                    format!("particle {i}: its attachment has no position in this pose"),
                ));
            }
            system.particles.pin(i)?;
            system.particles.pos[i] = x.as_dvec3();
            system.particles.vel[i] = glam::DVec3::ZERO;
        }
        let mut segments = vec![[Vec3::ZERO; 2]; body.len()];
        body.segments(character.joint_world(), &mut segments);
        // The body's capsules first (the steps move them), then the system's own
        // colliders (a floor, a wall), which stay where they are.
        let still = std::mem::take(&mut system.colliders);
        for (c, &[a, b]) in body.capsules().iter().zip(&segments) {
            system.colliders.push(
                Collider::new(Shape::Capsule {
                    a: a.as_dvec3(),
                    b: b.as_dvec3(),
                    radius: f64::from(c.radius + options.thickness),
                })?
                .with_material(0.0, options.friction)?,
            );
        }
        system.colliders.extend(still);
        let settings = MassSpringStepOptions {
            dt: options.frame_dt / options.substeps as f64,
            substeps: 1,
            iterations: options.iterations,
            ..Default::default()
        };
        let cloth = XpbdF32::new(&system, settings)?;
        let from: Vec<Vec3A> = attachments
            .iter()
            .map(|(_, a)| a.position(character).into())
            .collect();
        Ok(SkinnedCloth {
            cloth,
            triangles,
            to: from.clone(),
            from,
            attachments,
            body,
            options,
            segments_from: segments.clone(),
            segments_to: segments.clone(),
            segments_now: segments,
            measure: false,
            deepest: 0.0,
            frames: 0,
        })
    }

    /// Measures, after every substep, how deep the deepest cloth particle lies inside a
    /// capsule (inflated by the thickness), kept as [`SkinnedCloth::deepest_penetration`].
    /// Off by default: it costs another particle-capsule sweep per substep.
    pub fn set_measure_penetration(&mut self, on: bool) {
        self.measure = on;
    }

    /// The deepest penetration seen after any substep since measuring was turned on (m).
    pub fn deepest_penetration(&self) -> f32 {
        self.deepest
    }

    /// Advances one frame: `character` must be evaluated at the frame's end time.
    ///
    /// Errors: an attachment lost its position (a degenerate skin triangle), or the
    /// cloth's state stopped being finite ([`Error::Unstable`]).
    pub fn step(&mut self, character: &GltfCharacter) -> Result<()> {
        for (k, (_, a)) in self.attachments.iter().enumerate() {
            let x = a.position(character);
            if !x.is_finite() {
                return Err(Error::invalid_parameter(
                    "attachments",
                    format!("attachment {k} has no position in this pose"),
                ));
            }
            self.to[k] = x.into();
        }
        self.body
            .segments(character.joint_world(), &mut self.segments_to);
        let n = self.options.substeps;
        let inv_dt = (1.0 / self.options.frame_dt) as f32;
        for s in 0..n {
            let (t0, t1) = (s as f32 / n as f32, (s + 1) as f32 / n as f32);
            for (k, &(i, _)) in self.attachments.iter().enumerate() {
                let (x0, x1) = (self.from[k], self.to[k]);
                self.cloth
                    .set_pinned(i, x0.lerp(x1, t0), (x1 - x0) * inv_dt)?;
            }
            for ((now, from), to) in self
                .segments_now
                .iter_mut()
                .zip(&self.segments_from)
                .zip(&self.segments_to)
            {
                *now = [from[0].lerp(to[0], t1), from[1].lerp(to[1], t1)];
            }
            for (collider, &[a, b]) in self
                .cloth
                .colliders_mut()
                .iter_mut()
                .zip(&self.segments_now)
            {
                if let Shape::Capsule { a: ca, b: cb, .. } = &mut collider.shape {
                    *ca = a.as_dvec3();
                    *cb = b.as_dvec3();
                }
            }
            self.cloth.step()?;
            if self.measure {
                let thickness = self.options.thickness;
                let w = self.cloth.inverse_masses();
                let deepest = self
                    .cloth
                    .positions()
                    .iter()
                    .zip(w)
                    .filter(|&(_, &w)| w > 0.0)
                    .map(|(x, _)| {
                        self.body
                            .penetration(&self.segments_now, thickness, (*x).into())
                    })
                    .fold(0.0, f32::max);
                self.deepest = self.deepest.max(deepest);
            }
        }
        std::mem::swap(&mut self.from, &mut self.to);
        std::mem::swap(&mut self.segments_from, &mut self.segments_to);
        self.frames += 1;
        Ok(())
    }

    /// Particle positions (m).
    pub fn positions(&self) -> &[Vec3A] {
        self.cloth.positions()
    }

    /// Particle velocities (m/s).
    pub fn velocities(&self) -> &[Vec3A] {
        self.cloth.velocities()
    }

    /// The cloth's triangles (for drawing and export).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The pinned particles and what they follow.
    pub fn attachments(&self) -> &[(usize, Attachment)] {
        &self.attachments
    }

    /// The body's capsules.
    pub fn body(&self) -> &BodyCapsules {
        &self.body
    }

    /// The capsule axes after the last substep.
    pub fn capsule_segments(&self) -> &[[Vec3; 2]] {
        &self.segments_now
    }

    /// The options.
    pub fn options(&self) -> &SkinnedClothOptions {
        &self.options
    }

    /// Frames stepped.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.cloth.len()
    }

    /// Whether the cloth has no particles.
    pub fn is_empty(&self) -> bool {
        self.cloth.is_empty()
    }
}

/// The shape and material of a cape ([`cape`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CapeOptions {
    /// Particles across. Default 40.
    pub columns: usize,
    /// Particles down. Default 50.
    pub rows: usize,
    /// Width as a multiple of the distance between the shoulder joints. Default 1.4 (the
    /// swinging arms brush its edges).
    pub width: f32,
    /// Length as a multiple of the hips' height above the feet. Default 1.25 (down to the
    /// calves, so the legs swinging back push it).
    pub length: f32,
    /// Gap between the back and the cape (m). Default 0.01.
    pub gap: f32,
    /// Total mass (kg). Default 0.5.
    pub mass: f64,
    /// Stretch, shear and bend stiffness (N/m) and damping (N s/m) of the springs;
    /// `mass` is ignored (see [`CapeOptions::mass`]). Default stretch 2000, shear 200,
    /// bend 0.5, damping 0.05.
    pub material: ClothParams,
    /// How the cape steps.
    pub stepping: SkinnedClothOptions,
}

impl Default for CapeOptions {
    fn default() -> Self {
        CapeOptions {
            columns: 40,
            rows: 50,
            width: 1.4,
            length: 1.25,
            gap: 0.01,
            mass: 0.5,
            material: ClothParams {
                stretch: 2000.0,
                shear: 200.0,
                bend: 0.5,
                damping: 0.05,
                mass: 1.0,
            },
            stepping: SkinnedClothOptions::default(),
        }
    }
}

/// The humanoid joints of a character's first skin that [`cape`] needs, as node-skeleton
/// joints: `(hips, chest, left upper arm, right upper arm, feet)`.
fn humanoid(character: &GltfCharacter) -> Result<(usize, usize, usize, usize, Vec<usize>)> {
    let animation = &character.scene().animation;
    if animation.skins.is_empty() {
        return Err(Error::invalid_parameter("character", "has no skin"));
    }
    let skin = animation.skin_skeleton(0)?;
    let skeleton: &Skeleton = &skin.skeleton;
    let scheme = NamingScheme::detect(skeleton).ok_or_else(|| {
        Error::invalid_parameter(
            "character",
            "its joint names follow no known scheme (CMU, Mixamo, glTF sample figures); a cape needs the hips, chest and upper arms",
        )
    })?;
    let node = |joint: HumanJoint| -> Result<usize> {
        let j = scheme.find(skeleton, joint).ok_or_else(|| {
            Error::invalid_parameter(
                "character",
                format!("has no {joint:?} joint ({} names)", scheme.name()),
            )
        })?;
        let node = animation.skins[0].joints[skin.skin_joint[j]];
        animation
            .joint_of_node(node)
            .ok_or_else(|| Error::invalid_parameter("skin", format!("node {node} is missing")))
    };
    let feet = [HumanJoint::LeftFoot, HumanJoint::RightFoot]
        .into_iter()
        .filter_map(|j| node(j).ok())
        .collect();
    Ok((
        node(HumanJoint::Hips)?,
        node(HumanJoint::Chest)?,
        node(HumanJoint::LeftUpperArm)?,
        node(HumanJoint::RightUpperArm)?,
        feet,
    ))
}

/// A cape on `character`'s back, as it is posed now: a `columns x rows` grid hung from
/// the shoulders, a gap behind the back, its top row attached to the skin of the torso
/// and the rest free, colliding with `body`. Pose the character where its motion starts
/// (the clip's first frame) before hanging the cape, so the first step does not jerk
/// the pins from another pose. The character must be a humanoid whose names a
/// [`NamingScheme`] knows, standing +Y up (glTF's convention); it faces the way its
/// feet point (its left cross up, without feet).
///
/// Errors: no recognisable hips, chest or upper arms, invalid options.
pub fn cape(
    character: &GltfCharacter,
    body: BodyCapsules,
    options: &CapeOptions,
) -> Result<SkinnedCloth> {
    if options.columns < 2 || options.rows < 2 {
        return Err(Error::invalid_parameter(
            "columns",
            "a cape needs at least 2 x 2 particles",
        ));
    }
    for (name, value) in [
        ("width", options.width),
        ("length", options.length),
        ("gap", options.gap),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(Error::invalid_parameter(
                name,
                format!("must be positive, got {value}"),
            ));
        }
    }
    if !(options.mass.is_finite() && options.mass > 0.0) {
        return Err(Error::invalid_parameter(
            "mass",
            format!("must be positive, got {}", options.mass),
        ));
    }
    let (hips, chest, left, right, feet) = humanoid(character)?;
    let world = character.joint_world();
    let at = |j: usize| world[j].w_axis.truncate();
    let up = Vec3::Y;
    let left_dir = at(left) - at(right);
    let span = left_dir.length();
    let lateral = (left_dir - left_dir.dot(up) * up).normalize_or_zero();
    if lateral == Vec3::ZERO {
        return Err(Error::invalid_parameter(
            "character",
            "its upper arms are not side by side",
        ));
    }
    let forward = lateral.cross(up);
    let ground = feet
        .iter()
        .map(|&f| at(f).dot(up))
        .fold(at(hips).dot(up), f32::min);
    let shoulder_height = 0.5 * (at(left) + at(right)).dot(up);
    let width = options.width * span;
    let length = options.length * (at(hips).dot(up) - ground).max(0.1 * span);
    let centre = 0.5 * (at(left) + at(right));
    // The back: the rearmost skin between the hips and the shoulders, within the cape.
    let hips_height = at(hips).dot(up);
    let mut back = f32::INFINITY;
    for posed in character.primitives() {
        for &x in &posed.positions {
            let h = x.dot(up);
            if h > hips_height
                && h < shoulder_height
                && (x - centre).dot(lateral).abs() < 0.5 * width
            {
                back = back.min((x - centre).dot(forward));
            }
        }
    }
    if !back.is_finite() {
        back = (at(chest) - centre).dot(forward);
    }
    let depth = back - options.gap;
    let (columns, rows) = (options.columns, options.rows);
    let mut material = options.material;
    material.mass = options.mass / (columns * rows) as f64;
    // The grid lies in x-y with rows along -y; map x to -lateral (left to right seen
    // from behind is +lateral... the order does not matter) and y to up.
    let mut system = cloth_grid(
        columns,
        rows,
        f64::from(width),
        f64::from(length),
        &material,
    )?;
    let origin = centre + depth * forward - 0.5 * width * lateral;
    for p in system.particles.pos.iter_mut() {
        let (x, y) = (p.x as f32, p.y as f32);
        *p = (origin + x * lateral + y * up).as_dvec3();
    }
    let triangles = sinew_geometry::generate::grid(columns, rows, 1.0, 1.0)?
        .triangles()
        .to_vec();
    // Only the torso holds the cape: triangles dominated by the spine's joints.
    let nodes = character.scene().animation.nodes();
    let mut torso = vec![false; nodes.joint_count()];
    let mut j = Some(chest);
    while let Some(k) = j {
        torso[k] = true;
        if k == hips {
            break;
        }
        j = nodes.parent(k);
    }
    for &c in nodes.children(chest) {
        if c != left && c != right {
            torso[c] = true;
        }
    }
    let mut attachments = Vec::with_capacity(columns);
    for c in 0..columns {
        let x: Vec3 = system.particles.pos[c].as_vec3();
        let skin =
            SkinAttachment::nearest(character, x, |j| torso.get(j).copied().unwrap_or(false))?;
        attachments.push((c, Attachment::Skin(skin)));
    }
    SkinnedCloth::new(
        system,
        triangles,
        attachments,
        body,
        character,
        options.stepping,
    )
}

/// The character of `scene` with a baked cloth, as one glTF document: the character's
/// nodes, meshes and skins as the file has them, one animation `name` of its sampled
/// `poses` (LINEAR, `poses[k]` at `times[k]`, [`Clip::from_poses`]) that replaces the
/// file's, and the cloth as a mesh node `cloth` whose morph weights in that same
/// animation play `cloth_frames` at the same times
/// ([`sinew_geometry::io::gltf_bake::vertex_animation_document`]).
///
/// Errors: fewer than two keys, counts that differ, and the writer's errors.
///
/// [`Clip::from_poses`]: sinew_geometry::clip::Clip::from_poses
pub fn character_bake_document(
    scene: &sinew_geometry::io::gltf_skin::GltfScene,
    name: &str,
    times: &[f32],
    poses: &[sinew_geometry::clip::Pose],
    cloth_frames: &[Vec<Vec3>],
    cloth_triangles: &[[u32; 3]],
) -> Result<sinew_geometry::io::gltf_write::GltfDocument> {
    use sinew_geometry::clip::Clip;
    use sinew_geometry::io::gltf_bake::vertex_animation_document;
    use sinew_geometry::io::gltf_write::GltfDocument;
    if times.len() < 2 || poses.len() != times.len() || cloth_frames.len() != times.len() {
        return Err(Error::invalid_parameter(
            "times",
            format!(
                "a bake needs two keys or more, with one pose and one cloth frame each (got {} times, {} poses, {} cloth frames)",
                times.len(),
                poses.len(),
                cloth_frames.len()
            ),
        ));
    }
    let animation = &scene.animation;
    let node_of_joint: Vec<usize> = (0..animation.nodes().joint_count())
        .map(|j| animation.node_of_joint(j).unwrap_or(j))
        .collect();
    let mut document = GltfDocument::from_scene(scene)?;
    document.animations.clear();
    let motion = Clip::from_poses(name, times, poses)?;
    document.add_clip(&motion, &node_of_joint)?;
    let views: Vec<&[Vec3]> = cloth_frames.iter().map(Vec::as_slice).collect();
    let baked = vertex_animation_document("cloth", &views, cloth_triangles, times)?;
    document.append(baked);
    // One animation: the character's channels and the cloth's weights together.
    if document.animations.len() == 2 {
        let cloth = document.animations.pop().map(|a| a.channels);
        document.animations[0]
            .channels
            .extend(cloth.unwrap_or_default());
    }
    if let Some(a) = document.animations.first_mut() {
        a.name = name.to_owned();
    }
    Ok(document)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_regions() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        assert_eq!(
            closest_on_triangle(Vec3::new(-1.0, -1.0, 0.5), p),
            [1.0, 0.0, 0.0]
        );
        assert_eq!(
            closest_on_triangle(Vec3::new(2.0, -0.1, 0.0), p),
            [0.0, 1.0, 0.0]
        );
        let b = closest_on_triangle(Vec3::new(0.25, 0.25, 3.0), p);
        assert!((b[0] - 0.5).abs() < 1e-6 && (b[1] - 0.25).abs() < 1e-6);
        let e = closest_on_triangle(Vec3::new(0.5, -2.0, 0.0), p);
        assert!((e[0] - 0.5).abs() < 1e-6 && (e[1] - 0.5).abs() < 1e-6 && e[2] == 0.0);
        let h = closest_on_triangle(Vec3::new(1.0, 1.0, 0.0), p);
        assert!((h[1] - 0.5).abs() < 1e-6 && (h[2] - 0.5).abs() < 1e-6);
        // Brute force over a fine sampling agrees anywhere.
        for &x in &[
            Vec3::new(0.3, 0.9, -0.2),
            Vec3::new(-0.5, 0.4, 0.1),
            Vec3::new(0.9, 0.6, 1.0),
        ] {
            let b = closest_on_triangle(x, p);
            let q = b[0] * p[0] + b[1] * p[1] + b[2] * p[2];
            let mut best = f32::INFINITY;
            for i in 0..=200 {
                for j in 0..=(200 - i) {
                    let s = Vec3::new(i as f32 / 200.0, j as f32 / 200.0, 0.0);
                    best = best.min(s.distance(x));
                }
            }
            assert!(
                q.distance(x) <= best + 1e-4,
                "{x}: {} vs {best}",
                q.distance(x)
            );
        }
    }

    #[test]
    fn segment_distance_clamps() {
        let (d, t) = segment_distance(Vec3::new(2.0, 1.0, 0.0), Vec3::ZERO, Vec3::X);
        assert!((d - 2f32.sqrt()).abs() < 1e-6 && (t - 2.0).abs() < 1e-6);
        let (d, _) = segment_distance(Vec3::new(0.5, 1.0, 0.0), Vec3::ZERO, Vec3::X);
        assert!((d - 1.0).abs() < 1e-6);
    }
}
