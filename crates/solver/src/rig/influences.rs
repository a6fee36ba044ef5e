//! Fixed-width skin influences for the real-time (f32) skinning paths.
//!
//! Every vertex has the same number of slots `width`, each a joint index and a weight,
//! in order of decreasing weight (the first slot is the vertex's strongest joint); unused
//! slots have weight 0 and joint 0. A fixed width keeps the per-vertex loop free
//! of branches and its data contiguous (`joints[width * v ..]`, `weights[width * v ..]`),
//! which is what the CPU kernels and the GPU buffers want. Any width is allowed, so no
//! influence is ever dropped unless the caller asks for it ([`Influences::from_sparse`]
//! with a smaller width).
//!
//! # Bad input (what [`Influences::from_raw`] does)
//!
//! - A weight that is negative or not finite: an error naming the vertex and slot.
//! - A joint index out of range on a slot with a positive weight: an error. With a zero
//!   weight the slot is unused and its index is ignored (set to 0).
//! - Weights that do not sum to 1: divided by their sum, as viewers do (three.js's
//!   `normalizeSkinWeights`), and counted in [`InfluenceReport::normalized`]; some
//!   published sample files have sums far below 1.
//! - A vertex whose weights are all zero: it gets weight 1 on its first slot's joint
//!   (three.js does the same), counted in [`InfluenceReport::unweighted`]; never NaN.

use sinew_geometry::io::gltf_skin::RawInfluences;

use super::SkinWeights;
use super::lane_groups::LaneGroups;
use crate::error::{Error, Result};

/// Weight sums further than this from 1 count as not normalized (f32 files round).
pub const NORMALIZATION_TOLERANCE: f32 = 2e-3;

/// Fixed-width joint indices and weights per vertex (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Influences {
    width: usize,
    joint_count: usize,
    joints: Vec<u32>,
    weights: Vec<f32>,
    /// The same influences regrouped for the SIMD kernels.
    groups: LaneGroups,
}

/// What [`Influences::from_raw`] repaired.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct InfluenceReport {
    /// Vertices whose weights were rescaled to sum to 1.
    pub normalized: usize,
    /// Vertices without any positive weight, bound to their first slot's joint.
    pub unweighted: usize,
}

impl InfluenceReport {
    /// Human-readable warnings, empty when nothing was repaired.
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.normalized > 0 {
            out.push(format!(
                "{} vertices have skin weights that do not sum to 1; they were normalized",
                self.normalized
            ));
        }
        if self.unweighted > 0 {
            out.push(format!(
                "{} vertices have no positive skin weight; each follows its first joint",
                self.unweighted
            ));
        }
        out
    }
}

/// Orders one vertex's slots by decreasing weight (stable; zero slots last).
fn sort_slots(joints: &mut [u32], weights: &mut [f32]) {
    for i in 1..weights.len() {
        let mut k = i;
        while k > 0 && weights[k - 1] < weights[k] {
            weights.swap(k - 1, k);
            joints.swap(k - 1, k);
            k -= 1;
        }
    }
}

impl Influences {
    /// From per-vertex slots as stored in a file (glTF `JOINTS_n` / `WEIGHTS_n`), for a
    /// skin of `joint_count` joints; see the module documentation for the repairs.
    pub fn from_raw(raw: &RawInfluences, joint_count: usize) -> Result<(Self, InfluenceReport)> {
        let width = raw.slots;
        if width == 0
            || raw.joints.len() != raw.weights.len()
            || !raw.joints.len().is_multiple_of(width)
        {
            return Err(Error::invalid_parameter(
                "influences",
                format!(
                    "{} joints and {} weights do not make whole vertices of {width} slots",
                    raw.joints.len(),
                    raw.weights.len()
                ),
            ));
        }
        let mut joints = raw.joints.clone();
        let mut weights = raw.weights.clone();
        let mut report = InfluenceReport::default();
        for (v, (js, ws)) in joints
            .chunks_exact_mut(width)
            .zip(weights.chunks_exact_mut(width))
            .enumerate()
        {
            let mut sum = 0.0f32;
            for (slot, (j, &w)) in js.iter_mut().zip(ws.iter()).enumerate() {
                if !w.is_finite() || w < 0.0 {
                    return Err(Error::invalid_parameter(
                        "weights",
                        format!(
                            "vertex {v}, slot {slot}: weight {w} (weights must be finite and non-negative)"
                        ),
                    ));
                }
                if w == 0.0 {
                    *j = 0;
                } else if *j as usize >= joint_count {
                    return Err(Error::invalid_parameter(
                        "joints",
                        format!(
                            "vertex {v}, slot {slot}: joint {j} with weight {w}, but the skin has {joint_count} joints"
                        ),
                    ));
                }
                sum += w;
            }
            // Largest weight first.
            sort_slots(js, ws);
            if sum == 0.0 {
                if joint_count == 0 {
                    return Err(Error::invalid_parameter(
                        "joints",
                        "the skin has no joints".to_string(),
                    ));
                }
                let first = raw.joints[v * width];
                js[0] = if (first as usize) < joint_count {
                    first
                } else {
                    0
                };
                ws[0] = 1.0;
                report.unweighted += 1;
            } else if (sum - 1.0).abs() > NORMALIZATION_TOLERANCE {
                let scale = 1.0 / sum;
                ws.iter_mut().for_each(|w| *w *= scale);
                report.normalized += 1;
            }
        }
        let groups = LaneGroups::new(width, &joints, &weights);
        Ok((
            Influences {
                width,
                joint_count,
                joints,
                weights,
                groups,
            },
            report,
        ))
    }

    /// From sparse weights (any number per vertex), keeping each vertex's `width`
    /// weights of largest magnitude and rescaling them to the row's sum when any were
    /// dropped. Weights are kept as given when all fit, negatives and sums other than 1
    /// included (libigl's LBS does not normalize either; see [`SkinWeights`]);
    /// `width = max_influences()` keeps everything.
    pub fn from_sparse(weights: &SkinWeights, width: usize) -> Result<Self> {
        if width == 0 {
            return Err(Error::invalid_parameter("width", "must be at least 1"));
        }
        let n = weights.vertex_count();
        let mut out = Influences {
            width,
            joint_count: weights.bone_count(),
            joints: vec![0; n * width],
            weights: vec![0.0; n * width],
            groups: LaneGroups::default(),
        };
        let mut order: Vec<usize> = Vec::new();
        for v in 0..n {
            let (bones, ws) = weights.vertex(v).unwrap_or((&[], &[]));
            order.clear();
            order.extend(0..bones.len());
            order.sort_by(|&a, &b| ws[b].abs().total_cmp(&ws[a].abs()));
            let kept = &order[..bones.len().min(width)];
            let total: f64 = ws.iter().sum();
            let kept_total: f64 = kept.iter().map(|&k| ws[k]).sum();
            let scale = if kept.len() < bones.len() && kept_total.abs() > 1e-12 {
                total / kept_total
            } else {
                1.0
            };
            for (slot, &k) in kept.iter().enumerate() {
                out.joints[v * width + slot] = bones[k];
                out.weights[v * width + slot] = (ws[k] * scale) as f32;
            }
        }
        out.groups = LaneGroups::new(width, &out.joints, &out.weights);
        Ok(out)
    }

    /// Slots per vertex.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.joints.len() / self.width
    }

    /// Number of joints the indices refer to.
    pub fn joint_count(&self) -> usize {
        self.joint_count
    }

    /// Joint indices of all slots, vertex after vertex.
    pub fn joints(&self) -> &[u32] {
        &self.joints
    }

    /// Weights of all slots, vertex after vertex.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// The influences grouped for the SIMD kernels.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(crate) fn lane_groups(&self) -> &LaneGroups {
        &self.groups
    }

    /// Joints and weights of vertex `v`.
    pub fn vertex(&self, v: usize) -> Option<(&[u32], &[f32])> {
        let range = v * self.width..(v + 1) * self.width;
        Some((self.joints.get(range.clone())?, self.weights.get(range)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(joints: Vec<u32>, weights: Vec<f32>) -> RawInfluences {
        RawInfluences {
            slots: 4,
            joints,
            weights,
        }
    }

    #[test]
    fn repairs_are_reported_and_never_nan() {
        let r = raw(
            vec![1, 2, 0, 0, 3, 0, 0, 0, 1, 9, 9, 9],
            vec![0.2, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        );
        let (inf, report) = Influences::from_raw(&r, 4).unwrap();
        assert_eq!(report.normalized, 1);
        assert_eq!(report.unweighted, 1);
        assert_eq!(report.warnings().len(), 2);
        let (j, w) = inf.vertex(0).unwrap();
        assert_eq!(&j[..2], &[1, 2]);
        assert!((w[0] - 0.5).abs() < 1e-7 && (w[1] - 0.5).abs() < 1e-7);
        // All-zero vertex: weight 1 on its first slot's joint.
        assert_eq!(inf.vertex(1).unwrap().0[0], 3);
        assert_eq!(inf.vertex(1).unwrap().1[0], 1.0);
        // Out-of-range joints with zero weight are unused slots.
        assert_eq!(inf.vertex(2).unwrap().0, &[1, 0, 0, 0]);
        assert!(inf.weights().iter().all(|w| w.is_finite()));
    }

    #[test]
    fn bad_influences_are_errors() {
        let negative = raw(vec![0, 1, 0, 0], vec![1.2, -0.2, 0.0, 0.0]);
        assert!(Influences::from_raw(&negative, 2).is_err());
        let out_of_range = raw(vec![0, 5, 0, 0], vec![0.5, 0.5, 0.0, 0.0]);
        let e = Influences::from_raw(&out_of_range, 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("joint 5"), "{e}");
        let nan = raw(vec![0, 1, 0, 0], vec![f32::NAN, 0.5, 0.0, 0.0]);
        assert!(Influences::from_raw(&nan, 2).is_err());
        let ragged = raw(vec![0, 1, 0], vec![1.0, 0.0, 0.0]);
        assert!(Influences::from_raw(&ragged, 2).is_err());
    }

    #[test]
    fn sparse_weights_keep_the_largest() {
        let w = SkinWeights::from_dense(1, 5, &[0.1, 0.4, 0.05, 0.3, 0.15]).unwrap();
        let all = Influences::from_sparse(&w, 5).unwrap();
        assert_eq!(all.vertex(0).unwrap().0, &[1, 3, 4, 0, 2]);
        let two = Influences::from_sparse(&w, 2).unwrap();
        let (j, ws) = two.vertex(0).unwrap();
        assert_eq!(j, &[1, 3]);
        assert!((ws[0] - 0.4 / 0.7).abs() < 1e-6 && (ws[1] - 0.3 / 0.7).abs() < 1e-6);
    }
}
