"""blendsynth's own checks of a stage's data (what UsdValidation does not check), one ``Finding`` per problem.

- every Mesh: a valid topology, finite points, every primvar as long as its
  interpolation requires (and its indices in range);
- every bound blend shape: names and targets pair up, targets are BlendShape
  prims, pointIndices in range, offsets (and inbetween offsets) as long as
  the points or pointIndices;
- every result Mesh (BlendsynthResultAPI): weights of n x K values with K the
  number of characters, rows convex, labels naming rows of labelSets; every
  texture file its material binds (each UDIM tile) a readable image whose
  texels are all finite;
- every recipe: at least two training characters that exist, whose meshes
  and topologies agree with the target's.

``validate`` runs them over a stage (and registers them with UsdValidation); reading a result
(``pictures.ResultView``) runs ``check_result``: one set of rules.
"""

from __future__ import annotations

import numpy as np
from pxr import Usd, UsdGeom, UsdSkel

from ..errors import BlendsynthError
from ..geometry.topology import Topology
from ..model import repeated_index
from . import tokens
from .findings import Finding, error
from .recipe import find_recipes, recipe_inputs
from .schema import has_api
from .shapes import inbetween_weight_problem

#: A weight row is convex when no entry is below -WEIGHT_TOL and it sums to 1 within WEIGHT_TOL
#: (float32 storage rounds each entry by ~6e-8).
WEIGHT_TOL = 1e-4


def _expected_length(interp: str, n_points: int, counts: np.ndarray) -> int | None:
    return {
        "constant": 1,
        "uniform": len(counts),
        "vertex": n_points,
        "varying": n_points,
        "faceVarying": int(counts.sum()),
    }.get(interp)


def check_mesh(prim: Usd.Prim, file: str) -> list[Finding]:
    """Everything wrong with one Mesh: topology, points, primvars, blend shapes and, for a result, its composition and maps."""
    at = str(prim.GetPath())
    mesh = UsdGeom.Mesh(prim)
    pts = mesh.GetPointsAttr().Get()
    counts = mesh.GetFaceVertexCountsAttr().Get()
    indices = mesh.GetFaceVertexIndicesAttr().Get()
    if pts is None or counts is None or indices is None:
        return [error("mesh", file, at, "the Mesh lacks points, faceVertexCounts or faceVertexIndices (at the default time)")]
    out = []
    pts = np.asarray(pts, dtype=np.float64)
    n = len(pts)
    counts = np.asarray(counts)
    try:
        Topology.from_faces(counts, np.asarray(indices), n)
    except BlendsynthError as e:
        out.append(error("topology", file, at, str(e)))
    if not np.isfinite(pts).all():
        bad = int(np.argmax(~np.isfinite(pts).all(axis=1)))
        out.append(error("points", file, at, f"point {bad} is not finite"))
    out += _check_primvars(prim, n, counts, file)
    out += _check_blend_shapes(prim, n, file)
    if has_api(prim, tokens.RESULT_API):
        out += check_result(prim, n, file)
        out += check_result_maps(prim, file)
    return out


def _check_primvars(prim: Usd.Prim, n: int, counts: np.ndarray, file: str) -> list[Finding]:
    """Every array primvar as long as its interpolation requires, its indices in range."""
    at = str(prim.GetPath())
    out = []
    for pv in UsdGeom.PrimvarsAPI(prim).GetPrimvarsWithValues():
        value = pv.Get()
        if value is None or not pv.GetTypeName().isArray:  # a matrix or scalar primvar holds one value, whatever its size
            continue
        want = _expected_length(pv.GetInterpolation(), n, counts)
        if want is None:
            continue
        size = max(1, pv.GetElementSize())
        if pv.IsIndexed():
            idx = np.asarray(pv.GetIndices())
            if len(idx) != want:
                out.append(error("primvar", file, at, f"{pv.GetName()} ({pv.GetInterpolation()}) has {len(idx)} indices, expected {want}"))
            if len(idx) and (idx.min() < 0 or idx.max() * size >= len(value)):
                out.append(error("primvar", file, at, f"{pv.GetName()} has indices outside its {len(value)} values"))
        elif len(value) != want * size:
            out.append(
                error(
                    "primvar",
                    file,
                    at,
                    f"{pv.GetName()} ({pv.GetInterpolation()}, elementSize {size}) has {len(value)} values, expected {want * size}",
                )
            )
    return out


def check_result_maps(prim: Usd.Prim, file: str) -> list[Finding]:
    """The texture files a result Mesh's material binds: each (every UDIM tile) a readable image,
    decoded whole, with no NaN, inf or texel beyond +-``MAX_TEXEL`` (a composed map is finite or
    was not written)."""
    from ..errors import InputError, unreadable_file
    from ..images.oiio import NOT_FINITE, first_non_finite
    from .materials import UDIM_TOKEN, mesh_maps

    at = str(prim.GetPath())
    out = []
    for name, tex in mesh_maps(prim, []).items():
        if UDIM_TOKEN in tex.file and not tex.tiles:
            out.append(error("texture", file, at, f"the {name} texture {tex.file} has no UDIM tiles on disk"))
        for path in tex.tile_files().values():
            problem = unreadable_file(path, "an image file")
            try:
                bad = None if problem else first_non_finite(path, integer_files=True)
            except InputError as e:
                problem = str(e)
            if problem:
                out.append(error("texture", file, at, f"the {name} texture {problem}"))
            elif bad is not None:
                out.append(
                    error(
                        "texture",
                        file,
                        at,
                        f"the {name} texture {path} has texels that are {NOT_FINITE} (the first at x={bad.x}, y={bad.y})",
                    )
                )
    return out


def _check_blend_shapes(prim: Usd.Prim, n: int, file: str) -> list[Finding]:
    """The Mesh's bound blend shapes: names and targets pair up, each target a BlendShape whose data fits the Mesh."""
    binding = UsdSkel.BindingAPI(prim)
    names_attr = binding.GetBlendShapesAttr()
    if not names_attr.HasAuthoredValue():
        return []
    out = []
    names = list(names_attr.Get() or [])
    targets = binding.GetBlendShapeTargetsRel().GetTargets()
    if len(names) != len(targets):
        message = f"skel:blendShapes has {len(names)} names but skel:blendShapeTargets has {len(targets)} targets"
        out.append(error("blendshapes", file, str(prim.GetPath()), message))
    stage = prim.GetStage()
    for name, target in zip(names, targets):
        bp = stage.GetPrimAtPath(target)
        if not bp or not bp.IsA(UsdSkel.BlendShape):
            message = f"blend shape {name!r} targets {target}, which is not a BlendShape prim"
            out.append(error("blendshapes", file, str(prim.GetPath()), message))
            continue
        out += _check_blend_shape(UsdSkel.BlendShape(bp), str(name), n, file, str(target))
    return out


def _check_blend_shape(bs: UsdSkel.BlendShape, name: str, n: int, file: str, at: str) -> list[Finding]:
    """One BlendShape (at ``at``) of a Mesh of ``n`` points: pointIndices in range and listed once, offsets
    and every inbetween's as many as the points they move, and finite; inbetween weights UsdSkel takes."""
    out = []
    idx = bs.GetPointIndicesAttr().Get()
    idx = np.asarray(idx) if idx is not None and len(idx) else None
    if idx is not None and (idx.min() < 0 or idx.max() >= n):
        out.append(
            error("blendshapes", file, at, f"pointIndices holds {int(idx.max() if idx.max() >= n else idx.min())}, outside 0..{n - 1}")
        )
    twice = repeated_index(idx)
    if twice is not None:
        message = f"pointIndices lists point {twice} more than once (UsdSkel would add its offsets); list each point once"
        out.append(error("blendshapes", file, at, message))
    want = n if idx is None else len(idx)
    offsets = bs.GetOffsetsAttr().Get()
    if offsets is None or len(offsets) != want:
        out.append(error("blendshapes", file, at, f"offsets has {0 if offsets is None else len(offsets)} entries, expected {want}"))
    elif not np.isfinite(np.asarray(offsets, dtype=np.float64)).all():
        out.append(error("blendshapes", file, at, f"blend shape {name!r} has offsets that are not finite"))
    for ib in bs.GetInbetweens():
        ib_name = ib.GetAttr().GetBaseName()
        bad = inbetween_weight_problem(ib_name, ib.GetWeight())
        if bad:
            out.append(error("blendshapes", file, at, bad))
        off = ib.GetOffsets()
        if off is None or len(off) != want:
            out.append(
                error("blendshapes", file, at, f"inbetween {ib_name!r} has {0 if off is None else len(off)} offsets, expected {want}")
            )
        elif not np.isfinite(np.asarray(off, dtype=np.float64)).all():
            out.append(error("blendshapes", file, at, f"inbetween {ib_name!r} of {name!r} has offsets that are not finite"))
    return out


def check_result(prim: Usd.Prim, n: int, file: str) -> list[Finding]:
    """A result Mesh's composition: weights of n x K finite, convex rows; labelSets a multiple of setSize
    naming the K characters; labels naming its sets."""
    at = str(prim.GetPath())
    out = []
    chars = list(prim.GetAttribute(tokens.CHARACTERS_ATTR).Get() or [])
    k = len(chars)
    pvs = UsdGeom.PrimvarsAPI(prim)
    w = pvs.GetPrimvar(tokens.WEIGHTS_PRIMVAR).Get() if pvs.HasPrimvar(tokens.WEIGHTS_PRIMVAR) else None
    if not k:
        return [error("result", file, at, f"{tokens.CHARACTERS_ATTR} is empty")]
    if w is None or len(w) != n * k:
        return [
            error(
                "result",
                file,
                at,
                f"{tokens.WEIGHTS_PRIMVAR} has {0 if w is None else len(w)} values, expected {n} points x {k} characters",
            )
        ]
    w = np.asarray(w, dtype=np.float64).reshape(n, k)
    finite = np.isfinite(w).all(axis=1)
    if not finite.all():
        i = int(np.argmin(finite))
        out.append(error("result", file, at, f"{tokens.WEIGHTS_PRIMVAR} is not finite at {int((~finite).sum())} points (first: point {i})"))
    bad = finite & ((w.min(axis=1) < -WEIGHT_TOL) | (np.abs(w.sum(axis=1) - 1) > WEIGHT_TOL))
    if bad.any():
        i = int(np.argmax(bad))
        out.append(
            error(
                "result",
                file,
                at,
                f"weights are not convex at {int(bad.sum())} points (first: point {i}, sum {w[i].sum():.6g}, min {w[i].min():.6g})",
            )
        )
    sets = np.asarray(prim.GetAttribute(tokens.LABEL_SETS_ATTR).Get() or [], dtype=np.int64)
    size = prim.GetAttribute(tokens.SET_SIZE_ATTR).Get() or 0
    if size <= 0 or sets.size % size:
        out.append(error("result", file, at, f"{tokens.LABEL_SETS_ATTR} has {sets.size} values, not a multiple of setSize {size}"))
    elif sets.size and (sets.min() < 0 or sets.max() >= k):
        out.append(error("result", file, at, f"{tokens.LABEL_SETS_ATTR} names character {int(sets.max())} of {k}"))
    labels = pvs.GetPrimvar(tokens.LABEL_PRIMVAR).Get() if pvs.HasPrimvar(tokens.LABEL_PRIMVAR) else None
    if labels is None or len(labels) != n:
        out.append(error("result", file, at, f"{tokens.LABEL_PRIMVAR} has {0 if labels is None else len(labels)} values, expected {n}"))
    elif size > 0 and len(labels):
        lab = np.asarray(labels)
        if lab.min() < 0 or lab.max() >= sets.size // size:
            wrong = int(lab.max()) if lab.max() >= sets.size // size else int(lab.min())
            out.append(error("result", file, at, f"{tokens.LABEL_PRIMVAR} names set {wrong}, but there are {sets.size // size}"))
    return out


def check_recipes(stage: Usd.Stage, file: str, root: Usd.Prim) -> list[Finding]:
    """Every recipe at or under ``root`` reads: its options, training characters, meshes and topologies."""
    out = []
    for prim in find_recipes(stage):
        if not prim.GetPath().HasPrefix(root.GetPath()):
            continue
        try:
            recipe_inputs(stage, prim, file)
        except BlendsynthError as e:
            out.append(error("recipe", file, str(prim.GetPath()), str(e)))
    return out
