//! Runs of vertices that share every joint, eight at a time: the layout of the SIMD
//! skinning kernels.
//!
//! Per-vertex skinning reads every influence's bone transform again for every vertex:
//! with `k` influences that is `k` palette entries (48-64 bytes each) per vertex, and the
//! blend is bound by those loads, not by arithmetic. Eight consecutive vertices with the
//! same joints can be skinned at once instead, one vertex per SIMD lane, with each bone's
//! matrix entries (or dual quaternion components) broadcast once for the eight:
//! `x'_lane = sum_s w_{s,lane} T_{j_s} x_lane`, where every slot `s` of a group has one
//! joint `j_s` and eight weights.
//!
//! The groups are built once, with the [`super::Influences`] they come from:
//!
//! - Vertices are taken in chunks of [`CHUNK`] (the parallel task of the skinning
//!   loops), so that each task writes its own contiguous range of the output.
//! - Each vertex's key is its joints of positive weight in increasing order, a joint that
//!   appears twice being merged into one slot with the sum of the weights; the first is
//!   the dual quaternion hemisphere pivot (see [`super::skinning`]). Zero-weight slots
//!   drop out, so a vertex bound to one bone costs one slot whatever the width.
//! - A run of consecutive vertices with equal keys gives whole groups of eight; what is
//!   left of the run (and every run shorter than eight) is skinned one vertex at a time
//!   by the per-vertex kernels. Groups are never gathered from scattered vertices: on a
//!   real mesh, gathering and scattering points made grouped skinning slower than
//!   per-vertex skinning.
//!
//! The result of a group is the per-vertex formula with the same weights in another
//! order of summation (equal up to f32 rounding). How many vertices fall in groups
//! depends on the mesh's vertex order: all but the ends of the runs on meshes whose
//! vertices come in blocks per bone set; on CesiumMan, whose vertex order follows its
//! triangles, 1072 of 3273 (the other 2201, in 64 ranges, are skinned one at a time).

/// SIMD lanes per group (256-bit registers of f32).
pub(crate) const LANES: usize = 8;

/// Vertices per parallel task of the skinning loops; groups never span two chunks.
pub(crate) const CHUNK: usize = 4096;

// Chunk-local vertices are `u16`.
const _: () = assert!(CHUNK <= u16::MAX as usize + 1);

/// Eight consecutive vertices of one chunk that share their joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct LaneGroup {
    /// The group's slots: `LaneGroups::joints[first_slot..first_slot + slots]`.
    pub first_slot: u32,
    /// Number of slots.
    pub slots: u32,
    /// Chunk-local first vertex; the lanes are `first_vertex..first_vertex + 8`.
    pub first_vertex: u16,
    /// Whether the next group has the same joints and starts where this one ends, so
    /// that a 512-bit kernel can skin both at once (the next group is then never the
    /// first of a pair).
    pub pairs_with_next: bool,
}

impl LaneGroup {
    /// The group's chunk-local vertices.
    #[inline]
    pub fn vertices(&self) -> std::ops::Range<usize> {
        let first = usize::from(self.first_vertex);
        first..first + LANES
    }
}

/// The groups of every chunk (see the module documentation).
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct LaneGroups {
    /// Chunk `c`'s groups are `groups[chunks[c]..chunks[c + 1]]`.
    chunks: Vec<u32>,
    groups: Vec<LaneGroup>,
    /// Chunk `c`'s vertices outside groups are the chunk-local ranges
    /// `singles[single_chunks[c]..single_chunks[c + 1]]`.
    single_chunks: Vec<u32>,
    singles: Vec<(u16, u16)>,
    /// Joint of each slot.
    joints: Vec<u32>,
    /// Weights of each slot, one per lane (0 on padding lanes).
    weights: Vec<[f32; LANES]>,
}

/// The groups, joints and weights of one chunk, and its vertices outside groups.
#[derive(Clone, Copy)]
pub(crate) struct ChunkGroups<'a> {
    pub groups: &'a [LaneGroup],
    /// Chunk-local ranges of the vertices skinned one at a time.
    pub singles: &'a [(u16, u16)],
    pub joints: &'a [u32],
    pub weights: &'a [[f32; LANES]],
}

impl<'a> ChunkGroups<'a> {
    /// The joints and weights of `group`'s slots.
    #[inline]
    pub fn slots(&self, group: &LaneGroup) -> (&'a [u32], &'a [[f32; LANES]]) {
        let range = group.first_slot as usize..(group.first_slot + group.slots) as usize;
        (&self.joints[range.clone()], &self.weights[range])
    }
}

/// A vertex's key: its non-zero-weight joints in increasing order, a repeated joint
/// merged, each with its weight; a vertex without non-zero weights keeps its first slot
/// (weight 0). Negative weights (bounded biharmonic weights have them) count as any
/// other.
fn vertex_key(joints: &[u32], weights: &[f32], key: &mut Vec<(u32, f32)>) {
    key.clear();
    key.extend(
        joints
            .iter()
            .zip(weights)
            .filter(|&(_, &w)| w != 0.0)
            .map(|(&j, &w)| (j, w)),
    );
    if key.is_empty() {
        if let (Some(&j), Some(&w)) = (joints.first(), weights.first()) {
            key.push((j, w));
        }
        return;
    }
    key.sort_by_key(|&(j, _)| j);
    let mut kept = 1;
    for i in 1..key.len() {
        let (j, w) = key[i];
        if key[kept - 1].0 == j {
            key[kept - 1].1 += w;
        } else {
            key[kept] = (j, w);
            kept += 1;
        }
    }
    key.truncate(kept);
}

impl LaneGroups {
    /// Groups `width`-slot influences (`joints[width * v..]`, `weights[width * v..]`).
    pub(crate) fn new(width: usize, joints: &[u32], weights: &[f32]) -> Self {
        let n = joints.len().checked_div(width).unwrap_or(0);
        let mut out = LaneGroups {
            chunks: vec![0],
            single_chunks: vec![0],
            ..LaneGroups::default()
        };
        // Per chunk: every vertex's key, flattened.
        let mut keys: Vec<(u32, f32)> = Vec::new();
        let mut key_range: Vec<(usize, usize)> = Vec::new();
        let mut key = Vec::new();
        for first in (0..n).step_by(CHUNK) {
            let count = CHUNK.min(n - first);
            keys.clear();
            key_range.clear();
            for v in first..first + count {
                let range = v * width..(v + 1) * width;
                vertex_key(&joints[range.clone()], &weights[range], &mut key);
                key_range.push((keys.len(), key.len()));
                keys.extend_from_slice(&key);
            }
            let joints_of = |local: usize| {
                let (start, len) = key_range[local];
                keys[start..start + len].iter().map(|&(j, _)| j)
            };
            // Runs of consecutive vertices with equal keys: whole groups of eight, the
            // rest of the run one at a time.
            let mut start = 0;
            while start < count {
                let mut end = start + 1;
                while end < count && joints_of(end).eq(joints_of(start)) {
                    end += 1;
                }
                let grouped = (end - start) / LANES * LANES;
                let first_group = out.groups.len();
                for g in (start..start + grouped).step_by(LANES) {
                    out.push_group(g, &keys, &key_range);
                }
                for pair in out.groups[first_group..].chunks_exact_mut(2) {
                    pair[0].pairs_with_next = true;
                }
                if grouped < end - start {
                    out.push_singles(start + grouped, end);
                }
                start = end;
            }
            out.chunks.push(out.groups.len() as u32);
            out.single_chunks.push(out.singles.len() as u32);
        }
        out
    }

    /// Appends the group of the eight chunk-local vertices from `first` (equal keys).
    fn push_group(&mut self, first: usize, keys: &[(u32, f32)], key_range: &[(usize, usize)]) {
        let (start, slots) = key_range[first];
        let first_slot = self.joints.len() as u32;
        for s in 0..slots {
            self.joints.push(keys[start + s].0);
            let lanes: [f32; LANES] =
                std::array::from_fn(|lane| keys[key_range[first + lane].0 + s].1);
            self.weights.push(lanes);
        }
        self.groups.push(LaneGroup {
            first_slot,
            slots: slots as u32,
            // Below CHUNK, so a u16 (asserted with CHUNK).
            first_vertex: first as u16,
            pairs_with_next: false,
        });
    }

    /// Appends the chunk-local vertices `start..end` to the ones skinned one at a time,
    /// joining the previous range where they meet.
    fn push_singles(&mut self, start: usize, end: usize) {
        let (start, end) = (start as u16, end.min(CHUNK) as u16);
        let in_this_chunk = self.singles.len() > *self.single_chunks.last().unwrap_or(&0) as usize;
        match self.singles.last_mut() {
            Some(last) if in_this_chunk && last.1 == start => last.1 = end,
            _ => self.singles.push((start, end)),
        }
    }

    /// The groups of chunk `c` (vertices `c * CHUNK..`), empty past the last chunk.
    pub(crate) fn chunk(&self, c: usize) -> ChunkGroups<'_> {
        let groups = match (self.chunks.get(c), self.chunks.get(c + 1)) {
            (Some(&a), Some(&b)) => &self.groups[a as usize..b as usize],
            _ => &[],
        };
        let singles = match (self.single_chunks.get(c), self.single_chunks.get(c + 1)) {
            (Some(&a), Some(&b)) => &self.singles[a as usize..b as usize],
            _ => &[],
        };
        ChunkGroups {
            groups,
            singles,
            joints: &self.joints,
            weights: &self.weights,
        }
    }

    /// Number of groups.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.groups.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Chunk-local `joint -> merged weight` of vertex `v` (its key).
    fn expected_key(width: usize, joints: &[u32], weights: &[f32], v: usize) -> Vec<(u32, f32)> {
        let mut key = Vec::new();
        let range = v * width..(v + 1) * width;
        vertex_key(&joints[range.clone()], &weights[range], &mut key);
        key
    }

    /// Every vertex is in exactly one group lane or one range of single vertices; a
    /// group's eight vertices share its joints and keep their merged weights; pairs are
    /// two groups in a row with the same joints.
    #[test]
    fn every_vertex_is_grouped_once_with_its_weights() {
        let width = 3;
        let n = CHUNK + 1000;
        let mut joints = Vec::new();
        let mut weights = Vec::new();
        for v in 0..n {
            // The first half in runs of one set (groups and pairs of them), the second
            // a few sets in turn, in another slot order now and then, with a repeated
            // joint and zero-weight slots.
            let a = (v / 300 % 5) as u32;
            let b = (v / 200 % 3) as u32 + 5;
            let pattern = if v < n / 2 { 0 } else { v % 4 };
            let js = match pattern {
                0 => [a, b, 9],
                1 => [a, 9, b],
                2 => [a, b, b],
                _ => [a, a, 7],
            };
            let ws = match pattern {
                0 | 1 => [0.5, 0.3, 0.2],
                2 => [0.6, 0.2, 0.2],
                _ => [0.7, 0.3, 0.0],
            };
            joints.extend_from_slice(&js);
            weights.extend_from_slice(&ws);
        }
        let groups = LaneGroups::new(width, &joints, &weights);
        let mut seen = vec![0usize; n];
        let (mut grouped, mut pairs) = (0, 0);
        for c in 0..n.div_ceil(CHUNK) {
            let chunk = groups.chunk(c);
            for (i, g) in chunk.groups.iter().enumerate() {
                let (gj, gw) = chunk.slots(g);
                for (lane, local) in g.vertices().enumerate() {
                    let v = c * CHUNK + local;
                    seen[v] += 1;
                    grouped += 1;
                    let key = expected_key(width, &joints, &weights, v);
                    assert_eq!(gj.len(), key.len(), "vertex {v}");
                    for (s, &(j, w)) in key.iter().enumerate() {
                        assert_eq!(gj[s], j, "vertex {v}");
                        assert!((gw[s][lane] - w).abs() < 1e-7, "vertex {v}");
                    }
                }
                if g.pairs_with_next {
                    pairs += 1;
                    let next = &chunk.groups[i + 1];
                    assert!(!next.pairs_with_next);
                    assert_eq!(chunk.slots(g).0, chunk.slots(next).0);
                    assert_eq!(next.vertices().start, g.vertices().end);
                }
            }
            for &(start, end) in chunk.singles {
                assert!(start < end && usize::from(end) <= CHUNK);
                for local in usize::from(start)..usize::from(end) {
                    seen[c * CHUNK + local] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        // The runs of the first half are nearly all grouped, and paired.
        assert!(grouped > n / 2 - 200, "{grouped} of {n} vertices in groups");
        assert!(pairs > 0);
        assert!(groups.chunk(n.div_ceil(CHUNK)).groups.is_empty());
    }

    #[test]
    fn empty_influences_have_no_groups() {
        let groups = LaneGroups::new(4, &[], &[]);
        assert_eq!(groups.len(), 0);
        assert!(groups.chunk(0).groups.is_empty());
        assert!(groups.chunk(0).singles.is_empty());
    }
}
