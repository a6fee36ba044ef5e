//! Joint naming schemes: the canonical humanoid joints ([`HumanJoint`]) and what common
//! rigs call them, so that a clip can move between skeletons without a hand-written map.
//!
//! - **CMU** motion capture (the Carnegie Mellon BVH conversions): `Hips`, `LowerBack`,
//!   `Spine`, `Spine1`, `Neck`, `Neck1`, `Head`, `LeftShoulder`, `LeftArm`,
//!   `LeftForeArm`, `LeftHand`, `LHipJoint`, `LeftUpLeg`, `LeftLeg`, `LeftFoot`,
//!   `LeftToeBase`, and the same on the right.
//! - **Mixamo**: the same names behind a `mixamorig:` prefix (any `prefix:` is stripped),
//!   with `Spine`, `Spine1`, `Spine2`, the last being the chest.
//! - **glTF sample figures** (Khronos' CesiumMan and RiggedFigure share one rig of 19
//!   unnamed joints): nodes named `node_N` by index, as `sinew pose` prints them. The
//!   figures stand +Y up and face +X (their toes point +X), so their left is -Z.
//!
//! A scheme is recognised by how many of its names a skeleton has
//! ([`NamingScheme::detect`]).

use sinew_geometry::Skeleton;

/// A joint of the canonical humanoid: the joints every scheme below names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum HumanJoint {
    /// The pelvis, the root of the body.
    Hips,
    /// The lower spine.
    Spine,
    /// The upper spine, where the arms and neck branch off.
    Chest,
    /// The neck.
    Neck,
    /// The head.
    Head,
    /// Left clavicle.
    LeftShoulder,
    /// Left upper arm (the shoulder joint).
    LeftUpperArm,
    /// Left forearm (the elbow).
    LeftLowerArm,
    /// Left hand (the wrist).
    LeftHand,
    /// Left thigh (the hip joint).
    LeftUpperLeg,
    /// Left shin (the knee).
    LeftLowerLeg,
    /// Left foot (the ankle).
    LeftFoot,
    /// Left toes (the ball of the foot).
    LeftToes,
    /// Right clavicle.
    RightShoulder,
    /// Right upper arm.
    RightUpperArm,
    /// Right forearm.
    RightLowerArm,
    /// Right hand.
    RightHand,
    /// Right thigh.
    RightUpperLeg,
    /// Right shin.
    RightLowerLeg,
    /// Right foot.
    RightFoot,
    /// Right toes.
    RightToes,
}

impl HumanJoint {
    /// Every canonical joint.
    pub const ALL: [HumanJoint; 21] = [
        HumanJoint::Hips,
        HumanJoint::Spine,
        HumanJoint::Chest,
        HumanJoint::Neck,
        HumanJoint::Head,
        HumanJoint::LeftShoulder,
        HumanJoint::LeftUpperArm,
        HumanJoint::LeftLowerArm,
        HumanJoint::LeftHand,
        HumanJoint::LeftUpperLeg,
        HumanJoint::LeftLowerLeg,
        HumanJoint::LeftFoot,
        HumanJoint::LeftToes,
        HumanJoint::RightShoulder,
        HumanJoint::RightUpperArm,
        HumanJoint::RightLowerArm,
        HumanJoint::RightHand,
        HumanJoint::RightUpperLeg,
        HumanJoint::RightLowerLeg,
        HumanJoint::RightFoot,
        HumanJoint::RightToes,
    ];
}

/// A naming scheme (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NamingScheme {
    /// CMU motion capture BVH names.
    Cmu,
    /// Mixamo names (`mixamorig:` or any other `prefix:`).
    Mixamo,
    /// The rig shared by the glTF sample figures CesiumMan and RiggedFigure.
    GltfSampleFigure,
}

use HumanJoint as H;

const CMU: &[(HumanJoint, &str)] = &[
    (H::Hips, "Hips"),
    (H::Spine, "Spine"),
    (H::Chest, "Spine1"),
    (H::Neck, "Neck"),
    (H::Head, "Head"),
    (H::LeftShoulder, "LeftShoulder"),
    (H::LeftUpperArm, "LeftArm"),
    (H::LeftLowerArm, "LeftForeArm"),
    (H::LeftHand, "LeftHand"),
    (H::LeftUpperLeg, "LeftUpLeg"),
    (H::LeftLowerLeg, "LeftLeg"),
    (H::LeftFoot, "LeftFoot"),
    (H::LeftToes, "LeftToeBase"),
    (H::RightShoulder, "RightShoulder"),
    (H::RightUpperArm, "RightArm"),
    (H::RightLowerArm, "RightForeArm"),
    (H::RightHand, "RightHand"),
    (H::RightUpperLeg, "RightUpLeg"),
    (H::RightLowerLeg, "RightLeg"),
    (H::RightFoot, "RightFoot"),
    (H::RightToes, "RightToeBase"),
];

/// Mixamo names its joints as CMU does, but with three spine joints, the last the chest.
const MIXAMO_CHEST: &str = "Spine2";

/// CesiumMan and RiggedFigure: the hips (node 2) branch into the spine (11) and the two
/// legs (3 and 7, each thigh, shin, foot, toes); the chest (12) into the neck (19) and
/// the arms (13 and 16, each upper arm, forearm, hand). Nodes 7-10 and 16-18 lie on -Z,
/// the figure's left (it faces +X). The rig has no clavicles.
const GLTF_SAMPLE_FIGURE: &[(HumanJoint, &str)] = &[
    (H::Hips, "node_2"),
    (H::Spine, "node_11"),
    (H::Chest, "node_12"),
    (H::Neck, "node_19"),
    (H::Head, "node_20"),
    (H::LeftUpperArm, "node_16"),
    (H::LeftLowerArm, "node_17"),
    (H::LeftHand, "node_18"),
    (H::LeftUpperLeg, "node_7"),
    (H::LeftLowerLeg, "node_8"),
    (H::LeftFoot, "node_9"),
    (H::LeftToes, "node_10"),
    (H::RightUpperArm, "node_13"),
    (H::RightLowerArm, "node_14"),
    (H::RightHand, "node_15"),
    (H::RightUpperLeg, "node_3"),
    (H::RightLowerLeg, "node_4"),
    (H::RightFoot, "node_5"),
    (H::RightToes, "node_6"),
];

/// `name` without a `prefix:` (Mixamo's `mixamorig:`, Maya namespaces).
fn unprefixed(name: &str) -> &str {
    name.rsplit_once(':').map_or(name, |(_, rest)| rest)
}

impl NamingScheme {
    /// Every built-in scheme.
    pub const ALL: [NamingScheme; 3] = [
        NamingScheme::Cmu,
        NamingScheme::Mixamo,
        NamingScheme::GltfSampleFigure,
    ];

    /// The scheme's name, as the command line takes it.
    pub fn name(self) -> &'static str {
        match self {
            NamingScheme::Cmu => "cmu",
            NamingScheme::Mixamo => "mixamo",
            NamingScheme::GltfSampleFigure => "gltf-sample-figure",
        }
    }

    /// The name this scheme gives `joint`, if it names it.
    fn name_of(self, joint: HumanJoint) -> Option<&'static str> {
        let table = match self {
            NamingScheme::Mixamo if joint == HumanJoint::Chest => return Some(MIXAMO_CHEST),
            NamingScheme::Cmu | NamingScheme::Mixamo => CMU,
            NamingScheme::GltfSampleFigure => GLTF_SAMPLE_FIGURE,
        };
        table
            .iter()
            .find(|(j, _)| *j == joint)
            .map(|(_, name)| *name)
    }

    /// How many joints the scheme names.
    fn named(self) -> usize {
        HumanJoint::ALL
            .iter()
            .filter(|&&j| self.name_of(j).is_some())
            .count()
    }

    /// The joint of `skeleton` this scheme calls `joint`, if the skeleton has it.
    pub fn find(self, skeleton: &Skeleton, joint: HumanJoint) -> Option<usize> {
        let name = self.name_of(joint)?;
        let names = skeleton.names();
        match self {
            NamingScheme::GltfSampleFigure => names.iter().position(|n| n == name),
            _ => names.iter().position(|n| unprefixed(n) == name),
        }
    }

    /// How many of the scheme's joints `skeleton` has.
    pub fn matches(self, skeleton: &Skeleton) -> usize {
        HumanJoint::ALL
            .iter()
            .filter(|&&joint| self.find(skeleton, joint).is_some())
            .count()
    }

    /// The scheme that names the most joints of `skeleton`, when it names at least the
    /// hips and half of its own joints.
    pub fn detect(skeleton: &Skeleton) -> Option<NamingScheme> {
        NamingScheme::ALL
            .into_iter()
            .map(|scheme| (scheme, scheme.matches(skeleton)))
            .filter(|&(scheme, count)| {
                scheme.find(skeleton, HumanJoint::Hips).is_some() && 2 * count >= scheme.named()
            })
            .max_by_key(|&(_, count)| count)
            .map(|(scheme, _)| scheme)
    }
}
