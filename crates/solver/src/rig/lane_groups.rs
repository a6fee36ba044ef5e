//! Vertices regrouped so that eight at a time share every joint: the layout of the SIMD
//! skinning kernels.
//!
//! Per-vertex skinning reads every influence's bone transform again for every vertex:
//! with `k` influences that is `k` palette entries (48-64 bytes each) per vertex, and the
//! blend is bound by those loads, not by arithmetic. But a character has few distinct
//! influence sets (CesiumMan: 54 over 3273 vertices): vertices that share a set can be
//! skinned eight at a time, one vertex per SIMD lane, with each bone's matrix entries (or
//! dual quaternion components) broadcast once for the eight of them:
//! `x'_lane = sum_s w_{s,lane} T_{j_s} x_lane`, where every slot `s` of a group has one
//! joint `j_s` and eight weights.
//!
//! The groups are built once, with the [`super::Influences`] they come from:
//!
//! - Vertices are taken in chunks of [`CHUNK`] (the parallel task of the skinning
//!   loops), so that each task writes its own contiguous range of the output.
//! - Inside a chunk, each vertex's key is its joints of positive weight in increasing
//!   order, a joint that appears twice being merged into one slot with the sum of the
//!   weights; the first is the dual quaternion hemisphere pivot (see
//!   [`super::skinning`]). Vertices with equal keys are grouped in order, eight to a group;
//!   the last group of a key has padding lanes with weight 0 that repeat its last vertex
//!   and are never written.
//! - Zero-weight slots are dropped, so a vertex bound to one bone costs one slot whatever
//!   the width of the influences.
//!
//! The result of a group is the per-vertex formula with the same weights in another
//! order of summation (equal up to f32 rounding).
//!
//! How full the groups are depends on the mesh. CesiumMan's 3273 vertices make 432
//! groups, 95% of their lanes used, 2.34 slots per vertex for its 4-slot influences;
//! RiggedFigure's 370 make 65 groups, 71% used. The worst case is a mesh whose every
//! vertex has joints of its own: one lane per group, eight times the arithmetic of full
//! groups.

/// SIMD lanes per group (256-bit registers of f32).
pub(crate) const LANES: usize = 8;

/// Vertices per parallel task of the skinning loops; groups never span two chunks.
pub(crate) const CHUNK: usize = 4096;

// Chunk-local vertices are `u16`.
const _: () = assert!(CHUNK <= u16::MAX as usize + 1);

/// Eight vertices of one chunk that share their joints.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct LaneGroup {
    /// The group's slots: `LaneGroups::joints[first_slot..first_slot + slots]`.
    pub first_slot: u32,
    /// Number of slots.
    pub slots: u32,
    /// Chunk-local vertex of each lane, increasing; padding lanes repeat the last one.
    pub vertices: [u16; LANES],
    /// Lanes that hold a vertex (1 to 8); the rest are padding.
    pub lanes: u8,
    /// Whether the eight lanes are eight consecutive vertices.
    pub contiguous: bool,
    /// Whether this group and the next have the same joints and are sixteen consecutive
    /// vertices, so that a 512-bit kernel can skin both at once (the next group is then
    /// never the first of a pair).
    pub pairs_with_next: bool,
}

impl LaneGroup {
    /// The largest chunk-local vertex of the group (its last lane).
    #[inline]
    pub fn last_vertex(&self) -> usize {
        usize::from(self.vertices[LANES - 1])
    }
}

/// The groups of every chunk (see the module documentation).
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct LaneGroups {
    /// Chunk `c`'s groups are `groups[chunks[c]..chunks[c + 1]]`.
    chunks: Vec<u32>,
    groups: Vec<LaneGroup>,
    /// Joint of each slot.
    joints: Vec<u32>,
    /// Weights of each slot, one per lane (0 on padding lanes).
    weights: Vec<[f32; LANES]>,
}

/// The groups, joints and weights of one chunk.
#[derive(Clone, Copy)]
pub(crate) struct ChunkGroups<'a> {
    pub groups: &'a [LaneGroup],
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

/// A vertex's key: its positive-weight joints in increasing order, a repeated joint
/// merged, each with its weight; a vertex without positive weights keeps its first slot
/// (weight 0).
fn vertex_key(joints: &[u32], weights: &[f32], key: &mut Vec<(u32, f32)>) {
    key.clear();
    key.extend(
        joints
            .iter()
            .zip(weights)
            .filter(|&(_, &w)| w > 0.0)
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
            ..LaneGroups::default()
        };
        // Per chunk: every vertex's key, flattened, and the vertices sorted by key.
        let mut keys: Vec<(u32, f32)> = Vec::new();
        let mut key_range: Vec<(usize, usize)> = Vec::new();
        let mut order: Vec<u16> = Vec::new();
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
            let joints_of = |local: u16| {
                let (start, len) = key_range[usize::from(local)];
                keys[start..start + len].iter().map(|&(j, _)| j)
            };
            order.clear();
            // Below CHUNK, so a u16 (asserted with CHUNK).
            order.extend((0..count).map(|v| v as u16));
            // Stable: vertices of one key stay in increasing order.
            order.sort_by(|&a, &b| joints_of(a).cmp(joints_of(b)));
            let mut start = 0;
            while start < order.len() {
                let mut end = start + 1;
                while end < order.len() && joints_of(order[end]).eq(joints_of(order[start])) {
                    end += 1;
                }
                let first_group = out.groups.len();
                for members in order[start..end].chunks(LANES) {
                    out.push_group(members, &keys, &key_range);
                }
                out.pair_groups(first_group);
                start = end;
            }
            out.chunks.push(out.groups.len() as u32);
        }
        out
    }

    /// Appends one group of 1 to 8 vertices that share their key.
    fn push_group(&mut self, members: &[u16], keys: &[(u32, f32)], key_range: &[(usize, usize)]) {
        let last = members[members.len() - 1];
        let mut vertices = [last; LANES];
        vertices[..members.len()].copy_from_slice(members);
        let (start, slots) = key_range[usize::from(members[0])];
        let first_slot = self.joints.len() as u32;
        for s in 0..slots {
            self.joints.push(keys[start + s].0);
            let mut lanes = [0.0f32; LANES];
            for (lane, &v) in members.iter().enumerate() {
                lanes[lane] = keys[key_range[usize::from(v)].0 + s].1;
            }
            self.weights.push(lanes);
        }
        let contiguous = members.len() == LANES
            && members
                .windows(2)
                .all(|pair| pair[1] == pair[0].wrapping_add(1));
        self.groups.push(LaneGroup {
            first_slot,
            slots: slots as u32,
            vertices,
            lanes: members.len() as u8,
            contiguous,
            pairs_with_next: false,
        });
    }

    /// Pairs the groups from `first` on (all of one key), greedily from the first.
    fn pair_groups(&mut self, first: usize) {
        let mut g = first;
        while g + 1 < self.groups.len() {
            let (a, b) = (&self.groups[g], &self.groups[g + 1]);
            let adjacent = b.vertices[0] == a.vertices[LANES - 1].wrapping_add(1);
            if a.contiguous && b.contiguous && adjacent {
                self.groups[g].pairs_with_next = true;
                g += 2;
            } else {
                g += 1;
            }
        }
    }

    /// The groups of chunk `c` (vertices `c * CHUNK..`), empty past the last chunk.
    pub(crate) fn chunk(&self, c: usize) -> ChunkGroups<'_> {
        let groups = match (self.chunks.get(c), self.chunks.get(c + 1)) {
            (Some(&a), Some(&b)) => &self.groups[a as usize..b as usize],
            _ => &[],
        };
        ChunkGroups {
            groups,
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

    /// Every vertex sits in exactly one real lane, with its merged positive weights on
    /// the joints of its group's slots; padding lanes weigh nothing.
    #[test]
    fn every_vertex_keeps_its_weights_in_one_lane() {
        let width = 3;
        let n = CHUNK + 1000;
        let mut joints = Vec::new();
        let mut weights = Vec::new();
        for v in 0..n {
            // The first half in runs of one set (full, consecutive groups), the second a
            // few sets in turn, in another slot order now and then, with a repeated joint
            // and zero-weight slots.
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
        for c in 0..n.div_ceil(CHUNK) {
            let chunk = groups.chunk(c);
            for g in chunk.groups {
                let (gj, gw) = chunk.slots(g);
                assert!(g.lanes >= 1 && usize::from(g.lanes) <= LANES);
                assert!(g.vertices.windows(2).all(|p| p[0] <= p[1]));
                let consecutive = (1..LANES).all(|l| g.vertices[l] == g.vertices[0] + l as u16);
                assert_eq!(g.contiguous, usize::from(g.lanes) == LANES && consecutive);
                for lane in 0..LANES {
                    let local = usize::from(g.vertices[lane]);
                    if lane >= usize::from(g.lanes) {
                        assert!(gw.iter().all(|w| w[lane] == 0.0));
                        continue;
                    }
                    let v = c * CHUNK + local;
                    seen[v] += 1;
                    // The vertex's own merged weights.
                    let mut expected = std::collections::BTreeMap::new();
                    for s in 0..width {
                        let w = weights[v * width + s];
                        if w > 0.0 {
                            *expected.entry(joints[v * width + s]).or_insert(0.0f32) += w;
                        }
                    }
                    assert!(gj.windows(2).all(|p| p[0] < p[1]), "increasing joints");
                    assert_eq!(gj.len(), expected.len());
                    for (s, &j) in gj.iter().enumerate() {
                        assert!((gw[s][lane] - expected[&j]).abs() < 1e-7, "vertex {v}");
                    }
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1));
        // Pairs: same joints, sixteen consecutive vertices, never overlapping.
        let mut pairs = 0;
        for c in 0..n.div_ceil(CHUNK) {
            let chunk = groups.chunk(c);
            for (i, g) in chunk.groups.iter().enumerate() {
                if !g.pairs_with_next {
                    continue;
                }
                pairs += 1;
                let next = &chunk.groups[i + 1];
                assert!(!next.pairs_with_next);
                assert_eq!(chunk.slots(g).0, chunk.slots(next).0);
                assert_eq!(next.first_slot, g.first_slot + g.slots);
                let lanes: Vec<u16> = g.vertices.iter().chain(&next.vertices).copied().collect();
                assert!(lanes.windows(2).all(|p| p[1] == p[0] + 1));
            }
        }
        assert!(pairs > 0);
        // Few sets: nearly full groups.
        assert!(
            groups.len() < n / 4,
            "{} groups for {n} vertices",
            groups.len()
        );
        assert!(groups.chunk(n.div_ceil(CHUNK)).groups.is_empty());
    }

    #[test]
    fn empty_influences_have_no_groups() {
        let groups = LaneGroups::new(4, &[], &[]);
        assert_eq!(groups.len(), 0);
        assert!(groups.chunk(0).groups.is_empty());
    }
}
