"""Readers shared by the reference and timing scripts: a MEDIT tet mesh (as libigl reads
it) and a TGF skeleton (joints, then bones; a joint of no bone is a point handle)."""

import numpy as np
import igl


def read_tet_mesh(path):
    """Vertices (#V x 3, float64) and tets (#T x 4, 0-based int64) of a MEDIT .mesh."""
    V, T, _F = igl.readMESH(path)
    return np.asarray(V, dtype=np.float64), np.asarray(T, dtype=np.int64)


def read_tgf(path):
    """Joint positions (#C x 3), bones (#BE x 2, 0-based) and point handles (joints of no
    bone, 0-based), from a TGF file: joint lines, '#', bone lines, '#'."""
    joints, bones, section = [], [], 0
    with open(path) as f:
        for line in f:
            words = line.split()
            if not words:
                continue
            if words[0] == "#":
                section += 1
                continue
            if section == 0:
                joints.append([float(w) for w in words[1:4]])
            elif section == 1:
                bones.append([int(words[0]) - 1, int(words[1]) - 1])
    used = {j for b in bones for j in b}
    points = [j for j in range(len(joints)) if j not in used]
    return (
        np.array(joints, dtype=np.float64),
        np.array(bones, dtype=np.int64).reshape(-1, 2),
        np.array(points, dtype=np.int64),
    )


def libigl_bbw(V, T, C, BE, P, max_iter):
    """libigl's boundary conditions and BBW, with the columns reordered to Sinew's order
    (bones first, then point handles; libigl orders them points first)."""
    b, bc = igl.boundary_conditions(V, T, C, P, BE)
    W = igl.bbw(
        V,
        T,
        b,
        bc,
        partition_unity=False,
        max_iter=max_iter,
        inactive_threshold=1e-14,
        constraint_threshold=1e-14,
        solution_diff_threshold=1e-14,
    )
    order = list(range(len(P), len(P) + len(BE))) + list(range(len(P)))
    return b, bc[:, order], W[:, order]
