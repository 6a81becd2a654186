"""Skinned versions of the sample training characters: sample_stages/skinned/<Name>.usdc.

    python sample_stages/build_skinned.py

Each file references the plain sample character (``../<Name>.usdc``) and adds a
UsdSkel Skeleton ``Rig`` with five joints, ``Neck`` > ``Head`` > ``Jaw``,
``LeftEye``, ``RightEye``, and skin weights on its Face (two influences per
point), all placed by rules on the character's own geometry, so every
character's rig fits its own head:

- the mouth and eye holes are the mesh's boundary loops (the ICT face region
  has four: the outer rim, the mouth, two eyes);
- ``Eye`` joints: each eye hole's centroid, 10% of the head's depth behind it;
- ``Jaw``: 35% of the way from the mouth up to the eyes, 80% of the depth behind the mouth;
- ``Head``: halfway between mouth and eyes, 55% of the depth behind the mouth;
- ``Neck``: centred, 20% of the height above the lowest point, mid-depth;
- skin: the jaw drives the front of the face below the mouth (fading in over
  8% of the height below the mouth, and out toward the neck), the neck the
  lowest 15%, the head the rest.

Joint orientations are the identity (bind = a translation), as many face rigs
export them. ``bad/skeleton_mismatch.usda`` renames one joint (a test asset).
"""

from __future__ import annotations

import os
import sys
from collections import Counter

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

HERE = os.path.dirname(os.path.abspath(__file__))
CHARACTERS = ("Ada", "Bram", "Cleo", "Dov", "Esme")
JOINTS = ("Neck", "Neck/Head", "Neck/Head/Jaw", "Neck/Head/LeftEye", "Neck/Head/RightEye")


def boundary_loops(counts, indices, n):
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    edges = Counter()
    start = 0
    for c in counts:
        f = indices[start : start + c]
        start += c
        for i in range(c):
            edges[tuple(sorted((int(f[i]), int(f[(i + 1) % c]))))] += 1
    bd = np.array([e for e, k in edges.items() if k == 1])
    g = sp.coo_matrix((np.ones(len(bd)), (bd[:, 0], bd[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    verts = np.unique(bd.ravel())
    loops = [verts[lab[verts] == lb] for lb, _ in Counter(lab[verts]).most_common()]
    return loops  # largest (the rim) first


def rig(points, loops):
    rim, mouth, eye_a, eye_b = loops[:4]
    lo, hi = points.min(axis=0), points.max(axis=0)
    height, depth = hi[1] - lo[1], hi[2] - lo[2]
    m = points[mouth].mean(axis=0)
    eyes = sorted((points[eye_a].mean(axis=0), points[eye_b].mean(axis=0)), key=lambda p: -p[0])  # +x is the character's left
    eye_y = 0.5 * (eyes[0][1] + eyes[1][1])
    pos = {
        "Neck": np.array([m[0], lo[1] + 0.2 * height, lo[2] + 0.5 * depth]),
        "Neck/Head": np.array([m[0], 0.5 * (m[1] + eye_y), m[2] - 0.55 * depth]),
        "Neck/Head/Jaw": np.array([m[0], m[1] + 0.35 * (eye_y - m[1]), m[2] - 0.8 * depth]),
        "Neck/Head/LeftEye": eyes[0] - np.array([0, 0, 0.1 * depth]),
        "Neck/Head/RightEye": eyes[1] - np.array([0, 0, 0.1 * depth]),
    }
    y, z = points[:, 1], points[:, 2]
    jaw = np.clip((m[1] - y) / (0.08 * height), 0, 1) * np.clip((y - (lo[1] + 0.15 * height)) / (0.07 * height), 0, 1)
    jaw *= np.clip((z - (pos["Neck/Head/Jaw"][2] + 0.2 * depth)) / (0.2 * depth), 0, 1)
    neck = np.clip((lo[1] + 0.15 * height - y) / (0.1 * height), 0, 1)
    other = np.where(jaw > 0, 2, np.where(neck > 0, 0, 2))
    w_other = np.where(jaw > 0, jaw, neck)
    indices = np.stack([np.ones(len(points), dtype=np.int32), other.astype(np.int32)], axis=1)
    weights = np.stack([1 - w_other, w_other], axis=1).astype(np.float32)
    return pos, indices, weights


def write(name, joints=JOINTS, path=None):
    src = os.path.join(HERE, f"{name}.usdc")
    stage_in = Usd.Stage.Open(src)
    mesh = UsdGeom.Mesh(stage_in.GetPrimAtPath(f"/{name}/Face"))
    points = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
    loops = boundary_loops(np.asarray(mesh.GetFaceVertexCountsAttr().Get()), np.asarray(mesh.GetFaceVertexIndicesAttr().Get()), len(points))
    pos, indices, weights = rig(points, loops)
    path = path or os.path.join(HERE, "skinned", f"{name}.usdc")
    if os.path.exists(path):
        os.unlink(path)
    layer = Sdf.Layer.CreateNew(path)
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(stage_in))
    UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(stage_in))
    root = UsdSkel.Root.Define(stage, f"/{name}")
    root.GetPrim().GetReferences().AddReference(os.path.relpath(src, os.path.dirname(path)), f"/{name}")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, f"/{name}/Rig")
    skel.CreateJointsAttr(Vt.TokenArray(list(joints)))
    bind = [Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(*map(float, pos[j]))) for j in JOINTS]
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray(bind))
    parents = {
        "Neck": None,
        "Neck/Head": "Neck",
        "Neck/Head/Jaw": "Neck/Head",
        "Neck/Head/LeftEye": "Neck/Head",
        "Neck/Head/RightEye": "Neck/Head",
    }
    rest = [Gf.Matrix4d(1.0).SetTranslate(Gf.Vec3d(*map(float, pos[j] - (pos[parents[j]] if parents[j] else 0)))) for j in JOINTS]
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray(rest))
    face = stage.OverridePrim(f"/{name}/Face")
    binding = UsdSkel.BindingAPI.Apply(face)
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(False, 2).Set(Vt.IntArray.FromNumpy(indices.ravel()))
    binding.CreateJointWeightsPrimvar(False, 2).Set(Vt.FloatArray.FromNumpy(weights.ravel()))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    layer.Save()


def main() -> int:
    for name in CHARACTERS:
        write(name)
    bad = list(JOINTS)
    bad[2] = "Neck/Head/jaw"
    write("Bram", joints=bad, path=os.path.join(HERE, "bad", "skeleton_mismatch.usdc"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
