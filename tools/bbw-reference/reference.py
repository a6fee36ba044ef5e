"""libigl's bounded biharmonic weights on the bent arm of examples/23_bbw.rs, written to
tests/data for tests/bbw_reference.rs.

Input: tests/data/bbw_arm.mesh and tests/data/bbw_arm.tgf (written by
`cargo run --release --example 23_bbw -- --write tests/data`). Output:
tests/data/bbw_arm_expected.dmat (#V x #handles weights, DMAT: "cols rows" then the
values column-major, one a line) and tests/data/bbw_arm_bc.txt (libigl's boundary
conditions: one line per boundary vertex, its 0-based index then its values).
The active set runs to convergence: up to 1000 iterations, thresholds 1e-14.
"""

import os
import sys

import importlib.metadata

import igl  # noqa: F401
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import libigl_bbw, read_tet_mesh, read_tgf  # noqa: E402

VERSION = importlib.metadata.version("libigl")


def main():
    data = sys.argv[1] if len(sys.argv) > 1 else "tests/data"
    V, T = read_tet_mesh(os.path.join(data, "bbw_arm.mesh"))
    C, BE, P = read_tgf(os.path.join(data, "bbw_arm.tgf"))
    b, bc, W = libigl_bbw(V, T, C, BE, P, max_iter=1000)
    rows, cols = W.shape
    with open(os.path.join(data, "bbw_arm_expected.dmat"), "w") as f:
        f.write(f"{cols} {rows}\n")
        for j in range(cols):
            for i in range(rows):
                f.write(f"{W[i, j]:.17g}\n")
    with open(os.path.join(data, "bbw_arm_bc.txt"), "w") as f:
        f.write(f"# libigl {VERSION} boundary_conditions: vertex, then one value per handle\n")
        for k in range(len(b)):
            f.write(f"{b[k]} " + " ".join(f"{x:.17g}" for x in bc[k]) + "\n")
    print(
        f"libigl {VERSION}: {rows} vertices, {cols} handles, {len(b)} boundary vertices; "
        f"weights in [{W.min():.3e}, {W.max():.3e}], row sums in "
        f"[{W.sum(axis=1).min():.6f}, {W.sum(axis=1).max():.6f}]"
    )


if __name__ == "__main__":
    main()
