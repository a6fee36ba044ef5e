//! Trivial Graph Format (TGF) skeletons, as libigl writes them.
//!
//! # Format
//!
//! ```text
//! 1 x y z [extra ...]      joint lines: a 1-based index and a rest position; extra
//! 2 x y z [extra ...]      values (libigl leaves uninitialized numbers there) are ignored
//! #                        section separator
//! 1 2 [extra ...]          bone lines: 1-based `tail tip` joint indices, in bone order
//! 2 3
//! #                        optional: a third section of "pseudo-edges", ignored
//! ```
//!
//! Joint lines must come in index order 1, 2, 3, ... (the index is the line's place).
//! A bone's tail is its parent end: in libigl's forward kinematics the parent of a bone is
//! the bone whose tip is this bone's tail.

use std::path::Path;

use glam::DVec3;

use super::read_bytes;
use super::text::{self, Lines};
use crate::error::{Error, Result};
use crate::skeleton::Skeleton;
use crate::transform::Transform;

const FORMAT: &str = "TGF";

/// A TGF skeleton: rest joint positions and bones between them.
#[derive(Clone, Debug, PartialEq)]
pub struct Tgf {
    /// Rest positions of the joints.
    pub joints: Vec<DVec3>,
    /// Bones as 0-based `[tail, tip]` joint indices, in file order.
    pub bones: Vec<[usize; 2]>,
}

impl Tgf {
    /// For each bone, the bone whose tip is its tail (`None` for a root bone).
    pub fn bone_parents(&self) -> Vec<Option<usize>> {
        self.bones
            .iter()
            .map(|&[tail, _]| self.bones.iter().position(|&[_, tip]| tip == tail))
            .collect()
    }

    /// The joints as a [`Skeleton`] of joint nodes: a bone `[tail, tip]` makes `tail` the
    /// parent of `tip`; a joint that is no bone's tip is a root. Each joint's rest local
    /// transform is its offset from its parent (rotations identity, as TGF has none), and
    /// skeleton joint `k` is named `joint_{i + 1}` after its TGF joint `i` (the file's
    /// 1-based numbering). Parents come first in a skeleton, so the joints are in
    /// breadth-first order from the roots (file order among siblings); the second value
    /// maps each skeleton joint to its TGF joint.
    ///
    /// Errors: no joints, a joint that is the tip of two bones, a bone from a joint to
    /// itself, or a cycle of bones (not a forest), naming the joints (1-based).
    pub fn skeleton(&self) -> Result<(Skeleton, Vec<usize>)> {
        let n = self.joints.len();
        let mut parent: Vec<Option<usize>> = vec![None; n];
        for (b, &[tail, tip]) in self.bones.iter().enumerate() {
            if tail == tip {
                return Err(Error::invalid_parameter(
                    "bones",
                    format!("bone {} goes from joint {} to itself", b + 1, tip + 1),
                ));
            }
            if let Some(other) = parent[tip] {
                return Err(Error::invalid_parameter(
                    "bones",
                    format!(
                        "joint {} is the tip of two bones (from joints {} and {}): a \
                         skeleton is a tree",
                        tip + 1,
                        other + 1,
                        tail + 1
                    ),
                ));
            }
            parent[tip] = Some(tail);
        }
        let mut children = vec![Vec::new(); n];
        for (j, p) in parent.iter().enumerate() {
            if let Some(p) = *p {
                children[p].push(j);
            }
        }
        let mut order: Vec<usize> = (0..n).filter(|&j| parent[j].is_none()).collect();
        let mut next = 0;
        while next < order.len() {
            let j = order[next];
            order.extend(children[j].iter().copied());
            next += 1;
        }
        if order.len() < n {
            let first = (0..n).find(|j| !order.contains(j)).unwrap_or(0);
            return Err(Error::invalid_parameter(
                "bones",
                format!(
                    "the bones through joint {} make a cycle: a skeleton is a tree",
                    first + 1
                ),
            ));
        }
        let mut slot = vec![0usize; n];
        for (k, &j) in order.iter().enumerate() {
            slot[j] = k;
        }
        let names = order.iter().map(|&j| format!("joint_{}", j + 1)).collect();
        let parents = order.iter().map(|&j| parent[j].map(|p| slot[p])).collect();
        let rest = order
            .iter()
            .map(|&j| {
                let offset = match parent[j] {
                    Some(p) => self.joints[j] - self.joints[p],
                    None => self.joints[j],
                };
                Transform {
                    translation: offset.as_vec3(),
                    ..Transform::IDENTITY
                }
            })
            .collect();
        Ok((Skeleton::new(names, parents, rest)?, order))
    }
}

/// Parses TGF text.
pub fn parse(input: &[u8]) -> Result<Tgf> {
    let text = text::decode(FORMAT, input)?;
    let mut lines = Lines::new(FORMAT, text, None);
    let mut joints = Vec::new();
    let mut bones = Vec::new();
    let mut section = 0;
    while let Some(mut line) = lines.next_line() {
        let first = line.expect("a joint index, a bone or '#'")?;
        if first.text == "#" {
            section += 1;
            if section == 2 {
                break;
            }
            continue;
        }
        if section == 0 {
            let index = first.usize("the joint index")?;
            if index != joints.len() + 1 {
                return Err(first.error(format!(
                    "joint lines must be numbered 1, 2, 3, ...: expected {}, found {index}",
                    joints.len() + 1
                )));
            }
            let mut p = [0.0; 3];
            for (c, name) in p.iter_mut().zip(["x", "y", "z"]) {
                *c = line
                    .expect(format!("{name} of joint {index}"))?
                    .finite_f64(format!("{name} of joint {index}"))?;
            }
            joints.push(DVec3::from_array(p));
        } else {
            let tail = first.usize("the bone's tail joint")?;
            let tip_token = line.expect("the bone's tip joint")?;
            let tip = tip_token.usize("the bone's tip joint")?;
            for (token, value) in [(first, tail), (tip_token, tip)] {
                if value == 0 || value > joints.len() {
                    return Err(token.error(format!(
                        "joint {value} is out of range: joints are numbered 1 to {}",
                        joints.len()
                    )));
                }
            }
            if tail == tip {
                return Err(first.error(format!(
                    "bone {} joins joint {tail} to itself",
                    bones.len() + 1
                )));
            }
            bones.push([tail - 1, tip - 1]);
        }
    }
    if joints.is_empty() {
        return Err(lines.end_error("the file has no joints"));
    }
    Ok(Tgf { joints, bones })
}

/// Reads a TGF file.
pub fn read(path: &Path) -> Result<Tgf> {
    parse(&read_bytes(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Joint skeletons: parents first whatever the file's order, offsets as rest
    /// translations, the world positions the file's, and forests allowed; two parents,
    /// self-bones and cycles refused, naming the joints.
    #[test]
    fn joints_become_a_skeleton_with_parents_first() {
        // Joint 1 (index 0) hangs off joint 3 (index 2); joint 3 is the root; joint 4 is
        // on its own.
        let tgf = parse(b"1 1 2 0\n2 0 3 0\n3 0 0 1\n4 5 5 5\n#\n3 1\n1 2\n").unwrap();
        let (skeleton, order) = tgf.skeleton().unwrap();
        assert_eq!(order, vec![2, 3, 0, 1]);
        assert_eq!(skeleton.names()[0], "joint_3");
        assert_eq!(skeleton.parents(), &[None, None, Some(0), Some(2)]);
        let world = skeleton.rest_world();
        for (k, &j) in order.iter().enumerate() {
            let p = world[k].w_axis.truncate().as_dvec3();
            assert!((p - tgf.joints[j]).length() < 1e-6, "joint {j}: {p}");
        }
        let two_parents = parse(b"1 0 0 0\n2 1 0 0\n3 2 0 0\n#\n1 3\n2 3\n").unwrap();
        let err = two_parents.skeleton().unwrap_err().to_string();
        assert!(err.contains("joint 3 is the tip of two bones"), "{err}");
        let cycle = parse(b"1 0 0 0\n2 1 0 0\n3 2 0 0\n#\n1 2\n2 1\n").unwrap();
        let err = cycle.skeleton().unwrap_err().to_string();
        assert!(err.contains("cycle"), "{err}");
        // The parser refuses a self-bone; a `Tgf` built in code is checked again.
        let own = Tgf {
            joints: vec![DVec3::ZERO],
            bones: vec![[0, 0]],
        };
        assert!(
            own.skeleton()
                .unwrap_err()
                .to_string()
                .contains("to itself")
        );
    }

    #[test]
    fn reads_joints_bones_and_parents() {
        let text = b"1 0 0 0 9e300 junk\n2 1 0 0\n3 2 0 0\n#\n1 2\n2 3 1 0\n#\n1 3\n";
        let tgf = parse(text).unwrap();
        assert_eq!(tgf.joints.len(), 3);
        assert_eq!(tgf.joints[2], DVec3::new(2.0, 0.0, 0.0));
        assert_eq!(tgf.bones, vec![[0, 1], [1, 2]]);
        assert_eq!(tgf.bone_parents(), vec![None, Some(0)]);
    }

    #[test]
    fn bad_files_give_line_numbered_errors() {
        for (text, line) in [
            (&b""[..], 1),
            (b"1 0 0\n", 1),
            (b"1 0 0 0\n3 1 1 1\n", 2),
            (b"1 0 0 0\n2 1 0 0\n#\n1 5\n", 4),
            (b"1 0 0 0\n2 1 0 0\n#\n2 2\n", 4),
            (b"1 0 0 nan\n", 1),
            (b"1 0 0 0\n#\nx 1\n", 3),
        ] {
            match parse(text) {
                Err(crate::Error::Parse { line: l, .. }) => {
                    assert_eq!(l, line, "{:?}", String::from_utf8_lossy(text))
                }
                other => panic!("{:?}: {other:?}", String::from_utf8_lossy(text)),
            }
        }
    }
}
