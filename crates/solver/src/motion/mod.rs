//! Motion on skeletons: retargeting a clip from one skeleton to another
//! ([`retarget`]), with the joint naming schemes it recognises ([`naming`]), and foot
//! contacts held in place by two-bone IK ([`foot_lock`]).

pub mod foot_lock;
pub mod naming;
pub mod retarget;
pub mod skinned_cloth;

pub use foot_lock::{
    ContactOptions, Leg, LegLock, Sliding, detect_contacts, leg_contacts, lock_feet, sliding,
};
pub use naming::{HumanJoint, NamingScheme};
pub use retarget::{
    Axis, JointMap, RetargetOptions, RetargetReport, Retargeter, UpSource, detect_up,
};
