//! Geometric nested dissection: a fill-reducing elimination order for meshes.
//!
//! Nested dissection (George 1973) eliminates two halves of a graph independently and
//! the separator between them last, recursively. On a mesh the vertex positions give
//! good separators for free: split the vertex set at the median of its longest
//! bounding-box axis, and take as separator the vertices of the lower half that have a
//! neighbour in the upper half. For a surface of n vertices separators have O(sqrt n)
//! vertices, and the Cholesky factor O(n log n) nonzeros, which on large meshes beats
//! minimum-degree orderings (the reason CHOLMOD switches to METIS for large systems).
//! Small subsets are left in the order they come in, which is cheap and local.

use glam::DVec3;
use sinew_geometry::topology::Csr;

/// Subsets at most this large are not split further.
const LEAF: usize = 64;

/// An elimination order (`order[k]` = vertex eliminated at step k) for a matrix whose
/// pattern is the vertex graph `adjacency` of a mesh with the given positions.
pub fn nested_dissection(positions: &[DVec3], adjacency: &Csr) -> Vec<usize> {
    let n = positions.len();
    let mut vertices: Vec<u32> = (0..n as u32).collect();
    // side[v]: 0 = not in the current subset, 1 = lower half, 2 = upper half.
    let mut side = vec![0u8; n];
    let mut order = Vec::with_capacity(n);
    dissect(positions, adjacency, &mut vertices, &mut side, &mut order);
    order
}

fn dissect(
    positions: &[DVec3],
    adjacency: &Csr,
    subset: &mut [u32],
    side: &mut [u8],
    order: &mut Vec<usize>,
) {
    if subset.len() <= LEAF {
        order.extend(subset.iter().map(|&v| v as usize));
        return;
    }
    let (lo, hi) = subset.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), &v| (lo.min(positions[v as usize]), hi.max(positions[v as usize])),
    );
    let extent = hi - lo;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let mid = subset.len() / 2;
    subset.select_nth_unstable_by(mid, |&a, &b| {
        positions[a as usize][axis].total_cmp(&positions[b as usize][axis])
    });
    for &v in &subset[..mid] {
        side[v as usize] = 1;
    }
    for &v in &subset[mid..] {
        side[v as usize] = 2;
    }
    // Separator: lower-half vertices adjacent to the upper half. Move them to the end
    // of the lower half.
    let (lower, upper) = subset.split_at_mut(mid);
    let mut kept = 0;
    for k in 0..lower.len() {
        let v = lower[k] as usize;
        let touches_upper = adjacency.row(v).iter().any(|&u| side[u as usize] == 2);
        if !touches_upper {
            lower.swap(kept, k);
            kept += 1;
        }
    }
    for &v in lower.iter().chain(upper.iter()) {
        side[v as usize] = 0;
    }
    let (interior, separator) = lower.split_at_mut(kept);
    let separator: Vec<u32> = separator.to_vec();
    dissect(positions, adjacency, interior, side, order);
    dissect(positions, adjacency, upper, side, order);
    order.extend(separator.iter().map(|&v| v as usize));
}

#[cfg(test)]
mod tests {
    use super::*;
    use sinew_geometry::{generate, topology};

    #[test]
    fn is_a_permutation() {
        let mesh = generate::icosphere(1.0, 4).unwrap();
        let adjacency = topology::vertex_neighbors(&mesh);
        let mut order = nested_dissection(mesh.positions(), &adjacency);
        assert_eq!(order.len(), mesh.vertex_count());
        order.sort_unstable();
        assert!(order.iter().enumerate().all(|(i, &v)| i == v));
    }
}
