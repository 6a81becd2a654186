"""A character's Skeleton and skin weights, in its root's space and the target's units (UsdSkel)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
from pxr import UsdGeom, UsdSkel, Vt

from ..errors import StageError
from .meshes import MeshSource, OnStage, read_points


@dataclass(kw_only=True)
class SkinSource:
    """A character's skeleton and skin, in its root's space and the target's units.

    bind : (J, 4, 4) joint transforms in root space (USD row-vector matrices);
    rest : (J, 4, 4) relative to the parent; indices/weights : (n, I) per point
    of the concatenated meshes, in the skeleton's joint order (a Mesh that is
    not skinned has weight 0 everywhere); skinned : which meshes carried skin.
    """

    skeleton_path: str
    joints: list[str]
    parents: np.ndarray
    bind: np.ndarray
    rest: np.ndarray
    method: str
    influences: int
    indices: np.ndarray
    weights: np.ndarray
    skinned: list[bool]


def deforms_nothing(skel: UsdSkel.Skeleton) -> bool:
    """Whether skinning by ``skel`` leaves every point where it is, at rest and in every pose.

    True for a Skeleton with no joints (valid UsdSkel: it only carries blend-shape weights, as
    blendsynth writes for unrigged characters) and for one joint whose bind and rest transforms
    are the identity and that no animation moves: what Blender's USD exporter (4.2) writes for
    every Mesh with shape keys, ``joints = ["joint1"]`` under a SkelRoot of its own, each point
    weighted 1 to it, its SkelAnimation listing blend shapes only (decision 021).
    """
    joints = skel.GetJointsAttr().Get() or []
    if len(joints) == 0:
        return True
    if len(joints) > 1:
        return False
    for attr in (skel.GetBindTransformsAttr(), skel.GetRestTransformsAttr()):
        value = attr.Get()
        if value is None or len(value) != 1 or not np.array_equal(np.asarray(value[0]), np.eye(4)):
            return False
    anim = UsdSkel.BindingAPI(skel.GetPrim()).GetInheritedAnimationSource()
    return not (anim and anim.IsA(UsdSkel.Animation) and UsdSkel.Animation(anim).GetJointsAttr().Get())


#: One Mesh of the character, its skinning binding and the Skeleton it is bound to (None: not skinned)
_Bound: TypeAlias = tuple[MeshSource, UsdSkel.BindingAPI, "UsdSkel.Skeleton | None"]


def read_skin(char: OnStage, notes: list[str]) -> SkinSource | None:
    """The Skeleton the character's Meshes are bound to and their skin weights, or None if none is.

    Skeletons that deform nothing (``deforms_nothing``: the one Blender's USD exporter gives
    each Mesh with shape keys) carry blend shapes, not a rig: they are read as no Skeleton, so
    a character of several such Meshes is one unrigged character (decision 021). A skinned Mesh
    moves to its bind pose where that differs from its transform (a note in ``notes``)."""
    found = _bound_skeletons(char)
    skels = {str(s.GetPath()) for _, _, s in found if s is not None}
    if not skels:
        return None
    if len(skels) > 1:
        raise StageError(
            f"{char.where()}: the meshes are bound to {len(skels)} Skeletons with joints ({', '.join(sorted(skels))}); "
            "blendsynth places one rig per character: bind every skinned Mesh to one Skeleton"
        )
    skel = next(s for _, _, s in found if s is not None)
    where = char.where(str(skel.GetPath()))
    joints, parents, bind, rest, to_root = _joint_transforms(char, skel, where)
    methods: set[str] = set()
    per_mesh: list[tuple[np.ndarray, np.ndarray] | None] = []
    influences = 1
    for ms, binding, s in found:
        if s is None or not binding.GetJointIndicesPrimvar() or not binding.GetJointIndicesPrimvar().HasValue():
            per_mesh.append(None)
            continue
        _bind_pose(char, ms, binding, to_root, notes)
        methods.add(str(binding.GetSkinningMethodAttr().Get() or "classicLinear"))
        inf = _read_influences(char, ms, binding, joints)
        per_mesh.append(inf)
        influences = max(influences, inf[0].shape[1])
    if len(methods) > 1:
        raise StageError(f"{where}: the meshes use different skinning methods ({', '.join(sorted(methods))})")
    indices, weights = _concatenated(char.meshes, per_mesh, influences)
    return SkinSource(
        skeleton_path=str(skel.GetPath()),
        joints=joints,
        parents=parents,
        bind=_convert_matrices(char.conversion, bind),
        rest=_convert_matrices(char.conversion, rest),
        method=methods.pop() if methods else "classicLinear",
        influences=influences,
        indices=indices,
        weights=weights,
        skinned=[inf is not None for inf in per_mesh],
    )


def _bound_skeletons(char: OnStage) -> list[_Bound]:
    """Each Mesh with its binding and the Skeleton with joints it is bound to (None: none, or one
    that deforms nothing)."""
    found: list[_Bound] = []
    for ms in char.meshes:
        binding = UsdSkel.BindingAPI(char.stage.GetPrimAtPath(ms.prim_path))
        skel = binding.GetInheritedSkeleton()
        skel = skel if skel and skel.GetPrim().IsValid() else None
        if skel is not None and deforms_nothing(skel):
            _check_no_skin_without_joints(char, ms, binding, skel)
            skel = None
        found.append((ms, binding, skel))
    return found


def _joint_transforms(
    char: OnStage, skel: UsdSkel.Skeleton, where: str
) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(joints, (J,) parent indices, (J, 4, 4) bind transforms in root space, (J, 4, 4) rest
    transforms (the roots' in root space), (4, 4) the Skeleton's space to the root's)."""
    joints = [str(j) for j in (skel.GetJointsAttr().Get() or [])]
    bind = skel.GetBindTransformsAttr().Get()
    rest = skel.GetRestTransformsAttr().Get()
    if bind is None or len(bind) != len(joints):
        raise StageError(f"{where}: bindTransforms has {0 if bind is None else len(bind)} matrices for {len(joints)} joints")
    topo = UsdSkel.Topology(Vt.TokenArray(joints))
    ok, why = topo.Validate()
    if not ok:
        raise StageError(f"{where}: the joint hierarchy is invalid: {why}")
    parents = np.asarray(topo.GetParentIndices(), dtype=np.int64)
    to_root = np.array(UsdGeom.XformCache(char.time).ComputeRelativeTransform(skel.GetPrim(), char.root)[0], dtype=np.float64)
    bind = np.asarray(bind, dtype=np.float64).reshape(-1, 4, 4) @ to_root
    if rest is None or len(rest) != len(joints):
        from ..geometry.skeleton import local_from_bind

        rest = local_from_bind(bind, parents)
    else:
        rest = np.asarray(rest, dtype=np.float64).reshape(-1, 4, 4).copy()
        roots = parents < 0
        rest[roots] = rest[roots] @ to_root
    return joints, parents, bind, rest, to_root


def _concatenated(
    meshes: Sequence[MeshSource], per_mesh: Sequence[tuple[np.ndarray, np.ndarray] | None], influences: int
) -> tuple[np.ndarray, np.ndarray]:
    """(n, I) joint indices and weights over the concatenated meshes (zero weight where a Mesh is not skinned)."""
    n = sum(ms.topology.n_points for ms in meshes)
    indices = np.zeros((n, influences), dtype=np.int64)
    weights = np.zeros((n, influences))
    start = 0
    for ms, inf in zip(meshes, per_mesh):
        stop = start + ms.topology.n_points
        if inf is not None:
            indices[start:stop, : inf[0].shape[1]] = inf[0]
            weights[start:stop, : inf[1].shape[1]] = inf[1]
        start = stop
    return indices, weights


def _convert_matrices(c: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Root-space joint transforms (J, 4, 4) into the target's units and up axis (``c``: the character's conversion)."""
    scale = np.cbrt(abs(np.linalg.det(c))) or 1.0
    out = m.copy()
    out[:, :3, :3] = m[:, :3, :3] @ (c / scale).T
    out[:, 3, :3] = m[:, 3, :3] @ c.T
    return out


def _check_no_skin_without_joints(char: OnStage, ms: MeshSource, binding: UsdSkel.BindingAPI, skel: UsdSkel.Skeleton) -> None:
    if not skel.GetJointsAttr().Get() and binding.GetJointIndicesPrimvar() and binding.GetJointIndicesPrimvar().HasValue():
        raise StageError(
            f"{char.where(ms.prim_path)}: the Mesh has skin weights but its Skeleton "
            f"{skel.GetPath()} has no joints; author the joints or remove primvars:skel:jointIndices"
        )


def _bind_pose(char: OnStage, ms: MeshSource, binding: UsdSkel.BindingAPI, skel_to_root: np.ndarray, notes: list[str]) -> None:
    """A skinned Mesh's points as UsdSkel poses them at rest: through its
    geomBindTransform into the Skeleton's space (UsdSkel ignores the Mesh's
    own transform), then to the root. Where that differs from the Mesh's
    transform, the skinned pose wins (it is what renderers show), with a note."""
    g = binding.GetGeomBindTransformAttr().Get(char.time) if binding.GetGeomBindTransformAttr().HasAuthoredValue() else None
    if g is None:
        return
    m = np.asarray(g, dtype=np.float64).reshape(4, 4) @ skel_to_root
    raw = read_points(char, UsdGeom.Mesh(char.stage.GetPrimAtPath(ms.prim_path)).GetPointsAttr(), ms.prim_path)
    posed = (raw @ m[:3, :3] + m[3, :3]) @ char.conversion.T
    size = float(np.linalg.norm(np.ptp(ms.points, axis=0))) or 1.0
    if np.abs(posed - ms.points).max() > 1e-6 * size:
        notes.append(
            f"{char.where(ms.prim_path)}: its geomBindTransform poses it elsewhere than its transform; "
            "using the skinned rest pose (what UsdSkel shows)"
        )
        ms.points = posed
        ms.linear = m[:3, :3] @ char.conversion.T


def _read_influences(char: OnStage, ms: MeshSource, binding: UsdSkel.BindingAPI, joints: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(n, I) skeleton joint indices and weights of one Mesh (constant influences broadcast to every point)."""
    where = char.where(ms.prim_path)
    ipv, wpv = binding.GetJointIndicesPrimvar(), binding.GetJointWeightsPrimvar()
    size = ipv.GetElementSize()
    idx = np.asarray(ipv.Get(char.time), dtype=np.int64)
    w = np.asarray(wpv.Get(char.time), dtype=np.float64) if wpv and wpv.HasValue() else None
    if w is None or len(w) != len(idx) or wpv.GetElementSize() != size:
        raise StageError(f"{where}: primvars:skel:jointWeights does not match primvars:skel:jointIndices (elementSize {size})")
    n = ms.topology.n_points
    rows = 1 if ipv.GetInterpolation() == UsdGeom.Tokens.constant else n
    if len(idx) != rows * size:
        raise StageError(
            f"{where}: primvars:skel:jointIndices has {len(idx)} values, expected {rows * size} ({ipv.GetInterpolation()}, elementSize {size})"
        )
    subset = binding.GetJointsAttr().Get()
    order = np.arange(len(joints))
    if subset:
        lookup = {j: i for i, j in enumerate(joints)}
        missing = [str(j) for j in subset if str(j) not in lookup]
        if missing:
            raise StageError(f"{where}: skel:joints names {missing[0]!r}, which the Skeleton does not have")
        order = np.array([lookup[str(j)] for j in subset], dtype=np.int64)
    if idx.size and (idx.min() < 0 or idx.max() >= len(order)):
        raise StageError(f"{where}: primvars:skel:jointIndices has indices outside the {len(order)} joints it binds")
    idx, w = order[idx].reshape(rows, size), w.reshape(rows, size)
    return np.broadcast_to(idx, (n, size)).copy(), np.broadcast_to(w, (n, size)).copy()
