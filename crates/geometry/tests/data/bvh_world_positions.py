"""Writes bvh_world_positions.txt: world joint positions of the shared BVH files, as
computed by the `bvhio` package (an independent BVH evaluator).

Run once, by hand, with bvhio 1.5.4 (and its dependencies PyGLM 2.8.2 and
SpatialTransform 1.3.3) installed in a virtual environment outside the repository:

    python bvh_world_positions.py $SINEW_TESTDATA/assets/bvh > bvh_world_positions.txt

Logic: for each file and each listed frame, `bvhio.readAsHierarchy(path)` builds the joint
hierarchy (End Sites are not joints in bvhio), `root.loadPose(frame)` sets every joint to
that frame, and `joint.PositionWorld` is printed for every joint in HIERARCHY order
(`root.layout()` is depth-first in file order).

bvhio's conventions, checked in its source: position channels replace the OFFSET
components they name; rotation channels are applied intrinsically in the order they are
listed (`Zrotation Xrotation Yrotation` gives R = Rz * Rx * Ry), angles in degrees; no unit
conversion (positions are in the file's units). bvhio evaluates in single precision
(PyGLM vec3/quat are f32), so agreement is expected to about 1e-5 relative.
"""

import os
import sys

import bvhio

FRAMES = {
    "01_01.bvh": [0, 1, 100, 777, 1500, 2751],
    "bvhio_example.bvh": [0, 1],
    "sinusoidal.bvh": [0, 1, 45, 90, 119],
}


def main(folder):
    print("# World joint positions from bvhio 1.5.4; see bvh_world_positions.py.")
    print("# file frame joint x y z")
    for name, frames in FRAMES.items():
        root = bvhio.readAsHierarchy(os.path.join(folder, name))
        joints = [joint for joint, _index, _depth in root.layout()]
        for frame in frames:
            root.loadPose(frame)
            for joint in joints:
                p = joint.PositionWorld
                print(f"{name} {frame} {joint.Name} {p.x:.9g} {p.y:.9g} {p.z:.9g}")


if __name__ == "__main__":
    main(sys.argv[1])
