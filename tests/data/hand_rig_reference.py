"""Expected positions for tests/cli_skin_rig_order.rs: libigl 2.5.1 (PyPI `libigl`)
skinning a rig whose TGF lists every bone before its parent and whose weights have
small negatives and row sums off by up to 5e-9, as bounded biharmonic weights from
libigl's active-set solver come out.

The rig is derived from the shared arm (`assets/skin/arm.*`), exactly as the test derives
it (the same floating-point operations, so the inputs are bit-identical):

- joints renumbered in reverse (`j' = 4 - j`) and bones listed in reverse order, so each
  bone comes before its parent;
- weight columns and pose lines permuted to that bone order;
- for vertex v, `delta = 0.004 * ((v * 7919) % 1000) / 1000`: subtracted from its smallest
  weight (first of equals) and added to its largest, then `5e-9 * ((v % 3) - 1)` added
  to the largest.

libigl reads `arm.tgf` with `read_tgf` (its plain edges are the bones), poses the skeleton with `directed_edge_parents` and `forward_kinematics` (which
takes bones in any order), then LBS as `lbs_matrix(V, W) @ T` and DQS by `dqs`.
Output: one line per vertex v with v % 7 == 0: `v lbs_x lbs_y lbs_z dqs_x dqs_y dqs_z`.

Run: python3 tests/data/hand_rig_reference.py SHARED_DIR > tests/data/hand_rig_reference.txt
"""

import sys

import igl
import numpy as np

shared = sys.argv[1]
V, F = igl.read_triangle_mesh(f"{shared}/assets/skin/arm.obj")
C, BE, _, _, _, _ = igl.read_tgf(f"{shared}/assets/skin/arm.tgf")


def read_dmat(path):
    with open(path) as f:
        cols, rows = map(int, f.readline().split())
        values = [float(x) for x in f.read().split()]
    return np.array(values).reshape(cols, rows).T


W = read_dmat(f"{shared}/assets/skin/arm-weights.dmat")
Q = [
    [float(x) for x in line.split()]
    for line in open(f"{shared}/reference/arm_pose_local_rotations_xyzw.txt")
    if line.strip() and not line.startswith("#")
]
nj, nb = C.shape[0], BE.shape[0]

# Children first: reversed joints, reversed bones.
C2 = C[::-1].copy()
BE = BE.astype(np.int64)
BE2 = np.array([[nj - 1 - BE[b][0], nj - 1 - BE[b][1]] for b in range(nb)[::-1]], dtype=np.int64)
W2 = W[:, ::-1].copy()
Q2 = np.array(Q[::-1])
for v in range(W2.shape[0]):
    row = list(W2[v])
    s = row.index(min(row))
    l = row.index(max(row))
    if s == l:
        continue
    delta = 0.004 * ((v * 7919) % 1000) / 1000.0
    W2[v, s] = row[s] - delta
    W2[v, l] = row[l] + delta
    W2[v, l] = W2[v, l] + 5e-9 * ((v % 3) - 1)


def pose(C, BE, Q):
    P = igl.directed_edge_parents(BE)
    vQ, vT = igl.forward_kinematics(C, BE, P, Q, np.zeros((BE.shape[0], 3)))
    return P, np.asarray(vQ), np.asarray(vT)


# T: per bone the transposed 4x3 affine [R^T; t^T].
def rotation(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def skin(W, vQ, vT):
    T = np.vstack([np.vstack([rotation(vQ[b]).T, vT[b][None, :]]) for b in range(nb)])
    W = np.ascontiguousarray(W)
    return igl.lbs_matrix(V, W) @ T, igl.dqs(V, W, np.ascontiguousarray(vQ), np.ascontiguousarray(vT))


# The quaternion convention (x y z w rows) checked on the original rig against the
# shared libigl reference.
_, vQ, vT = pose(C, BE, np.array(Q))
for name, got in zip(["lbs", "dqs"], skin(W, vQ, vT)):
    expected = read_dmat(f"{shared}/reference/arm_pose_{name}.dmat")
    assert np.abs(got - expected).max() < 1e-9, name

P, vQ, vT = pose(C2, BE2, Q2)
assert all(P[b] == -1 or P[b] > b for b in range(nb)), "every bone must precede its parent"
lbs, dqs = skin(W2, vQ, vT)

print(f"# libigl {igl.__version__}: {V.shape[0]} vertices, {nb} bones listed children first")
print(f"# most negative weight {W2.min():.6g}, largest row-sum error {np.abs(W2.sum(1) - 1).max():.3g}")
print("# v lbs_x lbs_y lbs_z dqs_x dqs_y dqs_z")
for v in range(0, V.shape[0], 7):
    a, b = lbs[v], dqs[v]
    print(f"{v} {a[0]:.12e} {a[1]:.12e} {a[2]:.12e} {b[0]:.12e} {b[1]:.12e} {b[2]:.12e}")
