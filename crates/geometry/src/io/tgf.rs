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
use crate::error::Result;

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
