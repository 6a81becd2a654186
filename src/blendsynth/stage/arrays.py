"""A character stage from plain arrays: what a host (Blender's scene) hands a job.

    /<name>                  Xform, the defaultPrim (a SkelRoot when the character is rigged)
        /Skel                Skeleton (``SkeletonArrays``: an armature's bones), when rigged
        /<mesh>              Mesh (points in the root's space), one per ``MeshArrays``
            /<shape>         BlendShape per shape, sparse (pointIndices: the points it moves)

Shapes are bound through ``skel:blendShapes`` (without a Skeleton when unrigged): the reader
takes them as expressions (read.py), and a sculpt has none. A rigged mesh's skin weights
(``MeshArrays.skin``) bind it to the Skeleton. Written atomically (temp file, rename).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt

from . import tokens
from .write import export_layer


@dataclass(kw_only=True)
class MeshArrays:
    """One mesh: its name (or path: ``Head/Head``) under the character root, points (n, 3), faces,
    and {shape: (n, 3) points}."""

    name: str
    points: np.ndarray
    face_counts: np.ndarray
    face_indices: np.ndarray
    shapes: Mapping[str, np.ndarray] = field(default_factory=dict)
    #: (joint indices (n, I), weights (n, I)) into ``SkeletonArrays.joints``; None: not skinned
    skin: tuple[np.ndarray, np.ndarray] | None = None


@dataclass
class SkeletonArrays:
    """A character's rig: joint paths (``Neck/Head``, parents first), bind (J, 4, 4) in the root's
    space and rest (J, 4, 4) relative to the parent joint, both USD row-vector matrices."""

    joints: list[str]
    bind: np.ndarray
    rest: np.ndarray


def _define_skeleton(stage: Usd.Stage, root: Sdf.Path, rig: SkeletonArrays) -> UsdSkel.Skeleton:
    skel = UsdSkel.Skeleton.Define(stage, root.AppendChild(tokens.SKELETON_NAME))
    skel.CreateJointsAttr(Vt.TokenArray(rig.joints))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.asarray(rig.bind, dtype=np.float64)))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray.FromNumpy(np.asarray(rig.rest, dtype=np.float64)))
    return skel


def _bind_skin(mesh: UsdGeom.Mesh, skel: UsdSkel.Skeleton, skin: tuple[np.ndarray, np.ndarray]) -> None:
    indices, weights = (np.asarray(a) for a in skin)
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    size = int(indices.shape[1])
    binding.CreateJointIndicesPrimvar(False, size).Set(Vt.IntArray.FromNumpy(indices.astype(np.int32).ravel()))
    binding.CreateJointWeightsPrimvar(False, size).Set(Vt.FloatArray.FromNumpy(weights.astype(np.float32).ravel()))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))


def _mesh_path(stage: Usd.Stage, root: Sdf.Path, name: str) -> Sdf.Path:
    """Where mesh ``name`` goes under ``root``: a name, or a path (``Head/Head``, as a training
    character has it) whose prims above the Mesh are Xforms."""
    path = root
    parts = [Tf.MakeValidIdentifier(p) for p in name.split("/") if p]
    for part in parts[:-1]:
        path = path.AppendChild(part)
        if not stage.GetPrimAtPath(path):
            UsdGeom.Xform.Define(stage, path)
    return path.AppendChild(parts[-1])


def _vec3f(a: np.ndarray) -> Vt.Vec3fArray:
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(a, dtype=np.float32))


def write_character(
    path: str,
    name: str,
    meshes: list[MeshArrays],
    *,
    up_axis: str = "Z",
    meters_per_unit: float = 1.0,
    rig: SkeletonArrays | None = None,
    sculpt: bool = False,
) -> str:
    """Write the character stage to ``path`` (see the module docstring; ``rig``: its Skeleton, which
    the meshes with a ``skin`` are bound to; ``sculpt``: a job's sculpt, marked as blendsynth's own
    file, ``tokens.SCULPT_MARK``); returns ``path``."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, up_axis)
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    if sculpt:
        stage.GetRootLayer().customLayerData = {tokens.SCULPT_MARK: True}
    root_path = Sdf.Path.absoluteRootPath.AppendChild(Tf.MakeValidIdentifier(name))
    root = (UsdSkel.Root if rig is not None else UsdGeom.Xform).Define(stage, root_path)
    stage.SetDefaultPrim(root.GetPrim())
    skel = _define_skeleton(stage, root_path, rig) if rig is not None else None
    for m in meshes:
        mesh = UsdGeom.Mesh.Define(stage, _mesh_path(stage, root_path, m.name))
        mesh.CreatePointsAttr(_vec3f(m.points))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(m.face_counts, dtype=np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(m.face_indices, dtype=np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreateExtentAttr(UsdGeom.Mesh.ComputeExtent(mesh.GetPointsAttr().Get()))
        if skel is not None and m.skin is not None:
            _bind_skin(mesh, skel, m.skin)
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
