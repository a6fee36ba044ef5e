"""libigl's bounded biharmonic weights on a tet mesh and TGF skeleton, timed.

Usage: timing.py MESH TGF [MAX_ITER] [REPEATS]. Prints the time of boundary_conditions +
bbw (the active set run to convergence: MAX_ITER, default 1000, thresholds 1e-14), the
best of REPEATS runs (default 1), and the weights' range.
"""

import os
import sys
import time

import importlib.metadata

import igl  # noqa: F401
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import libigl_bbw, read_tet_mesh, read_tgf  # noqa: E402

VERSION = importlib.metadata.version("libigl")


def main():
    mesh, tgf = sys.argv[1], sys.argv[2]
    max_iter = int(sys.argv[3]) if len(sys.argv) > 3 else 1000
    repeats = int(sys.argv[4]) if len(sys.argv) > 4 else 1
    V, T = read_tet_mesh(mesh)
    C, BE, P = read_tgf(tgf)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        b, bc, W = libigl_bbw(V, T, C, BE, P, max_iter=max_iter)
        best = min(best, time.perf_counter() - start)
    print(
        f"libigl {VERSION} bbw: {len(V)} vertices, {len(T)} tets, {W.shape[1]} handles, "
        f"max_iter {max_iter}: {best:.2f} s (best of {repeats}); weights in "
        f"[{W.min():.3e}, {W.max():.3e}]"
    )
    out = os.environ.get("BBW_TIMING_WEIGHTS")
    if out:
        np.savetxt(out, W)


if __name__ == "__main__":
    main()
