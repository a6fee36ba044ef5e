"""Writes gltf_animation_reference.txt: world matrices of glTF nodes at chosen times,
evaluated directly from the accessor data by the glTF 2.0 specification's definitions,
with the Python standard library only (json, struct, base64, math).

    python3 gltf_animation_reference.py $SINEW_TESTDATA/assets/gltf > gltf_animation_reference.txt

Logic, written from the specification (glTF 2.0, sections 3.5 "Nodes and hierarchy",
3.7 "Skins", 3.11 "Animations", Appendix C "Interpolation"), independently of the Rust
reader:

- accessors: element i starts at bufferView.byteOffset + accessor.byteOffset
  + i * (byteStride or element size) in its buffer (GLB BIN chunk, or a file next to
  the .gltf); float components as stored, normalised integers as c / (2^bits - 1)
  (signed: max(c / (2^(bits-1) - 1), -1)).
- node local matrix: `matrix` (column-major) if given, else T * R * S.
- sampling at time t with keys t_0 < ... < t_{n-1}: before t_0 the first value, after
  t_{n-1} the last; otherwise k with t_k <= t < t_{k+1}, t_d = t_{k+1} - t_k,
  u = (t - t_k) / t_d, and
    STEP: v_k;
    LINEAR: (1 - u) v_k + u v_{k+1}; rotations by the spec's slerp,
      a = acos(|d|), s = d / |d| (d = v_k . v_{k+1}),
      v = sin(a (1 - u)) / sin(a) v_k + s sin(a u) / sin(a) v_{k+1};
    CUBICSPLINE, keys stored as (a_k, v_k, b_k):
      p = (2u^3 - 3u^2 + 1) v_k + t_d (u^3 - 2u^2 + u) b_k
        + (-2u^3 + 3u^2) v_{k+1} + t_d (u^3 - u^2) a_{k+1},
      rotations normalised.
- world matrix: W = W_parent * L from every parentless node down (all nodes, whether or
  not a scene lists them).

Output lines: `file animation time node m0 ... m15` (column-major world matrix, double
precision evaluation printed to 9 significant digits). The nodes are the first skin's
joints (in skin order) when the file has a skin, else every node. Times: the first,
second, a middle and the last key time of the animation, points 1/3 and 1/2 of the way
between keys, and times before the first key (when it is after 0) and after the last (clamping); each rounded to f32 as a reader's
clock would be. Files without animations give their rest pose with animation -1.
"""

import base64
import json
import math
import os
import struct
import sys

FILES = [
    "RiggedSimple.glb",
    "RiggedFigure.glb",
    "CesiumMan.glb",
] + [f"asset-generator/Animation_Node/Animation_Node_0{i}.gltf" for i in range(6)] + [
    f"asset-generator/Animation_Skin/Animation_Skin_0{i}.gltf" for i in range(10)
]

COMPONENT = {5120: ("b", 1), 5121: ("B", 1), 5122: ("h", 2), 5123: ("H", 2), 5125: ("I", 4), 5126: ("f", 4)}
SIZE = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def load(path):
    data = open(path, "rb").read()
    blob = None
    if data[:4] == b"glTF":
        length = struct.unpack_from("<I", data, 12)[0]
        doc = json.loads(data[20:20 + length])
        offset = 20 + length
        if offset < len(data):
            blen = struct.unpack_from("<I", data, offset)[0]
            blob = data[offset + 8:offset + 8 + blen]
    else:
        doc = json.loads(data)
    buffers = []
    for b in doc.get("buffers", []):
        uri = b.get("uri")
        if uri is None:
            buffers.append(blob)
        elif uri.startswith("data:"):
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            buffers.append(open(os.path.join(os.path.dirname(path), uri), "rb").read())
    return doc, buffers


def accessor(doc, buffers, index):
    acc = doc["accessors"][index]
    assert "sparse" not in acc
    fmt, size = COMPONENT[acc["componentType"]]
    n = SIZE[acc["type"]]
    view = doc["bufferViews"][acc["bufferView"]]
    buf = buffers[view["buffer"]]
    stride = view.get("byteStride") or size * n
    base = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    out = []
    for i in range(acc["count"]):
        elem = []
        for c in range(n):
            v = struct.unpack_from("<" + fmt, buf, base + i * stride + c * size)[0]
            if acc.get("normalized"):
                bits = 8 * size
                if fmt in "bhi":
                    v = max(v / (2 ** (bits - 1) - 1), -1.0)
                else:
                    v = v / (2 ** bits - 1)
            elem.append(float(v))
        out.append(elem)
    return out


def matmul(a, b):
    # Column-major 4x4: m[col * 4 + row].
    return [sum(a[k * 4 + r] * b[c * 4 + k] for k in range(4)) for c in range(4) for r in range(4)]


def trs(t, r, s):
    length = math.sqrt(sum(c * c for c in r))
    x, y, z, w = (c / length for c in r)
    rot = [
        1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w),
        2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
        2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y),
    ]
    m = [0.0] * 16
    for c in range(3):
        for r_ in range(3):
            m[c * 4 + r_] = rot[c * 3 + r_] * s[c]
    m[12], m[13], m[14], m[15] = t[0], t[1], t[2], 1.0
    return m


def sample(times, values, interpolation, path, t):
    n = len(times)
    cubic = interpolation == "CUBICSPLINE"
    value = (lambda k: values[3 * k + 1]) if cubic else (lambda k: values[k])
    if t <= times[0]:
        return value(0)
    if t >= times[-1]:
        return value(n - 1)
    k = max(i for i in range(n) if times[i] <= t)
    td = times[k + 1] - times[k]
    u = (t - times[k]) / td
    v0, v1 = value(k), value(k + 1)
    if interpolation == "STEP":
        return v0
    if interpolation == "LINEAR":
        if path == "rotation":
            d = sum(a * b for a, b in zip(v0, v1))
            a = math.acos(min(abs(d), 1.0))
            if a < 1e-9:
                return v0
            s = 1.0 if d >= 0 else -1.0
            return [math.sin(a * (1 - u)) / math.sin(a) * p + s * math.sin(a * u) / math.sin(a) * q for p, q in zip(v0, v1)]
        return [(1 - u) * p + u * q for p, q in zip(v0, v1)]
    b0 = values[3 * k + 2]
    a1 = values[3 * (k + 1)]
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    p = [h00 * p0 + td * h10 * m0 + h01 * p1 + td * h11 * m1 for p0, m0, p1, m1 in zip(v0, b0, v1, a1)]
    if path == "rotation":
        length = math.sqrt(sum(c * c for c in p))
        p = [c / length for c in p]
    return p


def world_matrices(doc, buffers, animation, t):
    nodes = doc.get("nodes", [])
    trs_parts = []
    for node in nodes:
        trs_parts.append({
            "translation": list(node.get("translation", [0, 0, 0])),
            "rotation": list(node.get("rotation", [0, 0, 0, 1])),
            "scale": list(node.get("scale", [1, 1, 1])),
        })
    if animation is not None:
        for channel in animation["channels"]:
            sampler = animation["samplers"][channel["sampler"]]
            path = channel["target"]["path"]
            if path == "weights":
                continue
            times = [v[0] for v in accessor(doc, buffers, sampler["input"])]
            values = accessor(doc, buffers, sampler["output"])
            trs_parts[channel["target"]["node"]][path] = sample(
                times, values, sampler.get("interpolation", "LINEAR"), path, t)
    local = []
    for node, parts in zip(nodes, trs_parts):
        if "matrix" in node:
            local.append([float(v) for v in node["matrix"]])
        else:
            local.append(trs(parts["translation"], parts["rotation"], parts["scale"]))
    parent = {}
    for i, node in enumerate(nodes):
        for c in node.get("children", []):
            parent[c] = i
    world = [None] * len(nodes)
    stack = [(i, None) for i in range(len(nodes)) if i not in parent]
    while stack:
        i, p = stack.pop()
        world[i] = local[i] if p is None else matmul(world[p], local[i])
        for c in nodes[i].get("children", []):
            stack.append((c, i))
    return world


def chosen_times(doc, buffers, animation):
    keys = sorted({v[0] for s in animation["samplers"] for v in accessor(doc, buffers, s["input"])})
    n = len(keys)
    picks = {keys[0], keys[min(1, n - 1)], keys[n // 2], keys[-1], keys[-1] + 0.25}
    if keys[0] > 0:
        picks.add(keys[0] / 2)
    for k in (0, n // 2):
        if k + 1 < n:
            picks.add(keys[k] + (keys[k + 1] - keys[k]) / 3)
            picks.add(keys[k] + (keys[k + 1] - keys[k]) / 2)
    return sorted(f32(t) for t in picks)


def main(folder):
    print("# glTF world matrices from the specification's definitions; see gltf_animation_reference.py.")
    print("# file animation time node m0..m15 (column-major)")
    for name in FILES:
        doc, buffers = load(os.path.join(folder, name))
        skins = doc.get("skins", [])
        nodes = skins[0]["joints"] if skins else list(range(len(doc.get("nodes", []))))
        animations = doc.get("animations", [])
        runs = [(a, anim, chosen_times(doc, buffers, anim)) for a, anim in enumerate(animations)]
        if not runs:
            runs = [(-1, None, [0.0])]
        for a, anim, times in runs:
            for t in times:
                world = world_matrices(doc, buffers, anim, t)
                for node in nodes:
                    m = " ".join(f"{v:.9g}" for v in world[node])
                    print(f"{name} {a} {t:.9g} {node} {m}")


if __name__ == "__main__":
    main(sys.argv[1])
