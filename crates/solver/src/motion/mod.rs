//! Motion on skeletons and the characters they drive: retargeting a clip from one
//! skeleton to another ([`retarget`]), with the joint naming schemes it recognises
//! ([`naming`]); foot contacts held in place by two-bone IK ([`foot_lock`]); both in one
//! call ([`character`]); and secondary motion riding on a skinned character: cloth pinned
//! to the skin and colliding with the body ([`skinned_cloth`]), and a soft-tissue layer
//! following the skin ([`soft_tissue`]).

pub mod character;
pub mod foot_lock;
pub mod naming;
pub mod retarget;
pub mod skinned_cloth;
pub mod soft_tissue;

pub use character::{ReachGoal, ReachReport, RetargetedClip, SourceFrames, reach, retarget_clip};
pub use foot_lock::{
    ContactOptions, Leg, LegLock, Sliding, detect_contacts, leg_contacts, lock_feet, sliding,
};
pub use naming::{HumanJoint, NamingScheme};
pub use retarget::{
    Axis, JointMap, RetargetOptions, RetargetReport, Retargeter, UpSource, detect_up,
};
pub use soft_tissue::{
    LATTICE_INFLUENCES, LatticeDynamics, LatticeSkin, SoftRegion, SoftTissue, SoftTissueParams,
    StepReport, SurfaceEmbedding,
};
