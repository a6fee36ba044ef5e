//! Motion on skeletons: retargeting a clip from one skeleton to another
//! ([`retarget`]), with the joint naming schemes it recognises ([`naming`]).

pub mod naming;
pub mod retarget;

pub use naming::{HumanJoint, NamingScheme};
pub use retarget::{
    Axis, JointMap, RetargetOptions, RetargetReport, Retargeter, UpSource, detect_up,
};
