"""A character stage from plain arrays: what a host (Blender's scene) hands a job.

    /<name>                  Xform, the defaultPrim
        /<mesh>              Mesh (points in the root's space), one per ``MeshArrays``
            /<shape>         BlendShape per shape, sparse (pointIndices: the points it moves)

Shapes are bound through ``skel:blendShapes`` without a Skeleton: the reader takes them as
expressions (read.py), and a sculpt has none. Written atomically (temp file, rename).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from pxr import Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt

from .write import export_layer


@dataclass(kw_only=True)
class MeshArrays:
    """One mesh: its name under the character root, points (n, 3), faces, and {shape: (n, 3) points}."""

    name: str
    points: np.ndarray
    face_counts: np.ndarray
    face_indices: np.ndarray
    shapes: Mapping[str, np.ndarray] = field(default_factory=dict)


def _vec3f(a: np.ndarray) -> Vt.Vec3fArray:
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(a, dtype=np.float32))


def write_character(path: str, name: str, meshes: list[MeshArrays], *, up_axis: str = "Z", meters_per_unit: float = 1.0) -> str:
    """Write the character stage to ``path`` (see the module docstring); returns ``path``."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, up_axis)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    root = UsdGeom.Xform.Define(stage, Sdf.Path.absoluteRootPath.AppendChild(Tf.MakeValidIdentifier(name)))
    stage.SetDefaultPrim(root.GetPrim())
    for m in meshes:
        mesh = UsdGeom.Mesh.Define(stage, root.GetPath().AppendChild(Tf.MakeValidIdentifier(m.name)))
        mesh.CreatePointsAttr(_vec3f(m.points))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(m.face_counts, dtype=np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(m.face_indices, dtype=np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateExtentAttr(UsdGeom.Mesh.ComputeExtent(mesh.GetPointsAttr().Get()))
        names, targets = [], []
        for shape, moved in m.shapes.items():
            off = np.asarray(moved, dtype=np.float64) - m.points
            idx = np.flatnonzero(np.any(off != 0, axis=1))
            if not len(idx):
                continue
            bs = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(Tf.MakeValidIdentifier(shape)))
            bs.CreateOffsetsAttr(_vec3f(off[idx]))
            bs.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(idx.astype(np.int32)))
            names.append(shape)
            targets.append(bs.GetPath())
        if names:
            binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
            binding.CreateBlendShapesAttr(Vt.TokenArray(names))
            binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    tmp = f"{path}.tmp{os.getpid()}{os.path.splitext(path)[1]}"
    try:
        export_layer(stage, tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


@dataclass(kw_only=True)
class InbetweenArrays:
    """One inbetween of a result's blend shape: its name, weight and (n, 3) offsets from the neutral."""

    expression: str
    name: str
    weight: float
    offsets: np.ndarray


def read_inbetweens(path: str) -> Mapping[str, list[InbetweenArrays]]:
    """{mesh name: its blend shapes' inbetweens} of a result stage (the hosts whose importers drop
    them: Blender's), offsets dense over the mesh's points."""
    from .files import open_stage

    stage = open_stage(path)
    out: dict[str, list[InbetweenArrays]] = {}
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        binding = UsdSkel.BindingAPI(prim)
        n = len(UsdGeom.Mesh(prim).GetPointsAttr().Get() or [])
        names = binding.GetBlendShapesAttr().Get() or []
        for name, target in zip(names, binding.GetBlendShapeTargetsRel().GetTargets()):
            bs = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
            idx = bs.GetPointIndicesAttr().Get()
            for ib in bs.GetInbetweens():
                values = np.asarray(ib.GetOffsets(), dtype=np.float64)
                dense = np.zeros((n, 3))
                if idx:
                    dense[np.asarray(idx, dtype=np.int64)] = values
                else:
                    dense[:] = values
                out.setdefault(prim.GetName(), []).append(
                    InbetweenArrays(expression=str(name), name=ib.GetAttr().GetBaseName(), weight=float(ib.GetWeight()), offsets=dense)
                )
    return out
